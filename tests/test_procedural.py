"""The built-in motion source: skeleton, conversation behaviour, random poses within joint limits."""

import math
import re
import time
from pathlib import Path

import numpy as np
import pytest

from mutualmocap.synth import procedural as P
from mutualmocap.synth.motion import Motion

CMU_BVH = Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap" / "cmu" / "02_03.bvh"
DOCS = Path(__file__).resolve().parents[1] / "docs" / "joint-limits.md"


def rest_motion(skeleton):
    eye = np.broadcast_to(np.eye(3), (1, skeleton.joint_count, 3, 3))
    return Motion(skeleton, 1.0, skeleton.offsets_m[:1], eye)


def segment_distance(points, a, b):
    ab = b - a
    t = np.clip(np.sum((points - a) * ab, -1) / np.sum(ab * ab, -1), 0, 1)
    return np.linalg.norm(points - (a + t[..., None] * ab), axis=-1)


def all_points(motion):
    """(F, P, 3) joints and end sites."""
    ends = motion.end_site_positions()
    has = np.all(np.isfinite(motion.skeleton.end_sites_m), axis=1)
    return np.concatenate([motion.joint_positions(), ends[:, has]], axis=1)


def body_frame(points, facing=0.0, origin=(0, 0, 0)):
    """World points into the body's frame (x left, y up, z forward) of a given heading."""
    c, s = math.cos(facing), math.sin(facing)
    world_from_body = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return (np.asarray(points) - origin) @ world_from_body


# ---------------------------------------------------------------- skeleton


def bvh_hierarchy(path):
    """Joint names, parent names and the joints with an End Site, from a BVH file's HIERARCHY."""
    names, parents, ends, stack, opening = [], [], set(), [], None
    for line in path.read_text().splitlines():
        words = line.split()
        if not words:
            continue
        if words[0] in ("ROOT", "JOINT"):
            names.append(words[1])
            parents.append(stack[-1] if stack else None)
            opening = words[1]
        elif words[0] == "End":
            ends.add(stack[-1])
            opening = "End Site"
        elif words[0] == "{":
            stack.append(opening)
        elif words[0] == "}":
            stack.pop()
        elif words[0] == "MOTION":
            break
    return names, parents, ends


@pytest.mark.skipif(not CMU_BVH.exists(), reason="../shared/data is not here")
def test_skeleton_matches_the_cmu_motionbuilder_hierarchy():
    names, parents, ends = bvh_hierarchy(CMU_BVH)
    skeleton = P.builtin_skeleton()
    assert list(skeleton.names) == names
    ours = [None if p < 0 else skeleton.names[p] for p in skeleton.parents]
    assert ours == parents
    with_end = {n for n, e in zip(skeleton.names, skeleton.end_sites_m) if np.all(np.isfinite(e))}
    assert with_end == ends


def test_skeleton_names_without_the_data():
    skeleton = P.builtin_skeleton()
    assert skeleton.joint_count == 31 and skeleton.naming() == "cmu_motionbuilder"
    assert skeleton.names[skeleton.parents[skeleton.index("LThumb")]] == "LeftHand"
    assert skeleton.names[skeleton.parents[skeleton.index("RightShoulder")]] == "Spine1"


@pytest.mark.parametrize("height", [1.0, 1.5, 1.75, 1.9, 2.3])
def test_standing_height_and_bone_lengths(height):
    skeleton = P.builtin_skeleton(height)
    points = all_points(rest_motion(skeleton))[0]
    assert abs(points[:, 1].max() - points[:, 1].min() - height) < 0.02
    assert abs(points[:, 1].min()) < 1e-9  # soles on the floor
    joints = rest_motion(skeleton).joint_positions()[0]

    def length(a, b):
        return np.linalg.norm(joints[skeleton.index(a)] - joints[skeleton.index(b)]) / height

    # Drillis & Contini's fractions, loosely: plausible, and left equals right
    assert 0.22 < length("LeftUpLeg", "LeftLeg") < 0.27
    assert 0.22 < length("LeftLeg", "LeftFoot") < 0.27
    assert 0.16 < length("LeftArm", "LeftForeArm") < 0.21
    assert 0.13 < length("LeftForeArm", "LeftHand") < 0.17
    assert 0.22 < length("LeftArm", "RightArm") < 0.28
    for left, right in [("LeftUpLeg", "LeftLeg"), ("LeftArm", "LeftForeArm"), ("LeftHand", "LeftHandIndex1")]:
        mirrored = (right.replace("Left", "Right"), left.replace("Left", "Right"))
        assert math.isclose(length(left, right), length(*mirrored[::-1]))
    # rest is a T-pose facing +Z, left toward +X, toes forward
    assert joints[skeleton.index("LeftHand"), 0] > 0.3 * height
    assert abs(joints[skeleton.index("LeftHand"), 1] - joints[skeleton.index("LeftArm"), 1]) < 1e-9
    assert joints[skeleton.index("LeftToeBase"), 2] > joints[skeleton.index("LeftFoot"), 2]


def test_tracker_joints_on_the_builtin_skeleton():
    tracked = rest_motion(P.builtin_skeleton(1.75)).tracker_joints()
    assert tracked.shape == (1, 15, 3) and np.all(np.isfinite(tracked))
    head, neck, torso = tracked[0, :3, 1]
    assert 1.6 < head < 1.72 and neck < head and torso < neck
    assert tracked[0, 11, 1] < 0.1 and tracked[0, 14, 1] < 0.1  # feet (ankles) near the floor


def test_proportions_override_keeps_height():
    skeleton = P.builtin_skeleton(1.6, proportions={"thigh": 0.27, "upper_arm": 0.2})
    points = all_points(rest_motion(skeleton))[0]
    assert abs(np.ptp(points[:, 1]) - 1.6) < 1e-9
    assert skeleton.offsets_m[skeleton.index("LeftForeArm"), 0] == pytest.approx(0.2 * 1.6)
    with pytest.raises(ValueError, match="proportions.*knee_cap"):
        P.builtin_skeleton(proportions={"knee_cap": 0.1})
    with pytest.raises(ValueError, match="proportions.*thigh"):
        P.builtin_skeleton(proportions={"thigh": 1.5})


@pytest.mark.parametrize("height", [0.5, 0.99, 2.31, float("nan"), "tall", None])
def test_height_validation(height):
    with pytest.raises(ValueError, match="height_m"):
        P.builtin_skeleton(height)


# ---------------------------------------------------------------- conversation


@pytest.fixture(scope="module")
def talks():
    """Twenty seconds of every behaviour, for a few seeds and heights."""
    return [P.conversation_motion(20.0, seed=seed, height_m=height)
            for seed, height in [(0, 1.75), (1, 1.55), (2, 1.95), (3, 1.7)]]


def test_same_seed_same_motion_and_different_seeds_differ():
    a = P.conversation_motion(6.0, seed=5)
    b = P.conversation_motion(6.0, seed=5)
    c = P.conversation_motion(6.0, seed=6)
    assert np.array_equal(a.local_rotations, b.local_rotations)
    assert np.array_equal(a.root_positions_m, b.root_positions_m)
    assert np.abs(a.joint_positions() - c.joint_positions()).max() > 0.05


def test_frame_count_and_rate():
    motion = P.conversation_motion(2.5, frame_rate_hz=30.0)
    assert motion.frame_count == 76 and motion.frame_rate_hz == 30.0
    assert motion.duration_s == pytest.approx(2.5)


def test_smooth(talks):
    for motion in talks:
        points = all_points(motion)
        step = np.linalg.norm(np.diff(points, axis=0), axis=-1)
        assert step.max() < 0.05  # at most 5 cm between frames at 60 Hz
        assert step.max() * motion.frame_rate_hz < 3.0  # no point faster than 3 m/s
        rotation_step = np.einsum("fjab,fjab->fj", motion.local_rotations[1:], motion.local_rotations[:-1])
        angle = np.arccos(np.clip((rotation_step - 1) / 2, -1, 1))
        assert np.degrees(angle).max() < 5.0  # no joint turns more than 5 deg in a frame


def test_feet_planted_and_nothing_below_the_floor(talks):
    for motion in talks:
        s = motion.skeleton
        assert P.floor_points_in_world(motion)[..., 1].min() > -1e-6
        points = motion.joint_positions()
        toes = motion.end_site_positions()[:, [s.index("LeftToeBase"), s.index("RightToeBase")]]
        feet = np.concatenate([points[:, [s.index(n) for n in ("LeftFoot", "RightFoot", "LeftToeBase",
                                                                "RightToeBase")]], toes], axis=1)
        slide = np.ptp(feet[..., [0, 2]], axis=0)
        assert slide.max() < 0.01  # less than 1 cm of sliding
        assert feet[..., 1].max() < 0.1 and toes[..., 1].min() > -1e-6 and toes[..., 1].max() < 0.01
        hips = points[:, s.index("Hips")]
        between = 0.5 * (points[:, s.index("LeftFoot")] + points[:, s.index("RightFoot")])
        assert np.linalg.norm((hips - between)[:, [0, 2]], axis=1).max() < 0.06


def test_upright_and_hands_outside_the_torso(talks):
    for motion in talks:
        s = motion.skeleton
        p = motion.joint_positions()
        height = np.ptp(all_points(motion)[0, :, 1])
        head = p[:, s.index("Head"), 1]
        shoulders = p[:, [s.index("LeftArm"), s.index("RightArm")], 1].max(axis=1)
        hips = p[:, s.index("Hips"), 1]
        assert np.all(head > shoulders) and np.all(shoulders > hips + 0.2)
        axis = [p[:, s.index(n)] for n in ("Hips", "Spine", "Spine1", "Neck1")]
        tips = motion.end_site_positions()[:, [s.index("LeftHandIndex1"), s.index("RightHandIndex1")]]
        arm_points = [p[:, s.index(n)] for n in ("LeftHand", "RightHand", "LeftForeArm", "RightForeArm")]
        for point in arm_points + [tips[:, 0], tips[:, 1]]:
            for a, b in zip(axis[:-1], axis[1:]):
                assert segment_distance(point, a, b).min() > 0.08 * height  # a torso capsule


def test_knees_never_hyperextended_in_conversation(talks):
    for motion in talks:
        for knee in ("LeftLeg", "RightLeg"):
            angles = np.degrees(P.euler_angles(motion.local_rotations[:, motion.skeleton.index(knee)], "XZY"))
            assert angles[:, 0].min() > 3.0 and np.abs(angles[:, 1:]).max() < 1e-6


def head_angles(motion):
    """Head pitch (down positive) and yaw (left positive) relative to the chest, degrees."""
    s = motion.skeleton
    frames = motion.world_from_joints()
    chest, head = frames[:, s.index("Spine1"), :3, :3], frames[:, s.index("Head"), :3, :3]
    relative = np.swapaxes(chest, 1, 2) @ head
    forward = relative[:, :, 2]  # the head's +Z in the chest frame
    return np.degrees(np.arcsin(-forward[:, 1])), np.degrees(np.arctan2(forward[:, 0], forward[:, 2]))


def test_nodding_pitches_the_head_up_and_down():
    motion = P.conversation_motion(8.0, seed=3, behaviours=["nodding"])
    pitch, yaw = head_angles(motion)
    assert pitch.max() > 4.0 and np.abs(yaw).max() < 1.0
    velocity = np.diff(pitch)
    moving = velocity[np.abs(velocity) > 1e-3]
    reversals = np.count_nonzero(np.diff(np.sign(moving)) != 0)
    assert reversals >= 4  # at least two down-up nods


def test_head_turn_turns_the_head():
    for seed in range(3):
        pitch, yaw = head_angles(P.conversation_motion(6.0, seed=seed, behaviours=["head_turn"]))
        assert np.abs(yaw).max() > 12.0 and np.abs(pitch).max() < 8.0


def hands_in_body(motion):
    s = motion.skeleton
    p = motion.joint_positions()
    return p[:, [s.index("LeftHand"), s.index("RightHand")]], p


def test_pointing_raises_a_hand_in_front():
    for seed in range(4):
        motion = P.conversation_motion(6.0, seed=seed, behaviours=["pointing"], facing_rad=1.0,
                                       position_m=(2.0, 0.0, -1.0))
        hands, p = hands_in_body(motion)
        local = body_frame(hands, 1.0, (2.0, 0.0, -1.0))
        shoulder = p[:, motion.skeleton.index("LeftArm"), 1]
        raised = (local[..., 2] > 0.4) & (local[..., 1] > shoulder[:, None] - 0.25)
        assert raised.any()


def test_reaching_brings_a_hand_forward():
    for seed in range(4):
        hands, p = hands_in_body(P.conversation_motion(6.0, seed=seed, behaviours=["reaching"]))
        assert hands[..., 2].max() > 0.4
        assert hands[..., 1].max() < p[:, 13, 1].max()  # below the base of the neck


def test_gesturing_lifts_the_forearms():
    for seed in range(4):
        motion = P.conversation_motion(6.0, seed=seed, behaviours=["gesturing"])
        s = motion.skeleton
        elbows = [np.degrees(-P.euler_angles(motion.local_rotations[:, s.index("LeftForeArm")], "YZX")[:, 0]),
                  np.degrees(-P.euler_angles(P.mirror_rotation(motion.local_rotations[:, s.index("RightForeArm")]),
                                             "YZX")[:, 0])]
        assert max(e.max() for e in elbows) > 60.0
        hands, _ = hands_in_body(motion)
        assert hands[..., 2].max() > 0.25


def test_body_turn_twists_the_shoulders_not_the_feet():
    for seed in range(3):
        motion = P.conversation_motion(6.0, seed=seed, behaviours=["body_turn"])
        p = motion.joint_positions()
        s = motion.skeleton
        line = p[:, s.index("LeftArm")] - p[:, s.index("RightArm")]
        yaw = np.degrees(np.arctan2(-line[:, 2], line[:, 0]))
        assert np.ptp(yaw) > 6.0
        feet = p[:, [s.index("LeftFoot"), s.index("RightFoot")]]
        assert np.ptp(feet, axis=0).max() < 1e-6


def test_weight_shift_moves_the_hips_a_few_cm():
    for seed in range(3):
        motion = P.conversation_motion(8.0, seed=seed, behaviours=["weight_shift"])
        hips = motion.root_positions_m
        assert 0.01 < np.ptp(hips[:, 0]) < 0.08 and np.ptp(hips[:, 2]) < 0.02


def test_each_behaviour_alone_moves_only_its_part():
    still = P.conversation_motion(6.0, seed=0, behaviours=[])
    s = still.skeleton
    arms = [s.index(n) for n in ("LeftHand", "RightHand")]
    crown = s.joint_count + 2  # all_points: the joints, then the end sites (toes, head, ...)
    assert np.allclose(all_points(still)[:, crown, 1], 1.75, atol=0.03)  # the top of the head
    for name in P.BEHAVIOURS:
        motion = P.conversation_motion(6.0, seed=0, behaviours=[name])
        moved = np.abs(all_points(motion) - all_points(still)).max(axis=(0, 2))
        assert moved.max() > 0.01, name  # the behaviour happens
        if P.BEHAVIOURS[name] == "head":
            assert moved[arms].max() < 1e-9 and moved[crown] > 0.005, name


def test_facing_and_position():
    plain = P.conversation_motion(3.0, seed=4)
    turned = P.conversation_motion(3.0, seed=4, facing_rad=math.pi / 2, position_m=(1.0, 0.5, 2.0))
    expected = body_frame(turned.joint_positions(), math.pi / 2, (1.0, 0.5, 2.0))
    assert np.allclose(expected, plain.joint_positions(), atol=1e-9)
    # facing pi/2 from +Z turns the toes toward +X
    toe = turned.joint_positions()[0, turned.skeleton.index("LeftToeBase")]
    ankle = turned.joint_positions()[0, turned.skeleton.index("LeftFoot")]
    assert (toe - ankle)[0] > 0.05


def test_ten_seconds_is_fast():
    P.conversation_motion(1.0)
    start = time.perf_counter()
    P.conversation_motion(10.0, frame_rate_hz=60.0, seed=1)
    assert time.perf_counter() - start < 1.0


@pytest.mark.parametrize("kwargs, name", [
    (dict(seconds=0.0), "seconds"), (dict(seconds=-1.0), "seconds"), (dict(seconds=float("nan")), "seconds"),
    (dict(seconds=3601.0), "seconds"), (dict(seconds="long"), "seconds"),
    (dict(frame_rate_hz=0.0), "frame_rate_hz"), (dict(frame_rate_hz=1001.0), "frame_rate_hz"),
    (dict(seed=-1), "seed"), (dict(seed=1.5), "seed"), (dict(height_m=2.5), "height_m"),
    (dict(facing_rad=float("inf")), "facing_rad"), (dict(position_m=(0, 0)), "position_m"),
    (dict(position_m=(0, float("nan"), 0)), "position_m"), (dict(behaviours=["dancing"]), "behaviours"),
    (dict(behaviours=3), "behaviours"),
])
def test_conversation_argument_validation(kwargs, name):
    args = dict(seconds=1.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        P.conversation_motion(args.pop("seconds"), **args)


def test_unknown_behaviour_lists_the_valid_ones():
    with pytest.raises(ValueError) as error:
        P.conversation_motion(1.0, behaviours=["nodding", "juggling"])
    for name in P.BEHAVIOURS:
        assert name in str(error.value)
    assert "juggling" in str(error.value)


# ---------------------------------------------------------------- random poses


@pytest.fixture(scope="module")
def poses():
    return P.random_poses(3000, seed=11)


def angles_of(motion, name):
    limit = P.JOINT_LIMITS[name]
    rotations = motion.local_rotations[:, motion.skeleton.index(name)]
    if limit.mirrored:
        rotations = P.mirror_rotation(rotations)
    return np.degrees(P.euler_angles(rotations, limit.order)), limit


def test_every_angle_inside_its_limits(poses):
    covered = 0
    for name in P.JOINT_LIMITS:
        angles, limit = angles_of(poses, name)
        lo = np.array([r[0] for r in limit.limits_deg])
        hi = np.array([r[1] for r in limit.limits_deg])
        assert np.all(angles >= lo - 1e-6) and np.all(angles <= hi + 1e-6), name
        # and the sampling uses the range: the extremes are approached
        span = hi - lo
        wide = span > 0
        assert np.all(angles[:, wide].min(axis=0) < lo[wide] + 0.1 * span[wide]), name
        assert np.all(angles[:, wide].max(axis=0) > hi[wide] - 0.1 * span[wide]), name
        covered += 1
    assert covered == 26  # every joint but the root, the hip joints and the finger bases


def test_whole_body_is_sampled(poses):
    for name in ("LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head", "LeftShoulder", "RightArm",
                 "LeftForeArm", "RightHand", "LeftUpLeg", "RightLeg", "LeftFoot", "RightToeBase"):
        assert name in P.JOINT_LIMITS
    unlisted = [n for n in poses.skeleton.names if n not in P.JOINT_LIMITS]
    assert unlisted == ["Hips", "LHipJoint", "RHipJoint", "LeftFingerBase", "RightFingerBase"]
    for name in unlisted[1:]:
        assert np.allclose(poses.local_rotations[:, poses.skeleton.index(name)], np.eye(3))


def test_knees_and_elbows_never_hyperextended(poses):
    for knee in ("LeftLeg", "RightLeg"):
        angles, _ = angles_of(poses, knee)
        assert angles[:, 0].min() >= 0 and angles[:, 0].max() <= 135 + 1e-6
        assert np.abs(angles[:, 1:]).max() < 1e-6  # flexion only
    for elbow in ("LeftForeArm", "RightForeArm"):
        angles, _ = angles_of(poses, elbow)
        flexion = -angles[:, 0]
        assert flexion.min() >= -1e-6 and flexion.max() <= 150 + 1e-6 and np.abs(angles[:, 1]).max() < 1e-6


def test_knee_flexion_bends_backward_and_elbow_forward():
    skeleton = P.builtin_skeleton()
    pose = np.broadcast_to(np.eye(3), (1, 31, 3, 3)).copy()
    pose[0, skeleton.index("LeftLeg")] = P.euler_rotation("XZY", np.radians([90.0, 0, 0]))
    pose[0, skeleton.index("RightForeArm")] = P.mirror_rotation(P.euler_rotation("YZX", np.radians([-90.0, 0, 0])))
    motion = Motion(skeleton, 1.0, skeleton.offsets_m[:1], pose)
    p = motion.joint_positions()[0]
    assert (p[skeleton.index("LeftFoot")] - p[skeleton.index("LeftLeg")])[2] < -0.3  # shank backward
    assert (p[skeleton.index("RightHand")] - p[skeleton.index("RightForeArm")])[2] > 0.2  # forearm forward


def test_lowest_point_on_the_floor_and_root_turns(poses):
    lowest = P.floor_points_in_world(poses)[..., 1].min(axis=1)
    assert np.abs(lowest).max() < 1e-9
    assert np.allclose(poses.root_positions_m[:, [0, 2]], 0.0)
    hips = poses.local_rotations[:, 0]
    assert np.allclose(hips[:, 1], [0, 1, 0])  # about the vertical only
    yaw = np.degrees(np.arctan2(hips[:, 0, 2], hips[:, 0, 0]))
    assert yaw.min() < -170 and yaw.max() > 170


def test_random_arms_stay_outside_the_torso(poses):
    s = poses.skeleton
    p = poses.joint_positions()
    axis = [p[:, s.index(n)] for n in ("Hips", "Spine", "Spine1", "Neck1")]
    for joint in ("LeftHand", "RightHand", "LeftForeArm", "RightForeArm"):
        for a, b in zip(axis[:-1], axis[1:]):
            assert segment_distance(p[:, s.index(joint)], a, b).min() > 0.06 * 1.75


def test_random_pose_reproducible_and_valid():
    a = P.random_poses(20, seed=4)
    b = P.random_poses(20, seed=4)
    c = P.random_poses(20, seed=5)
    assert np.array_equal(a.local_rotations, b.local_rotations)
    assert not np.allclose(a.local_rotations, c.local_rotations)
    single = P.random_pose(np.random.default_rng(9))
    again = P.random_pose(np.random.default_rng(9))
    assert single.shape == (31, 3, 3) and np.array_equal(single, again)
    assert np.allclose(single @ np.swapaxes(single, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(single), 1.0)
    tall = P.random_pose(np.random.default_rng(9), P.builtin_skeleton(2.0))
    assert tall.shape == (31, 3, 3)


def test_random_pose_validation():
    with pytest.raises(TypeError, match="rng"):
        P.random_pose(0)
    with pytest.raises(ValueError, match="skeleton"):
        from mutualmocap.synth.motion import Skeleton
        P.random_pose(np.random.default_rng(), Skeleton(("a", "b"), (-1, 0), np.zeros((2, 3))))
    for count in (0, -3, 2.5, True, 10**7):
        with pytest.raises(ValueError, match="count"):
            P.random_poses(count)
    with pytest.raises(ValueError, match="seed"):
        P.random_poses(3, seed="x")
    with pytest.raises(ValueError, match="height_m"):
        P.random_poses(3, height_m=3.0)


def test_euler_round_trip_and_order_validation():
    rng = np.random.default_rng(0)
    for order in ("XZY", "YZX"):
        angles = rng.uniform(-1, 1, (500, 3)) * np.array([3.0, 1.5, 3.0])
        assert np.allclose(P.euler_angles(P.euler_rotation(order, angles), order), angles, atol=1e-9)
    with pytest.raises(ValueError, match="order"):
        P.euler_rotation("XYZ", np.zeros(3))


@pytest.mark.skipif(not DOCS.exists(), reason="the docs are not beside the tests")
def test_the_documented_table_is_the_one_in_the_code():
    text = DOCS.read_text()
    assert P.limits_table_markdown() in text
    for name in P.BEHAVIOURS:
        assert re.search(rf"`{name}`", text), name
