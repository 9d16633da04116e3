"""Recorded poses: a trajectory of timestamped rigid poses, read from and written to TUM's
trajectory format, interpolated to frame times (issue 7; docs/sources.md).

TUM lines are ``timestamp tx ty tz qx qy qz qw``: seconds (any epoch), the position in metres
and the orientation as a unit quaternion, x y z first; ``#`` starts a comment. Each line is the
pose of the tracked frame (for TUM RGB-D: the colour camera's optical centre, OpenCV axes) in the
trajectory's world, that is ``world_from_camera``.

Between two samples the position is interpolated linearly and the orientation by slerp; a
frame time outside the trajectory, or between two samples further apart than ``max_gap_s`` (a
dropout of the motion capture), has no pose.
"""

from __future__ import annotations

import math
import re
from decimal import Decimal, InvalidOperation
from pathlib import Path

import numpy as np

from ..geometry import quaternion_from_rotation, rotation_from_quaternion, slerp, validate_rigid
from .base import SourceError

__all__ = ["Trajectory", "parse_seconds_ns", "format_seconds"]

_SPLIT = re.compile(r"[\s,]+")


def parse_seconds_ns(text: str) -> int:
    """A decimal time in seconds, as written (``1305031102.175304``), to integer ns, exactly:
    a float would lose the microseconds of a Unix time."""
    try:
        value = Decimal(text)
    except InvalidOperation:
        raise ValueError(f"expected a time in seconds, got {text!r}") from None
    if not value.is_finite():
        raise ValueError(f"expected a finite time in seconds, got {text!r}")
    return int((value * 1_000_000_000).to_integral_value())


class Trajectory:
    """Timestamped poses ``world_from_camera`` (N, 4, 4) at strictly increasing ``times_ns`` (N,)."""

    def __init__(self, times_ns, poses, *, max_gap_s: float = 0.1, source: str = "trajectory"):
        times = np.asarray(times_ns, dtype=np.int64)
        poses = np.asarray(poses, dtype=np.float64)
        if times.ndim != 1 or len(times) < 1 or poses.shape != (len(times), 4, 4):
            raise SourceError(f"{source}: expected N >= 1 times and (N, 4, 4) poses, got {times.shape} and {poses.shape}")
        if np.any(np.diff(times) <= 0):
            k = int(np.argmax(np.diff(times) <= 0)) + 1
            raise SourceError(f"{source}: expected increasing times, sample {k} at {times[k]} ns follows {times[k - 1]} ns")
        for k, pose in enumerate(poses):
            try:
                validate_rigid(pose, f"{source} pose {k}")
            except ValueError as error:
                raise SourceError(str(error)) from None
        if not (math.isfinite(max_gap_s) and max_gap_s > 0):
            raise ValueError(f"max_gap_s: expected a positive duration, got {max_gap_s}")
        self.times_ns = times
        self.poses = poses
        self.max_gap_ns = int(max_gap_s * 1e9)
        self.source = source
        self._quaternions = quaternion_from_rotation(poses[:, :3, :3])

    def __len__(self) -> int:
        return len(self.times_ns)

    @classmethod
    def read_tum(cls, path, *, max_gap_s: float = 0.1) -> "Trajectory":
        """Reads a TUM trajectory file; errors name the file and the line."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"trajectory: no such file {str(path)!r}")
        times, poses = [], []
        with open(path, encoding="utf-8", errors="replace") as f:
            for number, line in enumerate(f, 1):
                line = line.strip()
                if not line or line.startswith("#"):
                    continue
                fields = _SPLIT.split(line)
                if len(fields) != 8:
                    raise SourceError(f"{path}:{number}: expected 8 fields 'timestamp tx ty tz qx qy qz qw', "
                                      f"got {len(fields)}: {line[:60]!r}")
                try:
                    t_ns = parse_seconds_ns(fields[0])
                    values = [float(v) for v in fields[1:]]
                except ValueError as error:
                    raise SourceError(f"{path}:{number}: {error}") from None
                if not all(math.isfinite(v) for v in values):
                    raise SourceError(f"{path}:{number}: expected finite numbers, got {line[:60]!r}")
                qx, qy, qz, qw = values[3:]
                norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
                if abs(norm - 1.0) > 0.01:
                    raise SourceError(f"{path}:{number}: expected a unit quaternion, its norm is {norm:.4f}")
                pose = np.eye(4)
                pose[:3, :3] = rotation_from_quaternion([qw, qx, qy, qz])
                pose[:3, 3] = values[:3]
                times.append(t_ns)
                poses.append(pose)
        if not times:
            raise SourceError(f"{path}: no poses (every line is empty or a comment)")
        order = np.argsort(times, kind="stable")
        times_sorted = np.asarray(times, np.int64)[order]
        duplicate = np.flatnonzero(np.diff(times_sorted) == 0)
        if duplicate.size:
            raise SourceError(f"{path}: two poses at the same time {times_sorted[duplicate[0]] / 1e9:.6f} s")
        return cls(times_sorted, np.asarray(poses)[order], max_gap_s=max_gap_s, source=str(path))

    def write_tum(self, path) -> Path:
        """Writes the trajectory as a TUM file (atomically)."""
        from ..io.atomic import atomic_file

        lines = ["# timestamp tx ty tz qx qy qz qw (written by mutualmocap)"]
        for t_ns, pose, (w, x, y, z) in zip(self.times_ns, self.poses, self._quaternions):
            tx, ty, tz = pose[:3, 3]
            lines.append(f"{format_seconds(int(t_ns))} {tx:.6f} {ty:.6f} {tz:.6f} {x:.7f} {y:.7f} {z:.7f} {w:.7f}")
        with atomic_file(path, "w") as f:
            f.write("\n".join(lines) + "\n")
        return Path(path)

    def at(self, t_ns: int):
        """The pose (4, 4) at ``t_ns``, interpolated; None outside the trajectory or in a gap."""
        times = self.times_ns
        k = int(np.searchsorted(times, t_ns, side="right"))
        if k == 0:
            return None
        if k == len(times):
            return self.poses[-1].copy() if times[-1] == t_ns else None
        t0, t1 = int(times[k - 1]), int(times[k])
        if t0 == t_ns:
            return self.poses[k - 1].copy()
        if t1 - t0 > self.max_gap_ns:
            return None
        u = (t_ns - t0) / (t1 - t0)
        pose = np.eye(4)
        pose[:3, :3] = rotation_from_quaternion(slerp(self._quaternions[k - 1], self._quaternions[k], u))
        pose[:3, 3] = (1 - u) * self.poses[k - 1, :3, 3] + u * self.poses[k, :3, 3]
        return pose


def format_seconds(t_ns: int) -> str:
    """ns as seconds with 6 decimals (TUM's resolution), exactly."""
    sign = "-" if t_ns < 0 else ""
    t_us = (abs(t_ns) + 500) // 1000
    return f"{sign}{t_us // 1_000_000}.{t_us % 1_000_000:06d}"
