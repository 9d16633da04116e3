"""mutualmocap.base_pose: the level, world and target Base policies (paper §3.2.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mutualmocap as mm


def assert_level_rigid(B):
    assert B.shape == (4, 4) and B.dtype == np.float64
    mm.validate_rigid(B, "base")
    np.testing.assert_allclose(B[:3, 1], [0.0, -1.0, 0.0], atol=1e-12)  # y along gravity
    assert abs(B[1, 0]) < 1e-12 and abs(B[1, 2]) < 1e-12  # x and z horizontal
    assert np.linalg.det(B[:3, :3]) == pytest.approx(1.0)


def horizontal_unit(v):
    h = np.array([v[0], 0.0, v[2]])
    return h / np.linalg.norm(h)


def test_level_of_a_level_camera_is_the_camera():
    C = mm.camera_pose((0.3, 1.6, -0.2), yaw_rad=0.7)
    B = mm.base_pose("level", C)
    np.testing.assert_allclose(B, C, atol=1e-12)


def test_level_y_axis_is_exactly_down():
    C = mm.camera_pose((0, 1.6, 0), pitch_rad=0.3, yaw_rad=1.0, roll_rad=-0.4)
    B = mm.base_pose("level", C)
    assert B[:3, 1].tolist() == [0.0, -1.0, 0.0]
    assert B[1, 0] == 0.0 and B[1, 2] == 0.0


def test_level_random_camera_poses():
    rng = np.random.default_rng(6)
    for _ in range(300):
        p = rng.uniform(-1.4, 1.4)
        y = rng.uniform(-1.5, 1.5)
        r = rng.uniform(-math.pi, math.pi)
        t = rng.normal(size=3) * 3
        C = mm.camera_pose(t, pitch_rad=p, yaw_rad=y, roll_rad=r)
        B = mm.base_pose("level", C)
        assert_level_rigid(B)
        np.testing.assert_array_equal(B[:3, 3], C[:3, 3])  # position = camera's
        # heading = the camera's optical axis projected on the floor
        np.testing.assert_allclose(B[:3, 2], horizontal_unit(C[:3, 2]), atol=1e-9)


def test_level_removes_roll_and_pitch_but_keeps_heading():
    heading = 0.9
    base = mm.camera_pose((1, 1.5, 2), yaw_rad=heading)
    for roll in (-0.5, 0.4, 2.0):
        # roll about the optical axis does not change the projected axis
        C = mm.camera_pose((1, 1.5, 2), yaw_rad=heading, roll_rad=roll)
        np.testing.assert_allclose(mm.base_pose("level", C), base, atol=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("yaw", [0.0, 0.8, -2.0])
def test_level_looking_straight_down_or_up(sign, yaw):
    # pitch about the horizontal axis until the optical axis is vertical; build it explicitly:
    # start from a level camera heading `yaw`, tilt it down (sign +1) or up (sign -1) by 90°.
    level = mm.camera_pose((0.5, 1.7, -1.0), yaw_rad=yaw)
    ahead = level[:3, 2].copy()
    R = level[:3, :3].copy()
    # rotate about the camera's x axis (in camera frame): y down, z forward. +90° about x
    # takes z (forward) to -y (up in camera = world up) ... choose sign to get down/up.
    a = sign * math.pi / 2
    c, s = math.cos(a), math.sin(a)
    tilt = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    C = mm.rigid(R @ tilt, level[:3, 3])
    forward = C[:3, 2]
    assert abs(forward[0]) < 1e-12 and abs(forward[2]) < 1e-12
    looking_down = forward[1] < 0
    B = mm.base_pose("level", C)
    assert_level_rigid(B)
    np.testing.assert_array_equal(B[:3, 3], C[:3, 3])
    # whether looking down or up, the Base heads the way the camera headed before tilting:
    # looking down, the image top (-y) points ahead; looking up, the image bottom (+y) does.
    np.testing.assert_allclose(B[:3, 2], ahead, atol=1e-9)
    image_up = -C[:3, 1]
    expected = image_up if looking_down else -image_up
    np.testing.assert_allclose(B[:3, 2], horizontal_unit(expected), atol=1e-9)


def test_world_returns_fixed_base():
    fixed = mm.camera_pose((0.0, 1.2, -3.0), yaw_rad=math.pi)
    C = mm.camera_pose((0, 1.6, 0), pitch_rad=0.3, roll_rad=0.2)
    B = mm.base_pose("world", C, world_from_base=fixed)
    np.testing.assert_array_equal(B, fixed)
    B2 = mm.base_pose("world", C, world_from_base=fixed.tolist())
    np.testing.assert_array_equal(B2, fixed)


def test_world_rejects_non_level_and_missing():
    C = mm.camera_pose((0, 1.6, 0))
    tilted = mm.camera_pose((0, 1.6, 0), pitch_rad=0.1)
    with pytest.raises(ValueError, match="world_from_base"):
        mm.base_pose("world", C, world_from_base=tilted)
    rolled = mm.camera_pose((0, 1.6, 0), roll_rad=0.05)
    with pytest.raises(ValueError, match="world_from_base"):
        mm.base_pose("world", C, world_from_base=rolled)
    with pytest.raises(ValueError, match="world_from_base"):
        mm.base_pose("world", C)
    with pytest.raises(ValueError, match="world_from_base"):
        mm.base_pose("world", C, world_from_base=np.diag([1.0, -1.0, 1.0, 1.0]))  # reflection


@pytest.mark.parametrize("distance,expected_kept", [(1.0, 2.0), (2.5, 2.5), (5.0, 3.0), (10.0, 3.0)])
def test_target_clamps_horizontal_distance(distance, expected_kept):
    rng = np.random.default_rng(int(distance * 10))
    for _ in range(20):
        cam_pos = rng.normal(size=3)
        angle = rng.uniform(-math.pi, math.pi)
        direction = np.array([math.sin(angle), 0.0, math.cos(angle)])
        target = cam_pos + distance * direction + np.array([0.0, rng.uniform(-1, 1), 0.0])
        C = mm.camera_pose(cam_pos, pitch_rad=rng.uniform(-1, 1), yaw_rad=rng.uniform(-1, 1))
        B = mm.base_pose("target", C, target_in_world=target, distance_range_m=(2.0, 3.0))
        assert_level_rigid(B)
        assert B[1, 3] == pytest.approx(cam_pos[1])  # camera height kept
        np.testing.assert_allclose(B[:3, 2], direction, atol=1e-9)  # heads toward the target
        to_target = target - B[:3, 3]
        assert math.hypot(to_target[0], to_target[2]) == pytest.approx(expected_kept)
        if 2.0 <= distance <= 3.0:
            np.testing.assert_allclose(B[:3, 3], cam_pos, atol=1e-9)  # stays at the camera
        else:
            # as close to the camera as possible: on the camera-target line
            off = B[:3, 3] - cam_pos
            assert abs(off[0] * direction[2] - off[2] * direction[0]) < 1e-9


def test_target_directly_above_uses_camera_heading():
    C = mm.camera_pose((1.0, 1.6, 1.0), yaw_rad=0.5)
    target = np.array([1.0, 3.0, 1.0])
    B = mm.base_pose("target", C, target_in_world=target, distance_range_m=(2.0, 3.0))
    assert_level_rigid(B)
    np.testing.assert_allclose(B[:3, 2], horizontal_unit(C[:3, 2]), atol=1e-9)
    to_target = target - B[:3, 3]
    assert math.hypot(to_target[0], to_target[2]) == pytest.approx(2.0)


def test_target_at_a_chosen_height():
    # face to face: the Base at the partner's chest height, still level, still aimed at them
    C = mm.camera_pose((0.0, 1.8, 0.0), pitch_rad=-0.3)
    B = mm.base_pose("target", C, target_in_world=[0.0, 1.5, 1.5], distance_range_m=(2.0, 3.0), height_m=1.25)
    assert_level_rigid(B)
    np.testing.assert_allclose(B[:3, 3], [0.0, 1.25, -0.5], atol=1e-12)
    np.testing.assert_allclose(B[:3, 2], [0.0, 0.0, 1.0], atol=1e-12)
    for bad in (np.nan, np.inf):
        with pytest.raises(ValueError, match="height_m: expected a finite height"):
            mm.base_pose("target", C, target_in_world=[0, 0, 5], height_m=bad)
    with pytest.raises(TypeError, match="height_m: expected a number"):
        mm.base_pose("target", C, target_in_world=[0, 0, 5], height_m="high")


def test_unknown_policy():
    with pytest.raises(ValueError, match="policy"):
        mm.base_pose("nope", np.eye(4))


def test_target_bad_args():
    C = mm.camera_pose((0, 1.6, 0))
    with pytest.raises(ValueError, match="target_in_world"):
        mm.base_pose("target", C)
    for bad in ([0, 0], [np.nan, 0, 1], [0, np.inf, 1]):
        with pytest.raises(ValueError, match="target_in_world"):
            mm.base_pose("target", C, target_in_world=bad)
    for rng_ in ((0.0, 3.0), (-1.0, 3.0), (3.0, 2.0), (1.0, np.inf), (np.nan, 2.0)):
        with pytest.raises(ValueError, match="distance_range_m"):
            mm.base_pose("target", C, target_in_world=[0, 0, 5], distance_range_m=rng_)
    # equal near and far is allowed
    B = mm.base_pose("target", C, target_in_world=[0, 0, 5], distance_range_m=(2.0, 2.0))
    np.testing.assert_allclose(B[:3, 3], [0, 1.6, 3.0], atol=1e-12)


def test_bad_camera_pose():
    with pytest.raises(ValueError, match="world_from_camera"):
        mm.base_pose("level", np.diag([1.0, 2.0, 1.0, 1.0]))
    bad = np.eye(4)
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="world_from_camera"):
        mm.base_pose("level", bad)
