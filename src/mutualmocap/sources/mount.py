"""The headset-to-camera mount ``hmd_from_camera`` from a config file (issue 7;
docs/mounting.md says how to measure it).

The file is TOML with one table::

    [mount]
    position_m = [0.0, 0.07, 0.09]   # the camera's optical centre in the HMD frame
    pitch_down_deg = 10.0            # optical axis turned down from the HMD's forward
    yaw_left_deg = 0.0               # ... turned to the wearer's left
    roll_deg = 0.0                   # the camera turned about its optical axis (clockwise as it looks)

or, instead of the angles, ``hmd_from_camera = [[...], [...], [...], [...]]`` (a rigid 4×4,
rows). The HMD frame is the project's (docs/headset.md): origin between the eyes, x to the
wearer's left, y up, z forward; the camera's axes are OpenCV's. With every angle 0 the camera
looks along the HMD's forward, upright.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np

from ..geometry import LEVEL_CAMERA_AXES, rigid, rotation_x, rotation_y, rotation_z, validate_rigid
from .base import SourceError

__all__ = ["load_mount", "mount_from_angles"]

_KEYS = {"position_m", "pitch_down_deg", "yaw_left_deg", "roll_deg", "hmd_from_camera"}


def mount_from_angles(position_m=(0.0, 0.07, 0.09), pitch_down_deg: float = 10.0, yaw_left_deg: float = 0.0,
                      roll_deg: float = 0.0) -> np.ndarray:
    """``hmd_from_camera`` (4, 4) = Ry(yaw_left) Rx(pitch_down) LEVEL_CAMERA_AXES Rz(roll), at
    ``position_m`` in the HMD frame."""
    for name, value in (("pitch_down_deg", pitch_down_deg), ("yaw_left_deg", yaw_left_deg), ("roll_deg", roll_deg)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and -180 <= value <= 180):
            raise ValueError(f"{name}: expected an angle in [-180, 180] degrees, got {value!r}")
    position = np.asarray(position_m, dtype=np.float64)
    if position.shape != (3,) or not np.isfinite(position).all() or np.abs(position).max() > 1.0:
        raise ValueError(f"position_m: expected 3 finite metres within 1 m of the eyes, got {position_m!r}")
    rotation = (rotation_y(math.radians(yaw_left_deg)) @ rotation_x(math.radians(pitch_down_deg))
                @ LEVEL_CAMERA_AXES @ rotation_z(math.radians(roll_deg)))
    return rigid(rotation, position)


def load_mount(path) -> np.ndarray:
    """``hmd_from_camera`` (4, 4) from a mount file; errors name the file and the key."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"--mount: no such file {str(path)!r}")
    try:
        config = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise SourceError(f"--mount: {path} is not valid TOML ({error})") from None
    table = config.get("mount")
    if not isinstance(table, dict):
        raise SourceError(f"--mount: {path} has no [mount] table")
    unknown = set(table) - _KEYS
    if unknown:
        raise SourceError(f"--mount: {path}: unknown key(s) {', '.join(sorted(unknown))}; expected {', '.join(sorted(_KEYS))}")
    if "hmd_from_camera" in table:
        if set(table) != {"hmd_from_camera"}:
            raise SourceError(f"--mount: {path}: give hmd_from_camera alone, or position_m and the angles, not both")
        try:
            return validate_rigid(np.asarray(table["hmd_from_camera"], dtype=np.float64), f"{path}: hmd_from_camera")
        except (ValueError, TypeError) as error:
            raise SourceError(f"--mount: {error}") from None
    try:
        return mount_from_angles(table.get("position_m", (0.0, 0.07, 0.09)), table.get("pitch_down_deg", 0.0),
                                 table.get("yaw_left_deg", 0.0), table.get("roll_deg", 0.0))
    except ValueError as error:
        raise SourceError(f"--mount: {path}: {error}") from None
