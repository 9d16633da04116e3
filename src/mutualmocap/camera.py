"""Pinhole intrinsics and named sensor profiles.

Pixel (u, v) of a camera point (x, y, z) (OpenCV axes, metres) is u = fx·x/z + cx,
v = fy·y/z + cy; integer coordinates are pixel centres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Intrinsics", "SensorProfile", "SENSOR_PROFILES", "sensor_profile"]

_MAX_SIDE = 16384
_MAX_FOCAL_PX = 1.0e5


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels; validated on construction (``ValueError`` names the field).

    >>> K = Intrinsics.from_fov(320, 240, horizontal_fov_deg=58.0)
    >>> K.project(K.unproject_pixel(10.0, 20.0, 2.0)).round(6).tolist()
    [10.0, 20.0]
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "cx", "cy"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise TypeError(f"Intrinsics.{name}: expected a number of pixels, got {type(value).__name__}")
            if not math.isfinite(value):
                raise ValueError(f"Intrinsics.{name}: expected a finite number of pixels, got {value!r}")
            object.__setattr__(self, name, float(value))
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise TypeError(f"Intrinsics.{name}: expected an integer number of pixels, got {value!r}")
            if not 1 <= value <= _MAX_SIDE:
                raise ValueError(f"Intrinsics.{name}: expected 1..{_MAX_SIDE} pixels, got {value}")
            object.__setattr__(self, name, int(value))
        for name in ("fx", "fy"):
            value = getattr(self, name)
            if not 0.0 < value <= _MAX_FOCAL_PX:
                raise ValueError(f"Intrinsics.{name}: expected a focal length in (0, {_MAX_FOCAL_PX:g}] pixels, got {value}")
        if not -self.width <= self.cx <= 2 * self.width:
            raise ValueError(f"Intrinsics.cx: expected within one image width of the {self.width}-pixel image, got {self.cx}")
        if not -self.height <= self.cy <= 2 * self.height:
            raise ValueError(f"Intrinsics.cy: expected within one image height of the {self.height}-pixel image, got {self.cy}")

    @classmethod
    def from_fov(cls, width: int, height: int, horizontal_fov_deg: float,
                 vertical_fov_deg: float | None = None) -> "Intrinsics":
        """Centred intrinsics from fields of view (degrees); square pixels if no vertical FOV."""
        if not 0.0 < horizontal_fov_deg < 180.0:
            raise ValueError(f"horizontal_fov_deg: expected (0, 180) degrees, got {horizontal_fov_deg}")
        fx = (width / 2.0) / math.tan(math.radians(horizontal_fov_deg) / 2.0)
        if vertical_fov_deg is None:
            fy = fx
        else:
            if not 0.0 < vertical_fov_deg < 180.0:
                raise ValueError(f"vertical_fov_deg: expected (0, 180) degrees, got {vertical_fov_deg}")
            fy = (height / 2.0) / math.tan(math.radians(vertical_fov_deg) / 2.0)
        return cls(fx, fy, (width - 1) / 2.0, (height - 1) / 2.0, width, height)

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width), the shape of an image."""
        return (self.height, self.width)

    @property
    def matrix(self) -> np.ndarray:
        """The 3×3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fov_deg(self) -> tuple[float, float]:
        """(horizontal, vertical) field of view in degrees."""
        return (math.degrees(2 * math.atan(self.width / (2 * self.fx))),
                math.degrees(2 * math.atan(self.height / (2 * self.fy))))

    def as_tuple(self) -> tuple[float, float, float, float, int, int]:
        return (self.fx, self.fy, self.cx, self.cy, self.width, self.height)

    def scaled(self, width: int, height: int) -> "Intrinsics":
        """The same camera resampled to ``width`` × ``height`` (pixel centres kept consistent)."""
        sx, sy = width / self.width, height / self.height
        return Intrinsics(self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5,
                          (self.cy + 0.5) * sy - 0.5, width, height)

    def project(self, points_in_camera) -> np.ndarray:
        """(N, 2) or (2,) pixel coordinates of (N, 3) or (3,) points; z must be > 0."""
        p = np.asarray(points_in_camera, dtype=np.float64)
        if p.shape[-1:] != (3,) or p.ndim > 2:
            raise ValueError(f"points_in_camera: expected shape (N, 3) or (3,), got {p.shape}")
        z = p[..., 2]
        if np.any(~(z > 0)):
            raise ValueError("points_in_camera: expected z > 0 (in front of the camera) for every point")
        return np.stack([self.fx * p[..., 0] / z + self.cx, self.fy * p[..., 1] / z + self.cy], axis=-1)

    def project_ahead(self, points_in_camera) -> np.ndarray:
        """(N, 2) pixel coordinates of (N, 3) points; NaN for points not in front of the camera
        (z <= 1e-6), which :meth:`project` refuses: a tracked or true joint may be behind it."""
        p = np.asarray(points_in_camera, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"points_in_camera: expected shape (N, 3), got {p.shape}")
        z = p[:, 2]
        ahead = z > 1e-6
        safe = np.where(ahead, z, 1.0)
        uv = np.stack([self.fx * p[:, 0] / safe + self.cx, self.fy * p[:, 1] / safe + self.cy], axis=1)
        return np.where(ahead[:, None], uv, np.nan)

    def unproject_pixel(self, u, v, depth_m) -> np.ndarray:
        """Camera-frame points (..., 3) of pixels (u, v) at depths ``depth_m`` (z, metres)."""
        u, v, d = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (u, v, depth_m)))
        return np.stack([(u - self.cx) / self.fx * d, (v - self.cy) / self.fy * d, d], axis=-1)

    def unproject(self, depth_m) -> np.ndarray:
        """(H, W, 3) camera-frame points of a depth image (metres; 0 stays at the origin)."""
        d = np.asarray(depth_m, dtype=np.float64)
        if d.shape != self.shape:
            raise ValueError(f"depth_m: expected shape {self.shape}, got {d.shape}")
        v, u = np.mgrid[0:self.height, 0:self.width]
        return self.unproject_pixel(u, v, d)


@dataclass(frozen=True)
class SensorProfile:
    """A depth sensor's published characteristics (used by the sensor models and the CLI)."""

    name: str
    description: str
    intrinsics: Intrinsics
    fps: float
    min_range_m: float
    max_range_m: float
    technology: str  # "structured-light" | "time-of-flight" | "active-stereo"


def _profile(name, description, width, height, hfov, vfov, fps, near, far, technology):
    return SensorProfile(name, description, Intrinsics.from_fov(width, height, hfov, vfov), fps, near, far, technology)


#: Nominal profiles from the vendors' data sheets (fields of view in degrees).
SENSOR_PROFILES: dict[str, SensorProfile] = {p.name: p for p in (
    _profile("xtion-pro-live", "ASUS Xtion PRO LIVE at 320x240 (the paper's sensor)", 320, 240, 58.0, 45.0, 60.0, 0.5, 3.5, "structured-light"),
    _profile("kinect-v1", "Microsoft Kinect for Xbox 360, 640x480", 640, 480, 57.0, 43.0, 30.0, 0.8, 4.0, "structured-light"),
    _profile("kinect-v2", "Microsoft Kinect for Xbox One, 512x424", 512, 424, 70.6, 60.0, 30.0, 0.5, 4.5, "time-of-flight"),
    _profile("azure-kinect-nfov", "Azure Kinect, NFOV unbinned 640x576", 640, 576, 75.0, 65.0, 30.0, 0.5, 3.86, "time-of-flight"),
    _profile("realsense-d435", "Intel RealSense D435, 848x480", 848, 480, 87.0, 58.0, 90.0, 0.3, 3.0, "active-stereo"),
)}


def sensor_profile(name: str) -> SensorProfile:
    """The profile called ``name`` (see ``SENSOR_PROFILES``); ``ValueError`` lists the choices."""
    try:
        return SENSOR_PROFILES[name]
    except KeyError:
        raise ValueError(f"sensor: expected one of {', '.join(SENSOR_PROFILES)}, got {name!r}") from None
