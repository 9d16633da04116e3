"""Depth sensor models: what a real camera makes of an ideal rendered depth image.

Two families, deterministic given a seed (``numpy.random.Generator``), run by the C++ core
(``cpp/mutualmocap/sensor_noise.cpp``; each pixel draws from a counter-based generator, and its
normal deviates are Irwin–Hall sums of four uniforms, whose tails end at ±3.5 σ):

**Structured light** (the paper's ASUS Xtion PRO LIVE, Kinect v1): depth comes from the
disparity between a projected dot pattern and the IR camera, ``d = f·b / z``.

- *Quantisation*: disparity is resolved to 1/8 pixel at the 640-wide IR image (f ≈ 580 px,
  b = 7.5 cm), so depth comes in steps Δz = z²·(1/8)/(f·b) that grow with z² (≈ 1.1 cm at 2 m,
  2.6 cm at 3 m; Khoshelham & Elberink 2012, "Accuracy and resolution of Kinect depth data").
- *Noise*: axial σ_z(z, θ) = 1.2 mm + 1.9 mm·(z − 0.4 m)² / m² + 0.1 mm·θ²/(√z·(π/2 − θ)²) and
  lateral σ = 0.8 px + 0.035·θ/(π/2 − θ) px, θ the angle between the ray and the surface normal
  (Nguyen, Izadi & Lovell 2012, "Modeling Kinect sensor noise for improved 3D reconstruction").
  Lateral noise is applied by sampling each pixel's depth at a jittered position, which is
  what makes silhouettes ragged.
- *Shadows*: the projector sits ``projector_offset_m`` to the camera's right (+x), so the
  background just left of a nearer object gets no dots and no depth: a point is dropped when a
  nearer point hides it from the projector (a band f·b·(1/z_near − 1/z_far) pixels wide).
- *Dropouts*: at grazing angles (none below 70°, all beyond 85°), at depth discontinuities
  (half of the pixels beside a jump), and outside the range [min, max]. A pixel beside a
  hole (a neighbour without depth) has no surface slope to measure and counts as grazing, so
  it is always dropped: every hole grows by one pixel, as real sensors' holes do (and noising
  an already noised image erodes it again).

**Time of flight** (Azure Kinect NFOV, Kinect v2): depth from the phase of modulated light.

- *Noise*: σ_z = 1.0 mm + 1.5 mm/m·z, far below the 17 mm bound of the Azure Kinect DK hardware
  specification, which measured sensors meet with room to spare.
- *Flying pixels*: pixels beside a depth jump mix the two surfaces (depth anywhere between them)
  with probability 0.5 — the classic ToF edge artefact.
- *Dropouts*: grazing angles beyond 80° (all beyond 88°) and outside the range.

>>> import numpy as np, mutualmocap as mm
>>> K = mm.sensor_profile("xtion-pro-live").intrinsics
>>> ideal = np.full((K.height, K.width), 2.0, np.float32)
>>> noisy = sensor_model("xtion-pro-live").apply(ideal, K, np.random.default_rng(0))
>>> bool(0.97 < np.median(noisy[noisy > 0]) / 2.0 < 1.03), noisy.dtype
(True, dtype('float32'))
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _core
from ..camera import SENSOR_PROFILES, Intrinsics

__all__ = ["StructuredLight", "TimeOfFlight", "SENSOR_MODELS", "sensor_model", "surface_angles"]


def _check_model(model, positive=(), non_negative=(), shares=()) -> None:
    """Every field a finite real number; the named ones > 0, >= 0 or in [0, 1]; the range and
    the grazing angles increasing. Raises ValueError naming the field."""
    for name, value in vars(model).items():
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                or not np.isfinite(value):
            raise ValueError(f"{name}: expected a finite number, got {value!r}")
    for name in positive:
        if not getattr(model, name) > 0:
            raise ValueError(f"{name}: expected a value > 0, got {getattr(model, name)!r}")
    for name in non_negative:
        if not getattr(model, name) >= 0:
            raise ValueError(f"{name}: expected a value >= 0, got {getattr(model, name)!r}")
    for name in shares:
        if not 0 <= getattr(model, name) <= 1:
            raise ValueError(f"{name}: expected a probability in [0, 1], got {getattr(model, name)!r}")
    if not 0 <= model.min_range_m < model.max_range_m:
        raise ValueError(f"min_range_m, max_range_m: expected 0 <= min < max, got {model.min_range_m}, "
                         f"{model.max_range_m}")
    if not 0 <= model.grazing_start_deg < model.grazing_end_deg <= 90:
        raise ValueError(f"grazing_start_deg, grazing_end_deg: expected 0 <= start < end <= 90 degrees, got "
                         f"{model.grazing_start_deg}, {model.grazing_end_deg}")


@dataclass(frozen=True)
class StructuredLight:
    """A Kinect v1-style structured-light depth camera (see the module docstring)."""

    min_range_m: float
    max_range_m: float
    projector_offset_m: float = 0.075
    reference_focal_px: float = 580.0
    disparity_step_px: float = 1.0 / 8.0
    grazing_start_deg: float = 70.0
    grazing_end_deg: float = 85.0
    edge_dropout: float = 0.5

    def __post_init__(self) -> None:
        _check_model(self, positive=("reference_focal_px", "disparity_step_px"), shares=("edge_dropout",))
        if self.projector_offset_m == 0:  # (negative: the projector on the other side)
            raise ValueError("projector_offset_m: expected a non-zero baseline in metres, got 0")

    def apply(self, depth_m: np.ndarray, intrinsics: Intrinsics, rng: np.random.Generator) -> np.ndarray:
        """The sensor's depth image (float32 metres, 0 = none) for the ideal ``depth_m``; the
        random draws come from a seed taken from ``rng`` (C++ core, counter-based per pixel)."""
        depth = _check(depth_m, intrinsics)
        out = np.empty(depth.shape, np.float32)
        params = (self.min_range_m, self.max_range_m, self.projector_offset_m, self.reference_focal_px,
                  self.disparity_step_px, self.grazing_start_deg, self.grazing_end_deg, self.edge_dropout)
        _core.structured_light(depth, intrinsics.as_tuple(), params, _seed(rng), out)
        return out


@dataclass(frozen=True)
class TimeOfFlight:
    """An Azure Kinect-style time-of-flight depth camera (see the module docstring)."""

    min_range_m: float
    max_range_m: float
    noise_m: float = 0.001
    noise_per_m: float = 0.0015
    flying_pixels: float = 0.5
    grazing_start_deg: float = 80.0
    grazing_end_deg: float = 88.0

    def __post_init__(self) -> None:
        _check_model(self, non_negative=("noise_m", "noise_per_m"), shares=("flying_pixels",))

    def apply(self, depth_m: np.ndarray, intrinsics: Intrinsics, rng: np.random.Generator) -> np.ndarray:
        """The sensor's depth image (float32 metres, 0 = none) for the ideal ``depth_m``; the
        random draws come from a seed taken from ``rng`` (C++ core, counter-based per pixel)."""
        depth = _check(depth_m, intrinsics)
        out = np.empty(depth.shape, np.float32)
        params = (self.min_range_m, self.max_range_m, self.noise_m, self.noise_per_m,
                  self.flying_pixels, self.grazing_start_deg, self.grazing_end_deg)
        _core.time_of_flight(depth, intrinsics.as_tuple(), params, _seed(rng), out)
        return out


def surface_angles(depth_m: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """(H, W) angle in radians between each pixel's viewing ray and the surface normal, from
    central differences of the back-projected points (one-sided at the image border); π/2
    (grazing) where a neighbour is missing or beside a depth jump, so such pixels count as
    edges. A depth jump is a bend of 1/depth across the pixel of more than 0.02 /m (one pixel of
    Kinect disparity; 1/depth of a plane is affine in the image, so slanted surfaces never
    count), or, where one neighbour is missing, a step of more than 0.1 /m."""
    depth = _check(depth_m, intrinsics)
    theta = np.empty(depth.shape, np.float64)
    jump = np.empty(depth.shape, np.uint8)
    _core.surface_angles(depth, intrinsics.as_tuple(), theta, jump)
    return theta


#: The models of the sensor profiles (mutualmocap.camera.SENSOR_PROFILES) by name.
SENSOR_MODELS: dict[str, StructuredLight | TimeOfFlight] = {}
for _name, _profile in SENSOR_PROFILES.items():
    if _profile.technology == "structured-light":
        SENSOR_MODELS[_name] = StructuredLight(_profile.min_range_m, _profile.max_range_m)
    elif _profile.technology == "time-of-flight":
        SENSOR_MODELS[_name] = TimeOfFlight(_profile.min_range_m, _profile.max_range_m)


def sensor_model(name: str) -> StructuredLight | TimeOfFlight:
    """The model of sensor ``name``; ``ValueError`` lists the sensors that have one."""
    try:
        return SENSOR_MODELS[name]
    except KeyError:
        raise ValueError(f"sensor: expected one of {', '.join(SENSOR_MODELS)} (a sensor with a noise "
                         f"model), got {name!r}") from None


def _check(depth_m, intrinsics: Intrinsics) -> np.ndarray:
    if not isinstance(intrinsics, Intrinsics):
        raise TypeError(f"intrinsics: expected mutualmocap.Intrinsics, got {type(intrinsics).__name__}")
    depth = np.asarray(depth_m)
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise ValueError(f"depth_m: expected shape ({intrinsics.height}, {intrinsics.width}) to match "
                         f"intrinsics, got {depth.shape}")
    if not np.issubdtype(depth.dtype, np.floating):
        raise TypeError(f"depth_m: expected float metres, got dtype {depth.dtype}")
    depth = np.ascontiguousarray(depth, dtype=np.float32)
    if not np.all(np.isfinite(depth)) or np.any(depth < 0):
        raise ValueError("depth_m: expected finite, non-negative metres (0 = none)")
    return depth


def _seed(rng) -> int:
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
    return int(rng.integers(0, 2**63))


