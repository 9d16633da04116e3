"""mutualmocap: mutual motion capture for face-to-face VR/AR with head-mounted RGB-D cameras.

The public API; the compiled core ``mutualmocap._core`` is private.
"""

from .camera import SENSOR_PROFILES, Intrinsics, SensorProfile, sensor_profile
from .correction import BASE_POLICIES, FILL_MODES, CorrectedFrame, DepthCorrector, base_pose
from .io.recording import RecordingWriter, open_recording
from .tracking import JOINT_NAMES, BodyTracker, TrackedPerson, Tracker, TrackerModel
from .node import CONDITIONS, LatestFrame, Node, NodeFrame, NodePerson
from .geometry import (
    LEVEL_CAMERA_AXES,
    RIGID_TOLERANCE,
    camera_angles,
    camera_pose,
    euler_from_rotation,
    invert_rigid,
    rigid,
    rotation_from_euler,
    rotation_x,
    rotation_y,
    rotation_z,
    to_world,
    transform_points,
    validate_rigid,
)

__version__ = "0.1.0"

__all__ = [
    "BASE_POLICIES",
    "JOINT_NAMES",
    "BodyTracker",
    "CONDITIONS",
    "LatestFrame",
    "Node",
    "NodeFrame",
    "NodePerson",
    "TrackedPerson",
    "Tracker",
    "TrackerModel",
    "FILL_MODES",
    "LEVEL_CAMERA_AXES",
    "RIGID_TOLERANCE",
    "SENSOR_PROFILES",
    "CorrectedFrame",
    "RecordingWriter",
    "DepthCorrector",
    "Intrinsics",
    "SensorProfile",
    "base_pose",
    "camera_angles",
    "camera_pose",
    "euler_from_rotation",
    "invert_rigid",
    "open_recording",
    "rigid",
    "rotation_from_euler",
    "rotation_x",
    "rotation_y",
    "rotation_z",
    "sensor_profile",
    "to_world",
    "transform_points",
    "validate_rigid",
]
