"""Pose sources (issue 7; docs/sources.md): where each frame's ``world_from_camera`` comes from.

- ``source``: the source's own poses (a recording's, TUM's ground truth, a ROS pose topic).
- a TUM trajectory file: recorded poses, interpolated to the frame times (:mod:`.trajectory`).
- ``imu``: the source's IMU stream through :class:`~.imu.OrientationFilter`; orientation only,
  the camera at a fixed ``height_m``. Enough for the ``level`` Base, which needs only gravity.
- ``floor``: no IMU at all: gravity and the camera's height from the floor in each depth image
  (:mod:`.floor`); a frame without a floor keeps the last one found.

With a mount (``hmd_from_camera``, :mod:`.mount`), the poses given are the headset's and the
camera's follow through the mount: ``world_from_camera = world_from_hmd @ hmd_from_camera``.
IMU and floor poses are the camera's own, so a mount does not apply to them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import numpy as np

from ..geometry import rigid
from .base import ImuSample, Source, SourceError, SourceFrame

__all__ = ["PosedSource", "POSE_SOURCES"]

POSE_SOURCES = ("source", "imu", "floor")


class PosedSource(Source):
    """``source`` with its frames' poses from ``pose``: one of :data:`POSE_SOURCES` or the path
    of a TUM trajectory file. Frames that get no pose keep ``world_from_camera`` None (the
    caller skips and counts them). ``stats`` counts frames by what happened."""

    def __init__(self, source: Source, pose: str = "source", *, hmd_from_camera=None, height_m: float = 1.6,
                 camera_from_imu=None):
        self.source = source
        self.intrinsics = source.intrinsics
        self.node_id = source.node_id
        self.pose = pose
        self.hmd_from_camera = None if hmd_from_camera is None else np.asarray(hmd_from_camera, np.float64)
        self.trajectory = None
        if pose not in POSE_SOURCES:
            from .trajectory import Trajectory

            if not Path(pose).is_file():
                raise FileNotFoundError(f"--pose: expected {', '.join(POSE_SOURCES)} or a TUM trajectory file, "
                                        f"{pose} is neither")
            self.trajectory = Trajectory.read_tum(pose)
        elif pose == "imu" and not getattr(source, "has_imu", False):
            raise SourceError(f"--pose imu: {source.description or source.node_id} has no IMU stream")
        elif self.hmd_from_camera is not None and pose != "source":
            raise ValueError(f"--mount: the {pose} pose is the camera's own; a mount applies to headset poses "
                             "(--pose source or a trajectory file)")
        self.height_m = float(height_m)
        self.camera_from_imu = np.eye(3) if camera_from_imu is None else np.asarray(camera_from_imu, np.float64)
        self.description = f"{source.description}; poses: {pose}"
        self.stats = {"posed": 0, "without_pose": 0}

    def __len__(self) -> int:
        return len(self.source)

    def close(self) -> None:
        self.source.close()

    def frames(self) -> Iterator[SourceFrame]:
        from .floor import find_floor, world_from_camera_on_floor
        from .imu import OrientationFilter

        imu = OrientationFilter() if self.pose == "imu" else None
        last_imu_ns = None
        last_floor = None
        for frame in self.source.frames():
            if self.pose == "source":
                pose = frame.world_from_camera
            elif self.trajectory is not None:
                pose = self.trajectory.at(frame.timestamp_ns)
            elif imu is not None:
                rotation = None
                for sample in frame.imu:
                    if last_imu_ns is not None and sample.t_ns <= last_imu_ns:
                        continue  # a repeated or late sample: the filter integrates forward only
                    last_imu_ns = sample.t_ns
                    rotation = imu.update(ImuSample(sample.t_ns, self.camera_from_imu @ sample.gyro_rad_s,
                                                    self.camera_from_imu @ sample.accel_m_s2))
                if rotation is None and imu.ready:
                    rotation = imu.rotation
                pose = None if rotation is None else rigid(rotation, [0.0, self.height_m, 0.0])
            else:
                floor = find_floor(frame.depth_m, self.intrinsics)
                last_floor = floor if floor is not None else last_floor
                pose = None if last_floor is None else world_from_camera_on_floor(last_floor)
            if pose is not None and self.hmd_from_camera is not None:
                pose = pose @ self.hmd_from_camera
            self.stats["posed" if pose is not None else "without_pose"] += 1
            yield frame.with_pose(pose)

