"""Orientation from an IMU (issue 7; docs/sources.md): gyroscope and accelerometer fused by a
complementary filter with gyroscope-bias estimation (after Mahony et al., "Nonlinear
complementary filters on the special orthogonal group", IEEE TAC 2008).

The gyroscope is integrated; the accelerometer, where it measures about gravity alone, pulls
the estimated "up" towards the measured one with gain ``kp`` (rad/s per unit of error: tilt
errors decay with a time constant of 1/kp seconds) and feeds the bias estimate with gain
``ki``. Samples whose specific force differs from g by more than ``accel_gate`` (a share of g)
are moving too hard to show gravity and only integrate.

What it gives is what the ``level`` Base needs: gravity in the camera, to a degree or two. The
heading comes from the gyroscope alone (an accelerometer cannot see it), so it drifts with the
bias about the vertical; the filter reports it but nothing here relies on it.

Gains (defaults, docs/sources.md): kp = 0.5 (a 2 s time constant: head accelerations of a
few m/s² last well under that, so they hardly tilt the estimate) and ki = 0.05 (a gyroscope
bias of 0.5°/s settles in about 20 s). Measured on 60 s of synthetic head motion with MEMS-like
noise and bias (tests/test_sources.py): the tilt stays within 2° after the first second.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import LEVEL_CAMERA_AXES, rotation_between, rotation_from_quaternion
from .base import ImuSample

__all__ = ["OrientationFilter", "GRAVITY_M_S2"]

GRAVITY_M_S2 = 9.80665
_UP = np.array([0.0, 1.0, 0.0])


def _multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions (w, x, y, z)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


class OrientationFilter:
    """The camera's orientation ``world_from_camera`` (3, 3) from :class:`~.base.ImuSample`s in
    the camera's axes, in time order. The first sample's accelerometer sets the tilt; the heading
    starts along world +Z."""

    def __init__(self, *, kp: float = 0.5, ki: float = 0.05, accel_gate: float = 0.15,
                 gravity_m_s2: float = GRAVITY_M_S2, max_step_s: float = 0.1):
        for name, value in (("kp", kp), ("ki", ki), ("accel_gate", accel_gate)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: expected a finite gain >= 0, got {value!r}")
        self.kp, self.ki, self.accel_gate, self.gravity = kp, ki, accel_gate, gravity_m_s2
        self.max_step_ns = int(max_step_s * 1e9)
        self.bias_rad_s = np.zeros(3)
        self._q: np.ndarray | None = None
        self._last_ns: int | None = None

    @property
    def ready(self) -> bool:
        return self._q is not None

    @property
    def rotation(self) -> np.ndarray:
        """``world_from_camera`` rotation (3, 3) now."""
        if self._q is None:
            raise RuntimeError("OrientationFilter: no sample yet")
        return rotation_from_quaternion(self._q)

    def update(self, sample: ImuSample) -> np.ndarray:
        """Takes one sample; returns the rotation after it."""
        gyro = np.asarray(sample.gyro_rad_s, dtype=np.float64)
        accel = np.asarray(sample.accel_m_s2, dtype=np.float64)
        if gyro.shape != (3,) or accel.shape != (3,) or not (np.isfinite(gyro).all() and np.isfinite(accel).all()):
            raise ValueError(f"imu sample at {sample.t_ns} ns: expected finite gyro_rad_s (3,) and accel_m_s2 (3,)")
        norm = float(np.linalg.norm(accel))
        if self._q is None:
            if norm < 0.5 * self.gravity:
                return None  # free fall or no accelerometer yet: wait for gravity
            self._q = self._initial(accel / norm)
            self._last_ns = int(sample.t_ns)
            return self.rotation
        step_ns = int(sample.t_ns) - self._last_ns
        if step_ns <= 0:
            raise ValueError(f"imu sample at {sample.t_ns} ns: expected increasing times, the last was {self._last_ns} ns")
        self._last_ns = int(sample.t_ns)
        # a long gap (a dropped stream) is not integrated across: the gyro rate is unknown there
        dt = min(step_ns, self.max_step_ns) * 1e-9
        rate = gyro - self.bias_rad_s
        if norm > 0 and abs(norm - self.gravity) <= self.accel_gate * self.gravity:
            up_measured = accel / norm
            up_estimated = rotation_from_quaternion(self._q).T @ _UP  # world up, in the camera
            error = np.cross(up_measured, up_estimated)
            rate = rate + self.kp * error
            self.bias_rad_s = self.bias_rad_s - self.ki * error * dt
        angle = float(np.linalg.norm(rate)) * dt
        if angle > 0:
            axis = rate / np.linalg.norm(rate)
            step = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])
            self._q = _multiply(self._q, step)
            self._q /= np.linalg.norm(self._q)
        return self.rotation

    @staticmethod
    def _initial(up_in_camera: np.ndarray) -> np.ndarray:
        from ..geometry import quaternion_from_rotation

        # level the camera by the smallest rotation, then face world +Z
        level_from_camera = rotation_between(-up_in_camera, np.array([0.0, 1.0, 0.0]))
        return quaternion_from_rotation(LEVEL_CAMERA_AXES @ level_from_camera)
