"""Association and multi-view fusion (mutualmocap.session.fusion)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mutualmocap.session.fusion import HEAD, Observation, SessionFusion, associate, fuse_joints, head_from_headset
from mutualmocap.skeleton import JOINTS

RNG = np.random.default_rng(5)


def hmd_at(x, z, heading_rad=0.0, height=1.65):
    """A level headset at (x, height, z) facing the heading (0: +Z)."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    pose = np.eye(4)
    pose[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
    pose[:3, 3] = [x, height, z]
    return pose


def body_at(headset, noise_m=0.0):
    """A standing skeleton whose head is where the headset puts it."""
    from mutualmocap.session.fusion import _standing_body

    heading = math.atan2(headset[0, 2], headset[2, 2])
    c, s = math.cos(heading), math.sin(heading)
    yaw = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    joints = head_from_headset(headset) + _standing_body() @ yaw.T
    return joints + RNG.normal(scale=noise_m, size=joints.shape)


def observe(observer, track, joints, confidence=0.8, supported=None):
    supported = np.ones(15, bool) if supported is None else supported
    return Observation(observer, track, 0, joints, np.full(15, confidence), supported)


def test_each_skeleton_goes_to_the_headset_at_its_head():
    headsets = {"a": hmd_at(0, 0), "b": hmd_at(1.2, 2.0, math.pi), "c": hmd_at(-1.2, 2.0, math.pi)}
    truth_b, truth_c = body_at(headsets["b"], 0.03), body_at(headsets["c"], 0.03)
    guest = body_at(hmd_at(0.0, 3.5, math.pi), 0.03)  # someone without a headset
    observations = [observe("a", 1, truth_c), observe("a", 2, truth_b), observe("a", 3, guest),
                    observe("b", 1, body_at(headsets["a"], 0.03)), observe("c", 9, truth_b)]
    assert associate(observations, headsets) == ["c", "b", "", "a", "b"]


def test_an_observer_never_sees_its_own_wearer_and_the_gate_holds():
    headsets = {"a": hmd_at(0, 0), "b": hmd_at(0, 2.0, math.pi)}
    mine = body_at(headsets["a"])
    assert associate([observe("a", 1, mine)], headsets) == [""]
    far = body_at(headsets["b"]) + [0.6, 0.0, 0.0]
    assert associate([observe("a", 1, far)], headsets) == [""]
    assert associate([observe("a", 1, far)], headsets, gate_m=1.0) == ["b"]


def test_two_observers_average_and_an_outlier_is_dropped():
    truth = body_at(hmd_at(0, 2.0, math.pi))
    one, two, wrong = truth + 0.02, truth - 0.02, truth.copy()
    wrong[JOINTS.index("left_hand")] += [0.8, 0.0, 0.0]  # a hand tracked on the wrong side
    joints, confidence, seen = fuse_joints([observe("a", 1, one), observe("b", 1, two), observe("c", 1, wrong)])
    assert np.allclose(joints, truth, atol=0.02)
    assert seen.all() and np.allclose(confidence, 0.8)
    # two observers that disagree: the more confident wins
    joints, _, _ = fuse_joints([observe("a", 1, truth, 0.9), observe("b", 1, wrong, 0.3)])
    assert np.allclose(joints, truth)


def test_one_observation_comes_back_as_it_is_in_new_arrays():
    truth = body_at(hmd_at(0, 2.0, math.pi))
    supported = np.arange(15) % 3 != 0
    o = observe("a", 1, truth, 0.7, supported.astype(np.uint8))  # flags as numbers: still bool out
    joints, confidence, seen = fuse_joints([o])
    assert seen.dtype == bool and np.array_equal(seen, supported)
    assert np.array_equal(joints, truth) and np.array_equal(confidence, np.where(supported, 0.7, 0.0))
    joints[0] += 1.0  # the caller may change what comes back
    assert np.array_equal(o.joints, truth)


def test_unsupported_joints_come_from_the_most_confident_and_are_unseen():
    truth = body_at(hmd_at(0, 2.0, math.pi))
    none = np.zeros(15, bool)
    joints, confidence, seen = fuse_joints([observe("a", 1, truth, 0.4, none), observe("b", 1, truth + 0.5, 0.2, none)])
    assert not seen.any() and np.allclose(joints, truth) and not confidence.any()


def test_the_session_keeps_ids_puts_heads_at_headsets_and_keeps_the_unseen():
    headsets = {"a": hmd_at(0, 0), "b": hmd_at(0.3, 2.0, math.pi)}
    fusion = SessionFusion()
    seen_b = body_at(headsets["b"], 0.02)
    guest = body_at(hmd_at(-1.0, 2.5, math.pi), 0.02)
    first = fusion.update(0, [observe("a", 1, seen_b), observe("a", 2, guest)], headsets)
    by_user = {p.user: p for p in first}
    assert set(by_user) == {"a", "b", ""}
    b = by_user["b"]
    assert np.allclose(b.joints[HEAD], head_from_headset(headsets["b"])) and b.seen.all()
    # "a" is seen by nobody: a standing body hung from its headset, unseen, head confident
    a = by_user["a"]
    assert not a.seen.any() and a.confidence[HEAD] == 1.0
    assert np.allclose(a.joints[HEAD], head_from_headset(headsets["a"]))
    assert a.joints[JOINTS.index("left_foot"), 1] < 0.2  # the feet near the floor
    # b turns away and walks: nobody sees b now; b keeps the body last seen, turned and moved
    # with the headset; the guest, unseen, leaves the state; ids stay
    headsets["b"] = hmd_at(1.3, 2.0, math.pi / 2)
    second = {p.user: p for p in fusion.update(1, [], headsets)}
    assert set(second) == {"a", "b"} and second["b"].person == b.person and second["a"].person == a.person
    moved = second["b"]
    assert not moved.seen.any()
    shoulders = moved.joints[JOINTS.index("left_shoulder")] - moved.joints[JOINTS.index("right_shoulder")]
    assert abs(shoulders[0]) < 0.1 and abs(shoulders[2]) > 0.3  # turned by 90 degrees
    assert np.allclose(moved.joints[HEAD], head_from_headset(headsets["b"]))
    # the guest's track comes back: the same person id as before
    back = fusion.update(2, [observe("a", 2, guest)], headsets)
    guest_id = next(p.person for p in first if p.user == "")
    assert any(p.person == guest_id for p in back)


def test_a_joint_nobody_sees_now_stays_where_it_was_last_seen_relative_to_the_head():
    headsets = {"a": hmd_at(0, 0), "b": hmd_at(0.3, 2.0, math.pi)}
    fusion = SessionFusion()
    first_body = body_at(headsets["b"])
    knee, foot = JOINTS.index("left_knee"), JOINTS.index("left_foot")
    first_body[knee] += [0.0, 0.1, -0.2]  # a knee raised forward (b faces -Z)
    supported = np.ones(15, bool)
    supported[foot] = False               # the foot hidden from the start, the observer's guess junk
    junk = first_body.copy()
    junk[foot] += [0.7, -0.4, 0.9]
    fusion.update(0, [observe("a", 1, junk, supported=supported)], headsets)
    # b walks 1 m along x and turns to face +X; the knee is now hidden too, the observer's
    # value for it junk as well
    headsets["b"] = hmd_at(1.3, 2.0, math.pi / 2)
    moved_body = body_at(headsets["b"])
    hidden = supported.copy()
    hidden[knee] = False
    later = moved_body.copy()
    later[[knee, foot]] += 0.8
    b = next(p for p in fusion.update(1, [observe("a", 1, later, supported=hidden)], headsets) if p.user == "b")
    assert not b.seen[knee] and not b.seen[foot] and b.seen[JOINTS.index("torso")]
    # the knee: raised forward as last seen, turned with the headset (forward is now +X)
    expected_knee = moved_body[knee] + [0.2, 0.1, 0.0]
    assert np.allclose(b.joints[knee], expected_knee, atol=1e-6)
    # the foot was never seen: a standing body's, hung from the head
    assert np.allclose(b.joints[foot], moved_body[foot], atol=1e-6)


ASSETS = __import__("pathlib").Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bodymodel" / "makehuman"


@pytest.mark.skipif(not ASSETS.is_dir(), reason=f"MakeHuman assets not found at {ASSETS} (shared data absent)")
def test_the_group_scenario_end_to_end():
    # four users at a table, every headset's recording through the node: skeletons go to the
    # right headset (issue 6: >= 99 %), and where two observers see someone, the fused body is
    # better than the average observer's and than the best one's (docs/fusion.md: 8 s, seeds
    # 0-3; this seed: 111 mm fused, 137 mm best, 234 mm mean)
    from mutualmocap.session.evaluation import evaluate_fusion

    result = evaluate_fusion("group", seed=3, seconds=8.0, frame_rate_hz=10.0, body_assets=ASSETS)
    assert result["observations"] > 50
    assert result["association_share"] >= 0.99, result
    assert result["multi_view_frames"] >= 5 and result["fused_better_share"] >= 0.8, result
    assert result["fused_mm"] < result["mean_single_mm"], result
    assert result["fused_mm"] <= result["best_single_mm"], result
