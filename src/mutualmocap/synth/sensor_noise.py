"""Depth sensor models: what a real camera makes of an ideal rendered depth image.

Two families, deterministic given a seed (``numpy.random.Generator``):

**Structured light** (the paper's ASUS Xtion PRO LIVE, Kinect v1): depth comes from the
disparity between a projected dot pattern and the IR camera, ``d = f·b / z``.

- *Quantisation*: disparity is resolved to 1/8 pixel at the 640-wide IR image (f ≈ 580 px,
  b = 7.5 cm), so depth comes in steps Δz = z²·(1/8)/(f·b) that grow with z² (≈ 1.2 cm at 2 m,
  2.8 cm at 3 m; Khoshelham & Elberink 2012, "Accuracy and resolution of Kinect depth data").
- *Noise*: axial σ_z(z, θ) = 1.2 mm + 1.9 mm·(z − 0.4 m)² / m² + 0.1 mm·θ²/(√z·(π/2 − θ)²) and
  lateral σ = 0.8 px + 0.035·θ/(π/2 − θ) px, θ the angle between the ray and the surface normal
  (Nguyen, Izadi & Lovell 2012, "Modeling Kinect sensor noise for improved 3D reconstruction").
  Lateral noise is applied by sampling each pixel's depth at a jittered position, which is
  what makes silhouettes ragged.
- *Shadows*: the projector sits ``projector_offset_m`` to the camera's right (+x), so the
  background just left of a nearer object gets no dots and no depth: a point is dropped when a
  nearer point hides it from the projector (a band f·b·(1/z_near − 1/z_far) pixels wide).
- *Dropouts*: at grazing angles (none below 70°, all beyond 85°), at depth discontinuities
  (half of the pixels beside a jump), and outside the range [min, max].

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

import math
from dataclasses import dataclass

import numpy as np

from ..camera import SENSOR_PROFILES, Intrinsics

__all__ = ["StructuredLight", "TimeOfFlight", "SENSOR_MODELS", "sensor_model", "surface_angles"]

# A pixel is beside a depth jump where 1/depth bends by more than this (1/m) between its two
# neighbours along a row or a column: 1/depth of a plane is affine in the image, so slanted and
# grazing surfaces never count, while a step of 2 m to 3 m bends it by 0.17 /m. 0.02 /m is one
# pixel of Kinect disparity (f·b = 580 px · 7.5 cm).
_JUMP_INVERSE_DEPTH = 0.02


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

    def apply(self, depth_m: np.ndarray, intrinsics: Intrinsics, rng: np.random.Generator) -> np.ndarray:
        """The sensor's depth image (float32 metres, 0 = none) for the ideal ``depth_m``."""
        depth = _check(depth_m, intrinsics)
        theta = surface_angles(depth, intrinsics)
        # lateral noise: each pixel reads the ideal depth at a jittered position (the formula's
        # pole at 90° capped at 80°: edges and grazing pixels jitter by about a pixel)
        capped = np.minimum(theta, math.radians(80.0))
        sigma_px = 0.8 + 0.035 * capped / (math.pi / 2 - capped)
        jittered = _sample_jittered(depth, sigma_px, rng)
        valid_j = jittered > 0
        z = np.where(valid_j, jittered, 1.0)
        theta_j = np.minimum(theta, math.radians(89.0))
        sigma_z = 0.0012 + 0.0019 * (z - 0.4) ** 2 + \
            0.0001 / np.sqrt(z) * theta_j ** 2 / (math.pi / 2 - theta_j) ** 2
        z = z + rng.standard_normal(z.shape) * sigma_z
        # quantised disparity (at the reference IR resolution), back to depth
        fb = self.reference_focal_px * abs(self.projector_offset_m)
        disparity = np.round(fb / np.maximum(z, 1e-3) / self.disparity_step_px) * self.disparity_step_px
        z = fb / np.maximum(disparity, self.disparity_step_px)
        keep = valid_j & (z >= self.min_range_m) & (z <= self.max_range_m)
        keep &= ~_projector_shadow(depth, intrinsics, self.projector_offset_m)
        jump = _beside_jump(depth)
        keep &= rng.random(z.shape) >= _grazing(theta, jump, self.grazing_start_deg, self.grazing_end_deg)
        keep &= ~(jump & (rng.random(z.shape) < self.edge_dropout))
        return np.where(keep, z, 0.0).astype(np.float32)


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

    def apply(self, depth_m: np.ndarray, intrinsics: Intrinsics, rng: np.random.Generator) -> np.ndarray:
        """The sensor's depth image (float32 metres, 0 = none) for the ideal ``depth_m``."""
        depth = _check(depth_m, intrinsics)
        valid = depth > 0
        theta = surface_angles(depth, intrinsics)
        z = depth + rng.standard_normal(depth.shape) * (self.noise_m + self.noise_per_m * depth)
        # flying pixels: beside a jump, a mix of this pixel's depth and its farthest neighbour's
        jump = _beside_jump(depth)
        fly = jump & (rng.random(depth.shape) < self.flying_pixels)
        other = _farthest_neighbour(depth)
        mix = rng.random(depth.shape)
        z = np.where(fly & (other > 0), depth + mix * (other - depth), z)
        keep = valid & (z >= self.min_range_m) & (z <= self.max_range_m)
        keep &= rng.random(z.shape) >= _grazing(theta, jump, self.grazing_start_deg, self.grazing_end_deg)
        return np.where(keep, z, 0.0).astype(np.float32)


def surface_angles(depth_m: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """(H, W) angle in radians between each pixel's viewing ray and the surface normal, from
    central differences of the back-projected points; π/2 (grazing) where a neighbour is
    missing or across a depth jump, so such pixels count as edges."""
    depth = np.asarray(depth_m, dtype=np.float64)
    k = intrinsics
    v, u = np.mgrid[0:k.height, 0:k.width]
    rx = (u - k.cx) / k.fx
    ry = (v - k.cy) / k.fy
    points = np.stack([rx * depth, ry * depth, depth], axis=-1)
    padded = np.pad(points, ((1, 1), (1, 1), (0, 0)), mode="edge")
    du = padded[1:-1, 2:] - padded[1:-1, :-2]
    dv = padded[2:, 1:-1] - padded[:-2, 1:-1]
    normal = np.cross(du, dv)
    ray = np.stack([rx, ry, np.ones_like(rx)], axis=-1)
    norm = np.linalg.norm(normal, axis=-1) * np.linalg.norm(ray, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cosine = np.abs(np.sum(normal * ray, axis=-1)) / norm
    theta = np.arccos(np.clip(np.nan_to_num(cosine, nan=0.0), 0.0, 1.0))
    padded_depth = np.pad(depth, 1, mode="constant")
    neighbours = [padded_depth[1:-1, 2:], padded_depth[1:-1, :-2], padded_depth[2:, 1:-1], padded_depth[:-2, 1:-1]]
    broken = (depth <= 0) | _beside_jump(depth) | np.logical_or.reduce([n <= 0 for n in neighbours])
    return np.where(broken, math.pi / 2, theta)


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
    depth = depth.astype(np.float64)
    if not np.all(np.isfinite(depth)) or np.any(depth < 0):
        raise ValueError("depth_m: expected finite, non-negative metres (0 = none)")
    return depth


def _grazing(theta: np.ndarray, jump: np.ndarray, start_deg: float, end_deg: float) -> np.ndarray:
    """Dropout probability at grazing angles: 0 below start_deg, 1 beyond end_deg, linear
    between; 0 beside a depth jump, where the edge rules of each model apply instead."""
    ramp = np.clip((np.degrees(theta) - start_deg) / (end_deg - start_deg), 0.0, 1.0)
    return np.where(jump, 0.0, ramp)


def _beside_jump(depth: np.ndarray) -> np.ndarray:
    """Pixels with depth at a depth discontinuity: 1/depth bends there (see _JUMP_INVERSE_DEPTH);
    neighbours without depth do not count."""
    valid = depth > 0
    inverse = np.where(valid, 1.0 / np.where(valid, depth, 1.0), 0.0)
    padded = np.pad(inverse, 1, mode="edge")
    have = np.pad(valid, 1, mode="constant")  # beyond the image: no neighbour
    jump = np.zeros(depth.shape, bool)
    for before, after, has_before, has_after in (
        (padded[1:-1, :-2], padded[1:-1, 2:], have[1:-1, :-2], have[1:-1, 2:]),
        (padded[:-2, 1:-1], padded[2:, 1:-1], have[:-2, 1:-1], have[2:, 1:-1]),
    ):
        both = has_before & has_after
        bend = np.abs(after - 2 * inverse + before) > _JUMP_INVERSE_DEPTH
        # with one neighbour missing, the step to the other one alone decides; a step, unlike a
        # bend, is there on any slanted surface, so it must be five times larger
        one_sided = np.where(has_before, np.abs(inverse - before), np.abs(after - inverse))
        jump |= np.where(both, bend, (has_before | has_after) & (one_sided > 5 * _JUMP_INVERSE_DEPTH))
    return jump & valid


def _farthest_neighbour(depth: np.ndarray) -> np.ndarray:
    padded = np.pad(depth, 1, mode="constant")
    return np.maximum.reduce([padded[1:-1, 2:], padded[1:-1, :-2], padded[2:, 1:-1], padded[:-2, 1:-1]])


def _sample_jittered(depth: np.ndarray, sigma_px: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """depth read at (u, v) + N(0, σ²) per axis, nearest pixel, clamped to the image."""
    height, width = depth.shape
    v, u = np.mgrid[0:height, 0:width]
    du = np.rint(u + rng.standard_normal(depth.shape) * sigma_px).astype(np.int64)
    dv = np.rint(v + rng.standard_normal(depth.shape) * sigma_px).astype(np.int64)
    return depth[np.clip(dv, 0, height - 1), np.clip(du, 0, width - 1)]


def _projector_shadow(depth: np.ndarray, intrinsics: Intrinsics, offset_m: float) -> np.ndarray:
    """Pixels the projector cannot light: with the projector at +offset along x, a point at
    column u lies on projector column u − f·b/z; it is hidden from the projector when a point
    further right (the side of the projector) lands on or before that column, i.e. when the
    running minimum of the projector columns to its right is smaller (mirrored for b < 0)."""
    valid = depth > 0
    f = intrinsics.fx
    columns = np.arange(depth.shape[1], dtype=np.float64)[None, :]
    with np.errstate(divide="ignore"):
        projector = np.where(valid, columns - f * offset_m / np.where(valid, depth, 1.0), np.inf)
    if offset_m < 0:  # projector to the left: mirror the scan
        projector = np.where(valid, -projector, np.inf)[:, ::-1]
    # smallest projector column among the pixels to the right of each pixel
    right = np.minimum.accumulate(projector[:, ::-1], axis=1)[:, ::-1]
    right = np.concatenate([right[:, 1:], np.full((depth.shape[0], 1), np.inf)], axis=1)
    shadow = valid[:, ::-1] if offset_m < 0 else valid
    shadow = shadow & (projector > right + 0.5)  # half a pixel: not a slope's own rounding
    return shadow[:, ::-1] if offset_m < 0 else shadow
