"""The body tracker's pieces: segmentation, the One Euro filter, the model file, the skeleton
step, mirroring and the accuracy measures. The shipped model's accuracy on held-out clips is
in test_tracking_accuracy.py (it needs ../shared/data)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

import mutualmocap as mm
from mutualmocap import _core
from mutualmocap.parts import PARTS
from mutualmocap.skeleton import JOINTS
from mutualmocap.tracking import BodyTracker, OneEuroFilter, PersonSegmenter, TrackerModel
from mutualmocap.tracking.evaluation import average_precision
from mutualmocap.tracking.labelled_images import MIRRORED_JOINTS, MIRRORED_PARTS, _mirror, joint_visibility
from mutualmocap.tracking.model import MAGIC

K = mm.sensor_profile("xtion-pro-live").intrinsics


def scene_depth(boxes, camera_height=1.2):
    """A level camera camera_height above a floor; boxes (x0, x1, z, top) facing it."""
    v, u = np.mgrid[0:K.height, 0:K.width].astype(np.float64)
    rx, ry = (u - K.cx) / K.fx, (v - K.cy) / K.fy
    depth = np.where(ry > 0, camera_height / np.maximum(ry, 1e-9), np.inf)
    for x0, x1, z, top in boxes:
        x, up = rx * z, camera_height - ry * z
        hit = (x >= x0) & (x <= x1) & (up >= 0) & (up <= top) & (z < depth)
        depth[hit] = z
    return np.where(depth < 8, depth, 0).astype(np.float32)


def toy_model(seed=1):
    """A small forest on toy blocks (upper half head parts, lower half torso parts): enough
    for the file and the skeleton step, not a body tracker."""
    depths, labels = [], []
    for i in range(4):
        d = np.zeros(K.shape, np.float32)
        lab = np.zeros(K.shape, np.uint8)
        y0, x0 = 40 + 10 * i, 60 + 40 * i
        d[y0:y0 + 120, x0:x0 + 40] = 2.0
        lab[y0:y0 + 60, x0:x0 + 40] = PARTS.index("head_upper_left")
        lab[y0 + 60:y0 + 120, x0:x0 + 40] = PARTS.index("torso_upper_left")
        depths.append(d)
        labels.append(lab)
    forest = _core.BodyPartForest.train(depths, labels, len(PARTS), 300, 1, 8, 30, 5, 10, 100.0, seed, 1)
    return TrackerModel(forest, [0.05] * len(JOINTS), training={"toy": True})


# --------------------------------------------------------------------------------------------
# Segmentation
# --------------------------------------------------------------------------------------------

def test_segmentation_keeps_people_and_drops_floor_table_and_wall():
    depth = scene_depth([(-0.2, 0.2, 2.5, 1.75), (0.6, 1.4, 2.0, 0.74), (-3, 3, 5.0, 2.8), (-1.2, -0.8, 3.0, 1.6)])
    segmenter = PersonSegmenter(K)
    labels, people = segmenter.segment(depth)
    assert segmenter.floor_y_m == pytest.approx(1.2, abs=0.02)
    assert [p.id for p in people] == [1, 2]
    assert people[0].centroid[0] < people[1].centroid[0]
    assert people[0].centroid[2] == pytest.approx(3.0, abs=0.01)
    assert people[1].centroid[2] == pytest.approx(2.5, abs=0.01)
    assert set(np.unique(labels)) == {0, 1, 2}
    assert np.all(depth[labels == 2] == np.float32(2.5))


def test_segmentation_of_a_cut_out_person_without_floor():
    # a person alone (the floor already removed): no floor is found, the person is kept
    depth = scene_depth([(-0.2, 0.2, 2.5, 1.75)])
    depth[depth != np.float32(2.5)] = 0
    segmenter = PersonSegmenter(K)
    _, people = segmenter.segment(depth)
    assert segmenter.floor_y_m is None and len(people) == 1


@pytest.mark.parametrize("depth, error, match", [
    ([[1.0]], TypeError, "depth_m: expected a numpy array"),
    (np.zeros((240, 320), np.float64), TypeError, "depth_m: expected dtype float32"),
    (np.zeros((10, 10), np.float32), ValueError, r"depth_m: expected shape \(240, 320\)"),
    (np.full((240, 320), np.nan, np.float32), ValueError, "depth_m: expected finite depths"),
    (np.full((240, 320), -1, np.float32), ValueError, "depth_m: expected finite depths"),
])
def test_bad_depth_input_is_named(depth, error, match):
    with pytest.raises(error, match=match):
        PersonSegmenter(K).segment(depth)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, -1e-6])
@pytest.mark.parametrize("where", [(0, 0), (120, 160), (239, 319)])
def test_one_bad_depth_among_good_ones_is_named(bad, where):
    # a single NaN, infinity or negative value anywhere, for the segmenter and the tracker alike
    depth = np.full((240, 320), 2.0, np.float32)
    depth[where] = bad
    with pytest.raises(ValueError, match="depth_m: expected finite depths"):
        PersonSegmenter(K).segment(depth)
    with pytest.raises(ValueError, match="depth_m: expected finite depths"):
        BodyTracker(toy_model()).track(depth, K, 1)


def test_fuzzed_depth_never_crashes():
    rng = np.random.default_rng(5)
    segmenter = PersonSegmenter(K)
    tracker = BodyTracker(toy_model())
    for k in range(30):
        depth = rng.choice([0.0, 0.5, 1.0, 2.5, 7.0, 1e6], size=K.shape).astype(np.float32)
        if k % 3 == 0:
            depth = (rng.random(K.shape) * 6).astype(np.float32)
        labels, people = segmenter.segment(depth)
        assert labels.shape == K.shape and len(people) <= 255
        tracker.track(depth, K, k + 1)


# --------------------------------------------------------------------------------------------
# One Euro filter
# --------------------------------------------------------------------------------------------

def test_one_euro_settles_on_a_constant_and_follows_a_step():
    f = OneEuroFilter(min_cutoff_hz=1.0, beta=0.0)
    assert f(np.array([2.0]), 0.0)[0] == 2.0
    out = [f(np.array([5.0]), t / 60)[0] for t in range(1, 240)]
    assert out[0] < 3.0  # smoothed, not jumping
    assert abs(out[-1] - 5.0) < 1e-3  # settled after 4 s
    assert np.all(np.diff(out) >= 0)  # no overshoot


def test_one_euro_speed_raises_the_cutoff_and_nan_holds():
    slow, fast = OneEuroFilter(1.0, 0.0), OneEuroFilter(1.0, 5.0)
    for f in (slow, fast):
        f(np.zeros(1), 0.0)
    for t in range(1, 10):
        a, b = slow(np.array([t * 0.05]), t / 60), fast(np.array([t * 0.05]), t / 60)
    assert abs(b[0] - 0.45) < abs(a[0] - 0.45)  # the fast-moving value lags less with beta
    held = fast(np.array([np.nan]), 11 / 60)
    assert np.isfinite(held[0]) and held[0] == pytest.approx(b[0])


@pytest.mark.parametrize("kwargs, match", [({"min_cutoff_hz": 0}, "min_cutoff_hz"), ({"beta": -1}, "beta"),
                                           ({"derivative_cutoff_hz": float("nan")}, "derivative_cutoff_hz")])
def test_one_euro_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        OneEuroFilter(**kwargs)


# --------------------------------------------------------------------------------------------
# The model file
# --------------------------------------------------------------------------------------------

def test_model_file_round_trips_bit_exactly(tmp_path):
    model = toy_model()
    path = tmp_path / "toy.mmtrack"
    model.save(path)
    again = TrackerModel.load(path)
    assert again.to_bytes() == model.to_bytes() == path.read_bytes()
    assert again.push_back_m == model.push_back_m and again.training == {"toy": True}
    assert again.vertical_offset_m == model.vertical_offset_m
    depth = scene_depth([(-0.2, 0.2, 2.5, 1.75)])
    a = np.zeros(K.shape + (len(PARTS),), np.float32)
    b = np.zeros_like(a)
    model.forest.classify(depth, None, a)
    again.forest.classify(depth, None, b)
    assert np.array_equal(a, b)
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask  # readable as any file the user writes


def test_vertical_offset_moves_the_joints_down_and_old_files_read_as_zero():
    model = toy_model()
    depth = scene_depth([(-0.2, 0.2, 2.5, 1.75)])
    _, plain = BodyTracker(model, smoothing=False).propose(depth, K)
    head = JOINTS.index("head")
    offset = [0.0] * len(JOINTS)
    offset[head] = 0.07
    moved_model = TrackerModel(model.forest, model.push_back_m, model.bandwidth_m, model.proposal, {}, offset)
    _, moved = BodyTracker(moved_model, smoothing=False).propose(depth, K)
    assert np.allclose(moved[0][1][head], plain[0][1][head] + [0, 0.07, 0])
    others = [j for j in range(len(JOINTS)) if j != head]
    assert np.array_equal(moved[0][1][others], plain[0][1][others], equal_nan=True)
    # a file written before the offset existed: its metadata lacks the key
    data = moved_model.to_bytes()
    n = int.from_bytes(data[8:12], "little")
    meta = json.loads(data[12:12 + n])
    del meta["vertical_offset_m"]
    text = json.dumps(meta).encode()
    old = TrackerModel.from_bytes(MAGIC + len(text).to_bytes(4, "little") + text + data[12 + n:])
    assert old.vertical_offset_m == [0.0] * len(JOINTS)
    with pytest.raises(ValueError, match="vertical_offset_m"):
        TrackerModel(model.forest, model.push_back_m, vertical_offset_m=[0.0, 0.1])


def test_damaged_model_files_give_clear_errors(tmp_path):
    data = toy_model().to_bytes()
    cases = {
        "truncated": data[: len(data) // 2],
        "header only": data[:10],
        "other magic": b"NOTMODEL" + data[8:],
        "flipped byte": data[:-20] + bytes([data[-20] ^ 0xFF]) + data[-19:],
    }
    for name, damaged in cases.items():
        with pytest.raises(ValueError) as error:
            TrackerModel.from_bytes(damaged, source=name)
        assert name in str(error.value)
    # a forest of another version
    n = int.from_bytes(data[8:12], "little")
    forest_at = 12 + n
    other = data[:forest_at + 8] + (99).to_bytes(4, "little") + data[forest_at + 12:]
    with pytest.raises(ValueError, match="version 99"):
        TrackerModel.from_bytes(other, source="other version")
    with pytest.raises(FileNotFoundError, match="no tracker model"):
        TrackerModel.load(tmp_path / "missing.mmtrack")
    assert data.startswith(MAGIC)


def test_fuzzed_model_bytes_load_only_when_the_change_is_harmless():
    # the forest is checksummed: a change there always fails; the JSON metadata may absorb a
    # change (a digit of a push-back) and then the model must still work
    rng = np.random.default_rng(3)
    data = toy_model().to_bytes()
    forest_at = 12 + int.from_bytes(data[8:12], "little")
    depth = scene_depth([(-0.2, 0.2, 2.5, 1.75)])
    for _ in range(60):
        damaged = bytearray(data)
        where = rng.integers(0, len(data), 2)
        for i in where:
            damaged[i] = (damaged[i] + int(rng.integers(1, 256))) % 256
        try:
            model = TrackerModel.from_bytes(bytes(damaged), "fuzz")
        except ValueError as error:
            assert "fuzz" in str(error)
            continue
        assert np.all(where < forest_at)
        try:
            BodyTracker(model).track(depth, K, 1)
        except ValueError as error:  # a proposal parameter the proposer refuses, named
            assert "params" in str(error)


# --------------------------------------------------------------------------------------------
# The skeleton step
# --------------------------------------------------------------------------------------------

def test_tracks_keep_their_ids_and_people_get_their_own():
    tracker = BodyTracker(toy_model())
    ids = []
    for k in range(10):
        x = 0.02 * k  # walking slowly to the right
        depth = scene_depth([(-1.0 + x, -0.6 + x, 2.5, 1.75), (0.6, 1.0, 3.0, 1.7)])
        people = tracker.track(depth, K, 1_000_000_000 + k * 33_333_333)
        assert len(people) == 2
        ids.append([p.track_id for p in people])
        for p in people:
            assert p.joints.shape == (15, 3) and np.isfinite(p.joints).all()
            assert p.confidence.shape == (15,) and np.all((p.confidence >= 0) & (p.confidence <= 1))
    assert all(i == ids[0] for i in ids) and len(set(ids[0])) == 2
    # after a gap longer than forget_after_s, new ids
    late = tracker.track(scene_depth([(0.6, 1.0, 3.0, 1.7)]), K, 5_000_000_000)
    assert late[0].track_id not in ids[0]


def test_a_wrongly_learned_bone_is_learned_anew():
    # a track whose neck-head length was learned from bad frames (1 m) must not reject the
    # true head (11 cm above the neck) for ever: after RELEARN_AFTER frames it is accepted
    from types import SimpleNamespace

    from mutualmocap.tracking.body_tracker import BONES, RELEARN_AFTER, OneEuroFilter, _Track

    tracker = BodyTracker(toy_model(), smoothing=False)
    joints = np.zeros((len(JOINTS), 3))
    joints[:, 2] = 2.0
    for j, name in enumerate(JOINTS):  # a plausible skeleton: every bone 10-40 cm
        joints[j, 1] = {"head": -0.11, "neck": 0.0}.get(name, 0.05 * (j % 7))
        joints[j, 0] = 0.04 * j
    track = _Track(1, np.array([0.0, 0.0, 2.0]), 0, joints.copy(), OneEuroFilter(1.5, 0.8))
    lengths = np.linalg.norm(joints[[JOINTS.index(b) for _, b in BONES]]
                             - joints[[JOINTS.index(a) for a, _ in BONES]], axis=1)
    track.bone_sum[:] = 10 * lengths
    track.bone_count[:] = 10
    head_bone = BONES.index(("neck", "head"))
    track.bone_sum[head_bone] = 10 * 1.0  # learned wrong
    segment = SimpleNamespace(centroid=(0.0, 0.0, 2.0))
    supported = []
    for frame in range(RELEARN_AFTER + 3):
        person = tracker._skeleton(track, segment, joints.copy(), np.ones(len(JOINTS)), frame + 1)
        supported.append(bool(person.supported[JOINTS.index("head")]))
    assert supported[:RELEARN_AFTER - 1] == [False] * (RELEARN_AFTER - 1)
    assert all(supported[RELEARN_AFTER:])
    assert abs(track.bone_sum[head_bone] / track.bone_count[head_bone] - lengths[head_bone]) < 1e-9


def test_track_checks_its_arguments():
    tracker = BodyTracker(toy_model())
    depth = scene_depth([(-0.2, 0.2, 2.5, 1.75)])
    tracker.track(depth, K, 10)
    with pytest.raises(ValueError, match="timestamp_ns: expected times that increase"):
        tracker.track(depth, K, 10)
    with pytest.raises(TypeError, match="timestamp_ns"):
        tracker.track(depth, K, 1.5)
    with pytest.raises(TypeError, match="intrinsics"):
        tracker.track(depth, (1, 2, 3), 20)
    with pytest.raises(ValueError, match="depth_m: expected shape"):
        tracker.track(depth[:100], K, 30)
    tracker.reset()
    tracker.track(depth, K, 5)  # a new stream may start anywhere
    with pytest.raises(ValueError, match="min_confidence"):
        BodyTracker(toy_model(), min_confidence=2)


def test_joint_names_are_public():
    assert mm.JOINT_NAMES == JOINTS and len(mm.JOINT_NAMES) == 15


# --------------------------------------------------------------------------------------------
# Mirroring and the measures
# --------------------------------------------------------------------------------------------

def test_mirroring_swaps_sides_and_undoes_itself():
    assert np.array_equal(MIRRORED_PARTS[MIRRORED_PARTS], np.arange(len(PARTS)))
    assert PARTS[MIRRORED_PARTS[PARTS.index("left_hand")]] == "right_hand"
    assert PARTS[MIRRORED_PARTS[PARTS.index("head_upper_left")]] == "head_upper_right"
    assert JOINTS[MIRRORED_JOINTS[JOINTS.index("left_knee")]] == "right_knee"
    rng = np.random.default_rng(1)
    depth = rng.random(K.shape).astype(np.float32)
    labels = rng.integers(0, len(PARTS), K.shape).astype(np.uint8)
    joints = rng.normal(size=(15, 3)) + [0, 0, 3]
    visible = rng.random(15) > 0.5
    once = _mirror(depth, labels, joints, visible, K)
    twice = _mirror(*once, K)
    assert np.array_equal(twice[0], depth) and np.array_equal(twice[1], labels)
    assert np.allclose(twice[2], joints) and np.array_equal(twice[3], visible)
    # a joint projects to the mirrored pixel
    u = K.project(joints[:1])[0, 0]
    u_mirrored = K.project(once[2][MIRRORED_JOINTS[:1]])[0, 0]
    assert u_mirrored == pytest.approx(K.width - 1 - u)


def test_a_joint_is_visible_only_where_its_own_surface_is_seen():
    # a torso patch in the middle of the image, a left forearm/wrist patch to its right
    labels = np.zeros(K.shape, np.uint8)
    labels[100:140, 140:180] = PARTS.index("torso_upper_left")
    labels[100:110, 200:210] = PARTS.index("left_wrist")
    z = 2.5
    def at(u, v):  # the camera-frame point at pixel (u, v), z metres away
        return [(u - K.cx) * z / K.fx, (v - K.cy) * z / K.fy, z]
    joints = np.tile(at(5, 5), (15, 1))  # off the body
    hand, torso, elbow = JOINTS.index("left_hand"), JOINTS.index("torso"), JOINTS.index("right_elbow")
    joints[hand] = at(205, 105)     # on its own wrist: seen
    joints[torso] = at(160, 120)    # on the torso: seen
    joints[elbow] = at(150, 110)    # projects onto the torso: hidden behind it
    joints[JOINTS.index("head")] = [0.0, 0.0, -1.0]  # behind the camera
    seen, on_body = joint_visibility(joints, K, labels)
    assert seen[hand] and on_body[hand] and seen[torso] and on_body[torso]
    assert on_body[elbow] and not seen[elbow]
    assert seen.sum() == 2 and on_body.sum() == 3


def test_average_precision():
    assert average_precision(np.array([0.9, 0.8]), np.array([True, True]), 2) == pytest.approx(1.0)
    assert average_precision(np.array([0.9, 0.8]), np.array([False, True]), 1) == pytest.approx(0.5)
    assert average_precision(np.array([0.9, 0.8]), np.array([True, False]), 2) == pytest.approx(0.5)
    assert average_precision(np.array([]), np.array([], bool), 0) == 0.0


# --------------------------------------------------------------------------------------------
# mutualmocap train
# --------------------------------------------------------------------------------------------

def run_cli(*args):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "mutualmocap.cli", *args], capture_output=True, text=True)


def test_cli_train_writes_a_model_that_tracks(tmp_path):
    # capsule bodies and procedural poses only (no data needed): tiny, but the whole path
    out = tmp_path / "tiny.mmtrack"
    result = run_cli("train", "--out", str(out), "--images", "12", "--validation-images", "6", "--trees", "1",
                     "--depth", "6", "--pixels", "100", "--features", "10", "--thresholds", "3", "--threads", "1")
    assert result.returncode == 0, result.stderr
    assert "wrote" in result.stdout and "training clips" in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.mmtrack"]  # the checkpoint is gone
    model = TrackerModel.load(out)
    assert model.training["images"] == 12 and model.training["body_assets"] is None
    assert model.training["forest"]["balance_classes"] is True
    assert len(model.bandwidth_m) == 15 and len(model.vertical_offset_m) == 15
    people = BodyTracker(model).track(scene_depth([(-0.2, 0.2, 2.5, 1.75)]), K, 1)
    assert len(people) == 1


@pytest.mark.parametrize("args, match", [
    (["--images", "0"], "--images: expected a positive count"),
    (["--threads", "99"], "--threads"),
    (["--mocap", "/nowhere"], "--mocap: expected a folder"),
    (["--body-assets", "/nowhere"], "--body-assets"),
])
def test_cli_train_bad_arguments(tmp_path, args, match):
    result = run_cli("train", "--out", str(tmp_path / "m.mmtrack"), *args)
    assert result.returncode == 2 and match in result.stderr, result.stderr
    assert list(tmp_path.iterdir()) == []


def test_cli_train_uniform_pixels_is_recorded(tmp_path):
    out = tmp_path / "uniform.mmtrack"
    result = run_cli("train", "--out", str(out), "--images", "6", "--validation-images", "3", "--trees", "1",
                     "--depth", "4", "--pixels", "50", "--features", "5", "--thresholds", "2", "--threads", "1",
                     "--uniform-pixels")
    assert result.returncode == 0, result.stderr
    assert TrackerModel.load(out).training["forest"]["balance_classes"] is False


def test_cli_train_out_in_a_missing_folder(tmp_path):
    result = run_cli("train", "--out", str(tmp_path / "no" / "m.mmtrack"))
    assert result.returncode == 2 and "--out" in result.stderr


def test_the_torso_is_put_where_it_is_defined_from_the_neck_and_hips():
    from mutualmocap.tracking.body_tracker import _derive_torso

    names = list(mm.JOINT_NAMES)
    joints = np.full((15, 3), np.nan)
    confidence = np.zeros(15)
    joints[names.index("neck")] = (0.0, 1.5, 2.0)
    joints[names.index("left_hip")] = (0.1, 0.9, 2.1)
    joints[names.index("right_hip")] = (-0.1, 0.9, 1.9)
    confidence[[names.index("neck"), names.index("left_hip"), names.index("right_hip")]] = (0.9, 0.5, 0.7)
    kept = joints.copy()
    kept[names.index("right_hip")] = np.nan
    _derive_torso(kept, confidence.copy())
    assert np.isnan(kept[names.index("torso")]).all()  # without both hips the torso keeps its own
    _derive_torso(joints, confidence)
    np.testing.assert_allclose(joints[names.index("torso")], (0.0, 1.2, 2.0))
    assert confidence[names.index("torso")] == 0.5  # none of its own: the weakest of the three


def test_the_head_is_pushed_by_how_much_the_person_faces_the_camera():
    from mutualmocap.tracking.body_tracker import _push_head_by_facing, facing_cosine

    names = list(mm.JOINT_NAMES)
    joints = np.full((15, 3), np.nan)
    joints[names.index("head")] = (0.0, -0.3, 2.0)
    assert facing_cosine(joints) is None  # no shoulders: no facing, no push
    _push_head_by_facing(joints, 0.03)
    np.testing.assert_array_equal(joints[names.index("head")], (0.0, -0.3, 2.0))
    joints[names.index("left_shoulder")] = (0.2, 0.0, 2.0)   # the left shoulder on the image's right:
    joints[names.index("right_shoulder")] = (-0.2, 0.0, 2.0)  # facing the camera
    assert facing_cosine(joints) == pytest.approx(1.0)
    _push_head_by_facing(joints, 0.03)
    head = joints[names.index("head")]
    assert np.linalg.norm(head) == pytest.approx(np.linalg.norm((0.0, -0.3, 2.0)) + 0.03)  # 3 cm beyond
    np.testing.assert_allclose(np.cross(head, (0.0, -0.3, 2.0)), 0.0, atol=1e-12)       # along its ray
    joints[[names.index("left_shoulder"), names.index("right_shoulder")]] = joints[
        [names.index("right_shoulder"), names.index("left_shoulder")]]
    assert facing_cosine(joints) == pytest.approx(-1.0)  # the back to the camera


def test_the_head_facing_push_is_saved_and_checked(tmp_path):
    from dataclasses import replace

    from mutualmocap.tracking.model import TrackerModel, shipped_model_path

    model = TrackerModel.load(shipped_model_path())
    changed = replace(model, head_facing_push_m=0.025)
    back = TrackerModel.from_bytes(changed.to_bytes())
    assert back.head_facing_push_m == 0.025
    with pytest.raises(ValueError, match="head_facing_push_m"):
        replace(model, head_facing_push_m=0.5)


def test_a_limb_joint_with_an_implausible_bone_loses_confidence_not_its_place():
    from mutualmocap.skeleton import BONES
    from mutualmocap.tracking.body_tracker import _weigh_by_bone_lengths

    names = list(mm.JOINT_NAMES)
    joints = np.full((15, 3), np.nan)
    joints[names.index("neck")] = (0.0, 1.5, 2.0)
    joints[names.index("left_hip")] = (0.1, 1.0, 2.0)
    joints[names.index("right_hip")] = (-0.1, 1.0, 2.0)  # the trunk: 0.5 m
    joints[names.index("left_shoulder")] = (0.2, 1.45, 2.0)
    joints[names.index("left_elbow")] = (0.2, 1.2, 2.0)   # 0.25 m: half the trunk
    joints[names.index("right_shoulder")] = (-0.2, 1.45, 2.0)
    joints[names.index("right_elbow")] = (-0.2, 0.65, 2.0)  # 0.8 m: far too long
    ratios = [0.5 if (a, b) in (("left_shoulder", "left_elbow"), ("right_shoulder", "right_elbow")) else 0.3
              for a, b in BONES]
    confidence = np.ones(15)
    before = joints.copy()
    _weigh_by_bone_lengths(joints, confidence, [float(r) for r in ratios])
    np.testing.assert_array_equal(joints, before)  # positions never move
    assert confidence[names.index("left_elbow")] == pytest.approx(1.0)
    assert confidence[names.index("right_elbow")] < 0.05
    unweighed = np.ones(15)
    _weigh_by_bone_lengths(joints, unweighed, [])  # a model without learned ratios
    assert (unweighed == 1.0).all()


def test_propose_reports_the_parts_it_classified_smoothed_or_not():
    # a toy-block person in front of the camera: the smoothed and the unsmoothed proposers
    # classify the same grid pixels, and smoothing only cleans up the toy parts
    depth = np.zeros(K.shape, np.float32)
    truth = np.zeros(K.shape, np.uint8)
    depth[60:180, 140:180] = 2.0
    truth[60:120, 140:180] = PARTS.index("head_upper_left")
    truth[120:180, 140:180] = PARTS.index("torso_upper_left")
    reported = {}
    for radius in (0, 2):
        model = toy_model()
        model.proposal["smoothing_radius"] = radius
        parts = np.full(K.shape, 255, np.uint8)
        _, found = BodyTracker(model, smoothing=False).propose(depth, K, parts)
        assert len(found) == 1
        reported[radius] = parts
    classified = reported[0] != 255
    assert np.array_equal(classified, reported[2] != 255)
    assert classified.sum() == 60 * 20 and not classified[1::2, :].any()  # every second pixel in x and y
    right = {r: (p[classified] == truth[classified]).mean() for r, p in reported.items()}
    assert right[2] >= right[0] >= 0.8, right


def test_a_model_file_without_smoothing_settings_reads_with_the_defaults(tmp_path):
    from mutualmocap.tracking.model import DEFAULT_PROPOSAL

    model = toy_model()
    for key in ("smoothing_radius", "smoothing_depth_gate_m"):
        del model.proposal[key]
    path = tmp_path / "old.mmtrack"
    model.save(path)
    loaded = TrackerModel.load(path)
    assert loaded.proposal == DEFAULT_PROPOSAL
    loaded.proposal["smoothing_radius"] = 9
    with pytest.raises(ValueError, match="smoothing radius"):
        BodyTracker(loaded).propose(np.zeros(K.shape, np.float32), K)
