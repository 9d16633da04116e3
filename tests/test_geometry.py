"""mutualmocap.geometry: the paper's rotations, rigid transforms and their validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mutualmocap as mm


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=float)


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=float)


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=float)


def test_elementary_rotations_are_right_handed():
    q = math.pi / 2
    np.testing.assert_allclose(mm.rotation_x(q) @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(mm.rotation_y(q) @ [0, 0, 1], [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(mm.rotation_z(q) @ [1, 0, 0], [0, 1, 0], atol=1e-15)


@pytest.mark.parametrize("angles", [(0.1, 0.2, 0.3), (-1.2, 0.7, 2.9), (3.0, -1.5, -3.0)])
def test_rotation_from_euler_is_rx_ry_rz(angles):
    p, y, r = angles
    expected = _rx(p) @ _ry(y) @ _rz(r)
    np.testing.assert_allclose(mm.rotation_from_euler(p, y, r), expected, atol=1e-15)
    # and not another order
    assert not np.allclose(mm.rotation_from_euler(p, y, r), _rz(r) @ _ry(y) @ _rx(p))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("which", ["pitch_rad", "yaw_rad", "roll_rad"])
def test_rotation_from_euler_rejects_non_finite(bad, which):
    kwargs = {"pitch_rad": 0.0, "yaw_rad": 0.0, "roll_rad": 0.0, which: bad}
    with pytest.raises(ValueError, match=which):
        mm.rotation_from_euler(**kwargs)


def test_euler_round_trip_random():
    rng = np.random.default_rng(1)
    for _ in range(500):
        p = rng.uniform(-math.pi + 1e-9, math.pi)
        y = rng.uniform(-math.pi / 2 + 1e-3, math.pi / 2 - 1e-3)
        r = rng.uniform(-math.pi + 1e-9, math.pi)
        got = mm.euler_from_rotation(mm.rotation_from_euler(p, y, r))
        np.testing.assert_allclose(got, (p, y, r), atol=1e-9)


@pytest.mark.parametrize("yaw_sign", [1.0, -1.0])
@pytest.mark.parametrize("offset", [0.0, 1e-13, 1e-9, 1e-6, 1e-4])
def test_euler_near_gimbal_lock_reproduces_matrix(yaw_sign, offset):
    rng = np.random.default_rng(2)
    for _ in range(50):
        p, r = rng.uniform(-math.pi, math.pi, 2)
        yaw = yaw_sign * (math.pi / 2 - offset)
        R = mm.rotation_from_euler(p, yaw, r)
        got = mm.euler_from_rotation(R)
        assert all(math.isfinite(a) for a in got)
        assert -math.pi / 2 <= got[1] <= math.pi / 2
        # the angles need not be the same ones, but they must give back the same rotation. The
        # gimbal-lock branch is taken while |sin yaw| >= 1 - 1e-12, i.e. cos yaw up to ~1.4e-6,
        # and dropping roll there costs up to ~2 cos(yaw) per entry (see the report).
        atol = 2.0 * math.cos(yaw) + 1e-9
        np.testing.assert_allclose(mm.rotation_from_euler(*got), R, atol=atol)


@pytest.mark.parametrize("yaw", [math.pi / 2, -math.pi / 2])
def test_euler_exact_gimbal_lock_reports_zero_roll(yaw):
    R = mm.rotation_from_euler(0.4, yaw, 0.3)
    p, y, r = mm.euler_from_rotation(R)
    assert r == 0.0
    assert y == pytest.approx(yaw)
    np.testing.assert_allclose(mm.rotation_from_euler(p, y, r), R, atol=1e-12)


def test_euler_from_rotation_rejects_wrong_shape():
    with pytest.raises(ValueError, match="rotation"):
        mm.euler_from_rotation(np.eye(4))


def test_camera_pose_zero_angles_axes():
    M = mm.camera_pose((1.0, 2.0, 3.0))
    np.testing.assert_array_equal(M[:3, 0], [-1, 0, 0])  # x right = world -X
    np.testing.assert_array_equal(M[:3, 1], [0, -1, 0])  # y down = world -Y
    np.testing.assert_array_equal(M[:3, 2], [0, 0, 1])   # looks along world +Z
    np.testing.assert_array_equal(M[:3, 3], [1, 2, 3])
    np.testing.assert_array_equal(M[3], [0, 0, 0, 1])
    np.testing.assert_array_equal(mm.LEVEL_CAMERA_AXES, np.diag([-1.0, -1.0, 1.0]))


def test_camera_pose_yaw_turns_about_vertical():
    M = mm.camera_pose(yaw_rad=math.pi / 2)
    np.testing.assert_allclose(M[:3, 2], [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(M[:3, 1], [0, -1, 0], atol=1e-15)


def test_camera_pose_is_rotation_times_level_axes():
    p, y, r = 0.3, -0.4, 1.1
    M = mm.camera_pose((0, 0, 0), pitch_rad=p, yaw_rad=y, roll_rad=r)
    np.testing.assert_allclose(M[:3, :3], _rx(p) @ _ry(y) @ _rz(r) @ np.diag([-1, -1, 1]), atol=1e-15)


def test_camera_pose_angles_round_trip():
    rng = np.random.default_rng(3)
    for _ in range(300):
        p = rng.uniform(-math.pi + 1e-9, math.pi)
        y = rng.uniform(-1.5, 1.5)
        r = rng.uniform(-math.pi + 1e-9, math.pi)
        t = rng.normal(size=3)
        M = mm.camera_pose(t, pitch_rad=p, yaw_rad=y, roll_rad=r)
        mm.validate_rigid(M)
        np.testing.assert_allclose(mm.camera_angles(M), (p, y, r), atol=1e-9)


def test_invert_rigid_and_transform_points():
    rng = np.random.default_rng(4)
    for _ in range(50):
        M = mm.rigid(mm.rotation_from_euler(*rng.uniform(-3, 3, 3)), rng.normal(size=3) * 5)
        inv = mm.invert_rigid(M)
        np.testing.assert_allclose(inv @ M, np.eye(4), atol=1e-12)
        np.testing.assert_allclose(M @ inv, np.eye(4), atol=1e-12)
        np.testing.assert_allclose(inv, np.linalg.inv(M), atol=1e-12)
        pts = rng.normal(size=(7, 3))
        got = mm.transform_points(M, pts)
        homog = np.c_[pts, np.ones(7)] @ M.T
        np.testing.assert_allclose(got, homog[:, :3], atol=1e-12)
        np.testing.assert_allclose(mm.transform_points(inv, got), pts, atol=1e-12)
        single = mm.transform_points(M, pts[0])
        assert single.shape == (3,)
        np.testing.assert_allclose(single, got[0], atol=1e-15)


def test_transform_points_rejects_bad_shape():
    with pytest.raises(ValueError, match="points"):
        mm.transform_points(np.eye(4), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="points"):
        mm.transform_points(np.eye(4), np.zeros(4))


def test_to_world_is_eq6():
    M = mm.rigid(mm.rotation_from_euler(0.2, 0.5, -0.3), [1.0, 1.6, -2.0])
    joints = np.array([[0.0, 0.0, 0.0], [0.1, -0.5, 2.5], [1.0, 1.0, 1.0]])
    expected = (M @ np.c_[joints, np.ones(3)].T).T[:, :3]
    np.testing.assert_allclose(mm.to_world(joints, M), expected, atol=1e-12)
    with pytest.raises(ValueError, match="joints_in_base"):
        mm.to_world(np.zeros(3), M)
    with pytest.raises(ValueError, match="world_from_base"):
        mm.to_world(joints, np.diag([1.0, 1.0, -1.0, 1.0]))


def test_rigid_builds_matrix_and_checks_translation():
    R = mm.rotation_from_euler(0.1, 0.2, 0.3)
    M = mm.rigid(R, [1, 2, 3])
    assert M.dtype == np.float64 and M.shape == (4, 4)
    np.testing.assert_array_equal(M[:3, :3], R)
    np.testing.assert_array_equal(M[3], [0, 0, 0, 1])
    with pytest.raises(ValueError, match="translation"):
        mm.rigid(R, [1, 2])


def test_validate_rigid_returns_contiguous_float64():
    M = np.asfortranarray(mm.camera_pose((1, 2, 3), pitch_rad=0.3))
    got = mm.validate_rigid(M.astype(np.float32), "pose", tolerance=1e-6)
    assert got.dtype == np.float64 and got.flags.c_contiguous
    got = mm.validate_rigid(M.tolist())
    np.testing.assert_array_equal(got, M)


def _bad_matrices():
    nan = np.eye(4)
    nan[1, 2] = np.nan
    inf = np.eye(4)
    inf[0, 3] = np.inf
    scaled = np.eye(4)
    scaled[:3, :3] *= 1.01
    sheared = np.eye(4)
    sheared[0, 1] = 0.01
    reflection = np.diag([1.0, 1.0, -1.0, 1.0])
    reflection2 = np.diag([-1.0, -1.0, -1.0, 1.0])
    last_row = np.eye(4)
    last_row[3, 0] = 0.5
    last_row2 = np.eye(4)
    last_row2[3, 3] = 2.0
    return [
        ("nan", nan, ValueError),
        ("inf", inf, ValueError),
        ("scaled", scaled, ValueError),
        ("sheared", sheared, ValueError),
        ("reflection", reflection, ValueError),
        ("point-reflection", reflection2, ValueError),
        ("last-row", last_row, ValueError),
        ("last-row-w", last_row2, ValueError),
        ("3x3", np.eye(3), ValueError),
        ("4x3", np.eye(4)[:, :3], ValueError),
        ("flat16", np.eye(4).ravel(), ValueError),
        ("strings", [["a"] * 4] * 4, (TypeError, ValueError)),
        ("object", object(), (TypeError, ValueError)),
        ("none", None, (TypeError, ValueError)),
    ]


@pytest.mark.parametrize("label,matrix,exc", _bad_matrices(), ids=[b[0] for b in _bad_matrices()])
def test_validate_rigid_errors_name_argument(label, matrix, exc):
    with pytest.raises(exc, match="my_pose"):
        mm.validate_rigid(matrix, "my_pose")


def test_validate_rigid_non_numeric_is_type_error():
    with pytest.raises(TypeError, match="my_pose"):
        mm.validate_rigid([["a"] * 4] * 4, "my_pose")


def test_validate_rigid_tolerance():
    M = np.eye(4)
    M[0, 1] = 1e-8  # tiny non-orthogonality is fine by default
    mm.validate_rigid(M)
    with pytest.raises(ValueError):
        mm.validate_rigid(M, tolerance=1e-10)


def test_invert_and_transform_reject_non_rigid():
    bad = np.diag([2.0, 1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="a_from_b"):
        mm.invert_rigid(bad)
    with pytest.raises(ValueError, match="a_from_b"):
        mm.transform_points(bad, np.zeros(3))
    with pytest.raises(ValueError, match="world_from_camera"):
        mm.camera_angles(bad)
