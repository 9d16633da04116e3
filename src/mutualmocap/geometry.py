"""Rigid transforms and the paper's rotations.

Conventions (docs/ARCHITECTURE.md): a transform is a 4×4 float64 matrix named ``a_from_b`` with
``p_a = a_from_b @ p_b``; chains read right to left (``world_from_camera = world_from_hmd @
hmd_from_camera``). The world is right-handed, Y up; camera frames use OpenCV axes (x right,
y down, z forward). Angles are radians.

The paper writes a camera orientation as R = Rx(φ) Ry(θ) Rz(ψ) (pitch, yaw, roll), angles
measured from a level camera looking along world +Z. A level OpenCV camera looking along +Z has
its x axis along world −X and its y axis along world −Y, so ``camera_pose`` applies
``LEVEL_CAMERA_AXES = diag(−1, −1, 1)`` first: ``world_from_camera[:3, :3] = Rx(φ) Ry(θ) Rz(ψ)
@ LEVEL_CAMERA_AXES``. Roll then turns about the optical axis, yaw about the vertical, pitch about
the camera's horizontal axis.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "RIGID_TOLERANCE",
    "LEVEL_CAMERA_AXES",
    "rotation_x",
    "rotation_y",
    "rotation_z",
    "rotation_from_euler",
    "euler_from_rotation",
    "rotation_between",
    "rigid",
    "invert_rigid",
    "validate_rigid",
    "transform_points",
    "to_world",
    "camera_pose",
    "camera_angles",
    "quaternion_from_rotation",
    "rotation_from_quaternion",
    "slerp",
]

#: Largest |RᵀR − I| entry (and last-row deviation) for a matrix to count as rigid.
RIGID_TOLERANCE = 1e-6

#: world_from_camera rotation of a level OpenCV camera looking along world +Z.
LEVEL_CAMERA_AXES = np.diag([-1.0, -1.0, 1.0])
LEVEL_CAMERA_AXES.setflags(write=False)


def rotation_x(angle_rad: float) -> np.ndarray:
    """Right-handed rotation about X by ``angle_rad``: (3, 3) float64."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rotation_y(angle_rad: float) -> np.ndarray:
    """Right-handed rotation about Y by ``angle_rad``: (3, 3) float64."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rotation_z(angle_rad: float) -> np.ndarray:
    """Right-handed rotation about Z by ``angle_rad``: (3, 3) float64."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_from_euler(pitch_rad: float, yaw_rad: float, roll_rad: float) -> np.ndarray:
    """The paper's Eq. 1, R = Rx(φ) Ry(θ) Rz(ψ), as a (3, 3) float64 matrix.

    >>> R = rotation_from_euler(0.1, 0.2, 0.3)
    >>> np.allclose(euler_from_rotation(R), (0.1, 0.2, 0.3))
    True
    """
    for name, value in (("pitch_rad", pitch_rad), ("yaw_rad", yaw_rad), ("roll_rad", roll_rad)):
        if not math.isfinite(value):
            raise ValueError(f"{name}: expected a finite angle in radians, got {value!r}")
    return rotation_x(pitch_rad) @ rotation_y(yaw_rad) @ rotation_z(roll_rad)


def euler_from_rotation(rotation: np.ndarray) -> tuple[float, float, float]:
    """Inverse of :func:`rotation_from_euler`: (pitch, yaw, roll) in radians.

    Yaw is in [−π/2, π/2]; pitch and roll in (−π, π]. At yaw = ±π/2 (gimbal lock) only
    pitch ± roll is defined; roll is then reported as 0.
    """
    r = _as_matrix(rotation, (3, 3), "rotation")
    # R = Rx Ry Rz gives R[0, 2] = sin θ, R[1, 2] = −sin φ cos θ, R[2, 2] = cos φ cos θ,
    # R[0, 1] = −cos θ sin ψ, R[0, 0] = cos θ cos ψ.
    sin_yaw = float(np.clip(r[0, 2], -1.0, 1.0))
    cos_yaw = math.hypot(r[0, 0], r[0, 1])
    yaw = math.atan2(sin_yaw, cos_yaw)
    if cos_yaw > 1e-9:
        pitch = math.atan2(-r[1, 2], r[2, 2])
        roll = math.atan2(-r[0, 1], r[0, 0])
    else:
        # cos θ = 0: R[2, 1] = sin(φ ± ψ), R[1, 1] = cos(φ ± ψ); put it all in pitch.
        pitch = math.atan2(r[2, 1], r[1, 1])
        roll = 0.0
    return pitch, yaw, roll


def rotation_between(u, v) -> np.ndarray:
    """The rotation (3, 3) taking unit vector ``u`` onto unit vector ``v`` by the smallest angle
    (for opposite vectors, a half turn about an axis perpendicular to ``u``).

    >>> np.round(rotation_between([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]) @ [1.0, 0.0, 0.0], 6) + 0.0
    array([0., 1., 0.])
    """
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    axis = np.cross(u, v)
    sine, cosine = float(np.linalg.norm(axis)), float(np.dot(u, v))
    if sine < 1e-12:
        if cosine > 0:
            return np.eye(3)
        helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        axis = np.cross(u, helper)
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)  # a half turn about a perpendicular axis
    k = axis / sine
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + sine * K + (1.0 - cosine) * (K @ K)


def rigid(rotation: np.ndarray, translation) -> np.ndarray:
    """A (4, 4) float64 rigid matrix from a (3, 3) rotation and a (3,) translation."""
    m = np.eye(4)
    m[:3, :3] = _as_matrix(rotation, (3, 3), "rotation")
    t = np.asarray(translation, dtype=np.float64)
    if t.shape != (3,):
        raise ValueError(f"translation: expected shape (3,), got {t.shape}")
    m[:3, 3] = t
    return m


def validate_rigid(a_from_b, name: str = "transform", tolerance: float = RIGID_TOLERANCE) -> np.ndarray:
    """Return ``a_from_b`` as a C-contiguous (4, 4) float64 array, or raise ``ValueError``.

    Rigid means: finite; rotation block orthonormal with determinant +1 (max |RᵀR − I| ≤
    ``tolerance``); last row 0 0 0 1 within ``tolerance``. The error names ``name``.
    """
    m = _as_matrix(a_from_b, (4, 4), name)
    # Plain floats: sixteen numbers are checked faster in Python than by a dozen NumPy calls,
    # and this runs on every corrected frame.
    rows = m.tolist()
    (r00, r01, r02, _), (r10, r11, r12, _), (r20, r21, r22, _), last = rows
    if not all(math.isfinite(v) for row in rows for v in row):
        raise ValueError(f"{name}: expected a finite rigid 4x4 matrix, got non-finite values {m.tolist()}")
    if abs(last[0]) + abs(last[1]) + abs(last[2]) + abs(last[3] - 1.0) > tolerance:
        raise ValueError(f"{name}: expected the last row to be 0 0 0 1, got {last}")
    # max |RᵀR − I| over the upper triangle (columns i and j), written out: generators over
    # the nine entries cost more than the rest of the check
    error = max(abs(r00 * r00 + r10 * r10 + r20 * r20 - 1.0),
                abs(r01 * r01 + r11 * r11 + r21 * r21 - 1.0),
                abs(r02 * r02 + r12 * r12 + r22 * r22 - 1.0),
                abs(r00 * r01 + r10 * r11 + r20 * r21),
                abs(r00 * r02 + r10 * r12 + r20 * r22),
                abs(r01 * r02 + r11 * r12 + r21 * r22))
    det = (r00 * (r11 * r22 - r12 * r21) - r01 * (r10 * r22 - r12 * r20)
           + r02 * (r10 * r21 - r11 * r20))
    if error > tolerance or det < 0:
        raise ValueError(
            f"{name}: expected a rotation (orthonormal within {tolerance}, determinant +1), "
            f"got |R^T R - I| = {error:.3g} and det = {det:.6g}"
        )
    return np.ascontiguousarray(m)


def invert_rigid(a_from_b) -> np.ndarray:
    """``b_from_a`` from ``a_from_b`` (uses Rᵀ, exact for a rigid matrix)."""
    m = validate_rigid(a_from_b, "a_from_b")
    inv = np.eye(4)
    inv[:3, :3] = m[:3, :3].T
    inv[:3, 3] = -m[:3, :3].T @ m[:3, 3]
    return inv


def transform_points(a_from_b, points_in_b) -> np.ndarray:
    """``points_in_a`` (N, 3) float64 from ``points_in_b`` (N, 3) or (3,)."""
    m = validate_rigid(a_from_b, "a_from_b")
    p = np.asarray(points_in_b, dtype=np.float64)
    single = p.shape == (3,)
    p2 = p.reshape(1, 3) if single else p
    if p2.ndim != 2 or p2.shape[1] != 3:
        raise ValueError(f"points: expected shape (N, 3) or (3,), got {p.shape}")
    out = p2 @ m[:3, :3].T + m[:3, 3]
    return out[0] if single else out


def to_world(joints_in_base, world_from_base) -> np.ndarray:
    """The paper's Eq. 6: ``joints_in_world = world_from_base @ joints_in_base``; (N, 3) metres.

    >>> to_world(np.zeros((1, 3)), rigid(np.eye(3), [1.0, 2.0, 3.0])).tolist()
    [[1.0, 2.0, 3.0]]
    """
    p = np.asarray(joints_in_base, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"joints_in_base: expected shape (N, 3), got {p.shape}")
    return transform_points(validate_rigid(world_from_base, "world_from_base"), p)


def camera_pose(position_in_world=(0.0, 0.0, 0.0), *, pitch_rad: float = 0.0, yaw_rad: float = 0.0,
                roll_rad: float = 0.0) -> np.ndarray:
    """``world_from_camera`` of an OpenCV camera at ``position_in_world`` with the paper's angles.

    Rotation = Rx(pitch) Ry(yaw) Rz(roll) @ LEVEL_CAMERA_AXES (module docstring). With all angles
    0 the camera is level and looks along world +Z.
    """
    return rigid(rotation_from_euler(pitch_rad, yaw_rad, roll_rad) @ LEVEL_CAMERA_AXES, position_in_world)


def camera_angles(world_from_camera) -> tuple[float, float, float]:
    """(pitch, yaw, roll) in radians of a camera pose, the inverse of :func:`camera_pose`."""
    m = validate_rigid(world_from_camera, "world_from_camera")
    return euler_from_rotation(m[:3, :3] @ LEVEL_CAMERA_AXES.T)


def quaternion_from_rotation(rotation) -> np.ndarray:
    """Unit quaternions (w, x, y, z), w >= 0, of rotation matrices (..., 3, 3) -> (..., 4).

    Shepperd's method: the largest of 1 + trace and 1 + 2 R_ii - trace picks the stable
    formula, so it is accurate for every rotation.

    >>> np.round(quaternion_from_rotation(rotation_z(math.pi / 2)), 6)
    array([0.707107, 0.      , 0.      , 0.707107])
    """
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape[-2:] != (3, 3):
        raise ValueError(f"rotation: expected shape (..., 3, 3), got {r.shape}")
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    trace = m00 + m11 + m22
    candidates = np.stack([1 + trace, 1 + 2 * m00 - trace, 1 + 2 * m11 - trace,
                           1 + 2 * m22 - trace], axis=-1)
    pick = np.argmax(candidates, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(candidates, pick[..., None], -1)[..., 0], 1e-300))
    q = np.empty(r.shape[:-2] + (4,))
    # each row: the quaternion scaled by 2 * (its largest component) = s, then divided by 2s
    w = [s, (r[..., 2, 1] - r[..., 1, 2]) / s, (r[..., 0, 2] - r[..., 2, 0]) / s,
         (r[..., 1, 0] - r[..., 0, 1]) / s]
    x = [(r[..., 2, 1] - r[..., 1, 2]) / s, s, (r[..., 0, 1] + r[..., 1, 0]) / s,
         (r[..., 0, 2] + r[..., 2, 0]) / s]
    y = [(r[..., 0, 2] - r[..., 2, 0]) / s, (r[..., 0, 1] + r[..., 1, 0]) / s, s,
         (r[..., 1, 2] + r[..., 2, 1]) / s]
    z = [(r[..., 1, 0] - r[..., 0, 1]) / s, (r[..., 0, 2] + r[..., 2, 0]) / s,
         (r[..., 1, 2] + r[..., 2, 1]) / s, s]
    for k, component in enumerate((w, x, y, z)):
        q[..., k] = np.choose(pick, component) / 2
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def rotation_from_quaternion(quaternion) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of quaternions (w, x, y, z) (..., 4), normalised first.

    >>> np.allclose(rotation_from_quaternion([math.cos(0.3), 0, math.sin(0.3), 0]), rotation_y(0.6))
    True
    """
    q = np.asarray(quaternion, dtype=np.float64)
    if q.shape[-1:] != (4,):
        raise ValueError(f"quaternion: expected shape (..., 4), got {q.shape}")
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if not np.all(np.isfinite(norm)) or np.any(norm == 0):
        raise ValueError("quaternion: expected finite, non-zero quaternions")
    w, x, y, z = np.moveaxis(q / norm, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def slerp(q0, q1, t) -> np.ndarray:
    """Spherical interpolation of unit quaternions (..., 4) at fractions t (broadcast, 0 -> q0,
    1 -> q1), along the shorter arc.

    >>> np.round(slerp([1, 0, 0, 0], [0, 0, 0, 1], 0.5), 6)
    array([0.707107, 0.      , 0.      , 0.707107])
    """
    a = np.asarray(q0, dtype=np.float64)
    b = np.asarray(q1, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(dot < 0, -b, b)
    dot = np.abs(dot)
    angle = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(angle)
    near = sin < 1e-9  # nearly equal: linear interpolation is exact enough
    safe = np.where(near, 1.0, sin)
    wa = np.where(near, 1 - t, np.sin((1 - t) * angle) / safe)
    wb = np.where(near, t, np.sin(t * angle) / safe)
    q = wa * a + wb * b
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _as_matrix(value, shape: tuple[int, int], name: str) -> np.ndarray:
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: expected a {shape[0]}x{shape[1]} array of numbers, got {type(value).__name__}") from exc
    if m.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {m.shape}")
    return m
