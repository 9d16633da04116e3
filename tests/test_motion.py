"""Skeletal motion (mutualmocap.synth.motion), the 15-joint table and the quaternion helpers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mutualmocap.geometry import (
    quaternion_from_rotation,
    rotation_from_quaternion,
    rotation_x,
    rotation_y,
    rotation_z,
    slerp,
)
from mutualmocap.skeleton import BONES, JOINT_SOURCES, JOINTS
from mutualmocap.synth.motion import Motion, Skeleton


# ----------------------------------------------------------------------------- quaternions


def test_quaternion_round_trip_for_random_rotations():
    rng = np.random.default_rng(4)
    q = rng.normal(size=(500, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.sign(q[:, :1])
    back = quaternion_from_rotation(rotation_from_quaternion(q))
    np.testing.assert_allclose(back, q, atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 0.5, math.pi / 2, math.pi - 1e-7, math.pi])
@pytest.mark.parametrize("axis", [rotation_x, rotation_y, rotation_z])
def test_quaternion_of_axis_rotations(axis, angle):
    R = axis(angle)
    q = quaternion_from_rotation(R)
    assert q[0] >= 0
    np.testing.assert_allclose(np.linalg.norm(q), 1.0, atol=1e-12)
    np.testing.assert_allclose(rotation_from_quaternion(q), R, atol=1e-12)


def test_slerp_ends_middle_and_shorter_arc():
    a = quaternion_from_rotation(rotation_y(0.2))
    b = quaternion_from_rotation(rotation_y(1.0))
    np.testing.assert_allclose(slerp(a, b, 0.0), a, atol=1e-12)
    np.testing.assert_allclose(slerp(a, b, 1.0), b, atol=1e-12)
    np.testing.assert_allclose(rotation_from_quaternion(slerp(a, b, 0.5)), rotation_y(0.6), atol=1e-12)
    # -b is the same rotation: the interpolation takes the short way round all the same
    np.testing.assert_allclose(rotation_from_quaternion(slerp(a, -b, 0.5)), rotation_y(0.6), atol=1e-12)
    same = slerp(a, a, np.linspace(0, 1, 5))
    np.testing.assert_allclose(same, np.tile(a, (5, 1)), atol=1e-12)


def test_quaternion_bad_input():
    with pytest.raises(ValueError, match="rotation: expected shape"):
        quaternion_from_rotation(np.eye(4))
    with pytest.raises(ValueError, match="quaternion: expected shape"):
        rotation_from_quaternion([1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="non-zero"):
        rotation_from_quaternion([0.0, 0.0, 0.0, 0.0])


# ----------------------------------------------------------------------------- skeleton


def chain() -> Skeleton:
    """root -> a (1 m along +X) -> b (0.5 m along +Y), b's end site 0.25 m along +X."""
    return Skeleton(
        ("root", "a", "b"),
        (-1, 0, 1),
        [[0, 0, 0], [1.0, 0, 0], [0, 0.5, 0]],
        [[np.nan] * 3, [np.nan] * 3, [0.25, 0, 0]],
    )


def test_skeleton_validates_its_hierarchy():
    with pytest.raises(ValueError, match="unique"):
        Skeleton(("a", "a"), (-1, 0), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="only root"):
        Skeleton(("a", "b"), (-1, -1), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="listed before"):
        Skeleton(("a", "b", "c"), (-1, 2, 0), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="offsets_m"):
        Skeleton(("a", "b"), (-1, 0), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="offsets_m"):
        Skeleton(("a", "b"), (-1, 0), [[0, 0, 0], [np.nan, 0, 0]])
    with pytest.raises(KeyError, match="'nope' is not in this skeleton"):
        chain().index("nope")
    with pytest.raises(ValueError, match="neither CMU naming"):
        chain().naming()


# ----------------------------------------------------------------------------- motion


def motion_of(rotations, root=(0.0, 0.0, 0.0), rate=30.0) -> Motion:
    rotations = np.asarray(rotations, dtype=np.float64)
    frames = rotations.shape[0]
    return Motion(chain(), rate, np.tile(np.asarray(root, np.float64), (frames, 1)), rotations)


def test_forward_kinematics_against_hand_computed_positions():
    # the root turns 90° about +Z (X -> Y), a turns a further 90° about +Z
    rotations = np.stack([rotation_z(math.pi / 2), rotation_z(math.pi / 2), np.eye(3)])[None]
    motion = motion_of(rotations, root=(1.0, 2.0, 3.0))
    positions = motion.joint_positions()[0]
    np.testing.assert_allclose(positions[0], [1, 2, 3], atol=1e-12)
    np.testing.assert_allclose(positions[1], [1, 3, 3], atol=1e-12)  # 1 m along the turned X: +Y
    # b's offset (0, 0.5, 0) in a's frame, which is turned 180° from the world: -Y
    np.testing.assert_allclose(positions[2], [1, 2.5, 3], atol=1e-12)
    # b's end site (0.25, 0, 0), b turned 180° as well: -X
    np.testing.assert_allclose(motion.end_site_positions()[0, 2], [0.75, 2.5, 3], atol=1e-12)
    assert np.all(np.isnan(motion.end_site_positions()[0, :2]))
    frames = motion.world_from_joints()[0]
    for frame in frames:
        np.testing.assert_allclose(frame[:3, :3] @ frame[:3, :3].T, np.eye(3), atol=1e-12)
        np.testing.assert_array_equal(frame[3], [0, 0, 0, 1])


def test_motion_validates_its_arrays():
    rotations = np.tile(np.eye(3), (2, 3, 1, 1))
    with pytest.raises(ValueError, match="frame_rate_hz"):
        Motion(chain(), 0.0, np.zeros((2, 3)), rotations)
    with pytest.raises(ValueError, match="local_rotations: expected"):
        Motion(chain(), 30.0, np.zeros((3, 3)), rotations)
    with pytest.raises(ValueError, match="root_positions_m"):
        Motion(chain(), 30.0, np.zeros((0, 3)), rotations[:0])
    bad = rotations.copy()
    bad[1, 1, 0, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        Motion(chain(), 30.0, np.zeros((2, 3)), bad)
    motion = Motion(chain(), 30.0, np.zeros((2, 3)), rotations)
    with pytest.raises(ValueError, match="start, stop"):
        motion.frames(1, 1)
    assert motion.frames(1, 2).frame_count == 1


def test_resample_interpolates_and_keeps_the_duration():
    angles = np.array([0.0, 0.4, 0.8])
    rotations = np.stack([np.stack([rotation_y(a), np.eye(3), np.eye(3)]) for a in angles])
    roots = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    motion = Motion(chain(), 10.0, roots, rotations)
    same = motion.resample(10.0)
    np.testing.assert_allclose(same.local_rotations, motion.local_rotations, atol=1e-12)
    double = motion.resample(20.0)
    assert double.frame_count == 5 and math.isclose(double.duration_s, motion.duration_s)
    np.testing.assert_allclose(double.root_positions_m[:, 0], [0, 0.5, 1, 1.5, 2], atol=1e-12)
    np.testing.assert_allclose(double.local_rotations[1, 0], rotation_y(0.2), atol=1e-12)
    slower = motion.resample(4.0)  # 0.2 s: frames at 0, 0.25 s would be past the end
    assert slower.frame_count == 1
    with pytest.raises(ValueError, match="frame_rate_hz"):
        motion.resample(-1.0)


def cmu_like_skeleton() -> Skeleton:
    """The joints the tracker table names (MotionBuilder naming), T-posed, hips at 1 m."""
    names = ["Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg", "RightLeg", "RightFoot",
             "Spine", "Neck", "Head", "LeftArm", "LeftForeArm", "LeftHand", "RightArm",
             "RightForeArm", "RightHand"]
    parent = {"LeftUpLeg": "Hips", "LeftLeg": "LeftUpLeg", "LeftFoot": "LeftLeg",
              "RightUpLeg": "Hips", "RightLeg": "RightUpLeg", "RightFoot": "RightLeg",
              "Spine": "Hips", "Neck": "Spine", "Head": "Neck", "LeftArm": "Neck",
              "LeftForeArm": "LeftArm", "LeftHand": "LeftForeArm", "RightArm": "Neck",
              "RightForeArm": "RightArm", "RightHand": "RightForeArm"}
    offset = {"Hips": (0, 0, 0), "LeftUpLeg": (0.1, 0, 0), "LeftLeg": (0, -0.45, 0),
              "LeftFoot": (0, -0.45, 0), "RightUpLeg": (-0.1, 0, 0), "RightLeg": (0, -0.45, 0),
              "RightFoot": (0, -0.45, 0), "Spine": (0, 0.3, 0), "Neck": (0, 0.25, 0),
              "Head": (0, 0.1, 0), "LeftArm": (0.18, 0, 0), "LeftForeArm": (0.28, 0, 0),
              "LeftHand": (0.25, 0, 0), "RightArm": (-0.18, 0, 0), "RightForeArm": (-0.28, 0, 0),
              "RightHand": (-0.25, 0, 0)}
    ends = np.full((len(names), 3), np.nan)
    ends[names.index("Head")] = (0, 0.2, 0)
    return Skeleton(tuple(names), tuple(-1 if n == "Hips" else names.index(parent[n]) for n in names),
                    [offset[n] for n in names], ends)


def test_tracker_joints_follow_the_table():
    skeleton = cmu_like_skeleton()
    assert skeleton.naming() == "cmu_motionbuilder"
    motion = Motion(skeleton, 30.0, [[0.0, 1.0, 0.0]], np.tile(np.eye(3), (1, skeleton.joint_count, 1, 1)))
    joints = dict(zip(JOINTS, motion.tracker_joints()[0]))
    np.testing.assert_allclose(joints["neck"], [0, 1.65, 0], atol=1e-12)  # the Head joint
    np.testing.assert_allclose(joints["head"], [0, 1.75, 0], atol=1e-12)  # middle of the head bone
    np.testing.assert_allclose(joints["torso"], [0, (1.65 + 1.0) / 2, 0], atol=1e-12)
    np.testing.assert_allclose(joints["left_hand"], [0.71, 1.55, 0], atol=1e-12)
    np.testing.assert_allclose(joints["right_foot"], [-0.1, 0.1, 0], atol=1e-12)
    for parent, child in BONES:  # every bone has a length: no two joints coincide
        assert np.linalg.norm(joints[parent] - joints[child]) > 0.05


def test_joint_table_is_complete():
    assert len(JOINTS) == 15 and set(JOINT_SOURCES) == set(JOINTS)
    assert {j for bone in BONES for j in bone} == set(JOINTS)
    for naming in ("cmu_motionbuilder", "cmu_3dsmax"):
        names = [getattr(JOINT_SOURCES[j], naming) for j in JOINTS if j not in ("head", "neck", "torso")]
        assert len(set(names)) == len(names)
