"""Sources of depth frames and their poses (issue 7; docs/sources.md)."""

from .base import ImuSample, Source, SourceError, SourceFrame, subsample, subsampled_intrinsics
from .floor import Floor, find_floor, world_from_camera_on_floor
from .imu import OrientationFilter
from .mount import load_mount, mount_from_angles
from .poses import POSE_SOURCES, PosedSource
from .recorded import RecordingSource
from .spec import SOURCE_SYNTAX, open_source
from .trajectory import Trajectory
from .tum import TumSource, write_tum

__all__ = ["Floor", "ImuSample", "OrientationFilter", "POSE_SOURCES", "PosedSource", "RecordingSource",
           "SOURCE_SYNTAX", "Source", "SourceError", "SourceFrame", "Trajectory", "TumSource", "find_floor",
           "load_mount", "mount_from_angles", "open_source", "subsample", "subsampled_intrinsics",
           "world_from_camera_on_floor", "write_tum"]
