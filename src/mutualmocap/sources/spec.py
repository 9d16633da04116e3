"""``--source`` (issue 7; docs/sources.md): one string names a source.

| ``--source`` | source |
|---|---|
| ``PATH.mcap`` | a mutualmocap recording |
| ``tum:DIR``, or a folder with ``depth.txt`` | a TUM RGB-D sequence |
| ``rosbag:PATH``, or a ``.bag`` file or a ROS 2 bag folder | a ROS 1 or ROS 2 bag (``--depth-topic`` ...) |
| ``realsense:PATH.bag`` | a RealSense recording (pyrealsense2) |
| ``realsense``, ``realsense:SERIAL`` | a live RealSense camera |
"""

from __future__ import annotations

from pathlib import Path

from .base import Source, SourceError

__all__ = ["open_source", "SOURCE_SYNTAX"]

SOURCE_SYNTAX = "PATH.mcap, tum:DIR, rosbag:PATH, realsense:PATH.bag or realsense[:SERIAL]"


def open_source(spec: str, *, intrinsics=None, up: str = "auto", depth_topic: str | None = None,
                pose_topic: str | None = None, imu_topic: str | None = None,
                camera_info_topic: str | None = None) -> Source:
    """The source ``spec`` names (see the module's table). intrinsics: overrides the source's
    (TUM without a known sensor, a bag without camera info). up: TUM's world's up axis.
    The topics: for ROS bags."""
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"--source: expected {SOURCE_SYNTAX}, got {spec!r}")
    kind, _, rest = spec.partition(":")
    if len(kind) == 1 and rest.startswith("\\"):  # a Windows drive letter, not a kind
        kind, rest = "", spec
    if kind == "tum":
        from .tum import TumSource

        return TumSource(rest, up=up, intrinsics=intrinsics)
    if kind == "rosbag":
        from .rosbag import RosbagSource

        return RosbagSource(rest, depth_topic=depth_topic, pose_topic=pose_topic, imu_topic=imu_topic,
                            camera_info_topic=camera_info_topic, intrinsics=intrinsics)
    if kind == "realsense":
        from .realsense import RealSenseSource

        return RealSenseSource(rest or None)
    if rest and kind not in ("", "file"):
        raise ValueError(f"--source: unknown kind {kind!r} in {spec!r}; expected {SOURCE_SYNTAX}")
    path = Path(spec)
    if path.is_dir():
        if (path / "depth.txt").is_file():
            from .tum import TumSource

            return TumSource(path, up=up, intrinsics=intrinsics)
        if (path / "metadata.yaml").is_file():
            from .rosbag import RosbagSource

            return RosbagSource(path, depth_topic=depth_topic, pose_topic=pose_topic, imu_topic=imu_topic,
                                camera_info_topic=camera_info_topic, intrinsics=intrinsics)
        raise SourceError(f"--source: {path} is a folder but neither a TUM sequence (depth.txt) nor a ROS 2 bag "
                          "(metadata.yaml)")
    if not path.exists():
        raise FileNotFoundError(f"--source: expected {SOURCE_SYNTAX}; {spec} does not exist")
    if path.suffix == ".bag":
        from .rosbag import RosbagSource

        return RosbagSource(path, depth_topic=depth_topic, pose_topic=pose_topic, imu_topic=imu_topic,
                            camera_info_topic=camera_info_topic, intrinsics=intrinsics)
    from .recorded import RecordingSource

    return RecordingSource(path)
