"""What every source of depth frames gives (issue 7; docs/sources.md): a :class:`Source` has
the depth camera's ``intrinsics`` and a ``node_id``, and yields :class:`SourceFrame`s in time
order. A frame holds the depth in metres and, where the source has them, the camera's pose in
the world (``world_from_camera``), a colour image, the IMU samples since the previous frame and,
for synthetic recordings, the true joints. Pose sources (:mod:`.poses`) fill in or replace the
pose."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field, replace
from typing import Iterator, Optional

import numpy as np

from ..camera import Intrinsics

__all__ = ["Source", "SourceFrame", "ImuSample", "SourceError", "subsample", "subsampled_intrinsics"]


class SourceError(ValueError):
    """A source that cannot be read: the message names the file or the argument, what was
    expected and what was found."""


@dataclass(frozen=True)
class ImuSample:
    """One inertial sample in the depth camera's axes (OpenCV: x right, y down, z forward):
    ``gyro_rad_s`` (3,) angular velocity, ``accel_m_s2`` (3,) specific force (at rest it points
    up, away from the ground, 9.81 m/s²)."""

    t_ns: int
    gyro_rad_s: np.ndarray
    accel_m_s2: np.ndarray


@dataclass(frozen=True)
class SourceFrame:
    index: int
    timestamp_ns: int
    depth_m: np.ndarray                          # (H, W) float32 metres, 0 = no measurement
    world_from_camera: Optional[np.ndarray]      # (4, 4), None where the source has no pose
    rgb: Optional[np.ndarray] = None             # (H, W, 3) uint8, registered to the depth
    imu: tuple = ()                              # ImuSamples since the previous frame
    world_from_camera_true: Optional[np.ndarray] = None   # synthetic truth: the camera's real pose
    joints_in_world: dict = field(default_factory=dict)   # synthetic truth: {person: (15, 3)}
    joints_visible: dict = field(default_factory=dict)    # synthetic truth: {person: (15,) bool}

    def with_pose(self, world_from_camera) -> "SourceFrame":
        return replace(self, world_from_camera=world_from_camera)


class Source(ABC):
    """A stream of depth frames from one camera. ``len()`` is the frame count where it is known
    (a file), or 0 for a live camera."""

    intrinsics: Intrinsics
    node_id: str
    description: str = ""

    @abstractmethod
    def frames(self) -> Iterator[SourceFrame]:
        """The frames in time order (strictly increasing timestamps)."""

    def __len__(self) -> int:
        return 0

    def close(self) -> None:
        """Releases a device or file; a source is also a context manager."""

    def __enter__(self):
        return self

    def __exit__(self, *_) -> None:
        self.close()


def subsample(depth_m: np.ndarray, intrinsics: Intrinsics, factor: int) -> tuple[np.ndarray, Intrinsics]:
    """Every ``factor``-th pixel of every ``factor``-th row, and the intrinsics of that image:
    for a 640×480 camera and the tracker's 320×240. Depth is taken, never averaged, so that no
    pixel mixes a person with the wall behind them."""
    if factor == 1:
        return depth_m, intrinsics
    K = subsampled_intrinsics(intrinsics, factor)
    return np.ascontiguousarray(depth_m[:K.height * factor:factor, :K.width * factor:factor]), K


def subsampled_intrinsics(intrinsics: Intrinsics, factor: int) -> Intrinsics:
    """The intrinsics of :func:`subsample`'s image."""
    K = intrinsics
    if factor == 1:
        return K
    # pixel i of the new image is pixel factor * i of the old: centres map without a half-pixel shift
    return Intrinsics(K.fx / factor, K.fy / factor, K.cx / factor, K.cy / factor, K.width // factor,
                      K.height // factor)
