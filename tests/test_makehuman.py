"""The MakeHuman body (mutualmocap.synth.makehuman) and the body-part table (mutualmocap.parts).

Tests that need the MakeHuman assets skip when ../shared/data is absent (a user's machine).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from mutualmocap.geometry import rotation_x, rotation_y, rotation_z
from mutualmocap.parts import BACKGROUND, JOINT_PARTS, PART_INDEX, PART_TO_JOINT, PARTS
from mutualmocap.skeleton import JOINTS
from mutualmocap.synth.makehuman import (
    BodyShape,
    load_makehuman,
    macro_weights,
    rotation_between,
)
from mutualmocap.synth.motion import Motion, Skeleton

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
ASSETS = DATA / "bodymodel" / "makehuman"
MOCAP = DATA / "mocap" / "cmu"
needs_assets = pytest.mark.skipif(
    not (ASSETS / "3dobjs" / "base.obj").is_file(),
    reason=f"MakeHuman assets not found at {ASSETS} (shared data folder absent)")


# ------------------------------------------------------------------------- no assets needed


def test_part_table_covers_every_joint():
    assert PARTS[BACKGROUND] == "background"
    assert len(PARTS) - 1 >= 20
    assert len(set(PARTS)) == len(PARTS) and len(PARTS) <= 256
    assert list(PART_TO_JOINT) == list(PARTS[1:])
    assert set(PART_TO_JOINT.values()) == set(JOINTS)
    for joint in JOINTS:
        assert JOINT_PARTS[joint], joint
    for part, joint in PART_TO_JOINT.items():  # sides agree
        for side in ("left", "right"):
            if part.startswith(side):  # limbs; head and torso quarters vote for midline joints
                assert joint.startswith(side), (part, joint)


def test_body_shape_validates():
    with pytest.raises(ValueError, match="height_m"):
        BodyShape(height_m=1.2)
    with pytest.raises(ValueError, match="height_m"):
        BodyShape(height_m=2.1)
    with pytest.raises(ValueError, match="age"):
        BodyShape(age=0.3)
    with pytest.raises(ValueError, match="gender"):
        BodyShape(gender=1.5)
    with pytest.raises(ValueError, match="clothing_m"):
        BodyShape(clothing_m=0.05)
    with pytest.raises(ValueError, match="ethnicity"):
        BodyShape(ethnicity=(0, 0, 0))
    assert BodyShape(ethnicity=(2, 1, 1)).ethnicity == (0.5, 0.25, 0.25)


def test_macro_weights_are_tents_that_sum_to_one():
    assert macro_weights("gender", 0.3) == pytest.approx({"female": 0.7, "male": 0.3})
    assert macro_weights("weight", 0.5) == {"averageweight": 1.0}
    assert macro_weights("weight", 0.0) == {"minweight": 1.0}
    assert macro_weights("height", 1.0) == {"maxheight": 1.0}
    for variable in ("gender", "age", "muscle", "weight", "height", "proportions"):
        for value in np.linspace(0, 1, 11):
            assert sum(macro_weights(variable, value).values()) == pytest.approx(1.0)


def test_rotation_between_is_the_least_rotation():
    rng = np.random.default_rng(3)
    for _ in range(50):
        a, b = rng.normal(size=3), rng.normal(size=3)
        r = rotation_between(a, b)
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-12) and np.linalg.det(r) == pytest.approx(1.0)
        assert np.allclose(r @ (a / np.linalg.norm(a)), b / np.linalg.norm(b), atol=1e-12)
        axis = np.cross(a, b)
        assert np.allclose(r @ axis, axis, atol=1e-9)  # no twist: the common normal stays
    r = rotation_between([0, 1, 0], [0, -1, 0])
    assert np.allclose(r @ [0, 1, 0], [0, -1, 0], atol=1e-12)


def test_missing_folder_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="not a directory"):
        load_makehuman(tmp_path / "nowhere")
    with pytest.raises(ValueError, match=r"3dobjs/base\.obj, not found"):
        load_makehuman(tmp_path)


# --------------------------------------------------------------------------- with assets


@pytest.fixture(scope="module")
def body():
    if not (ASSETS / "3dobjs" / "base.obj").is_file():
        pytest.skip(f"MakeHuman assets not found at {ASSETS} (shared data folder absent)")
    return load_makehuman(ASSETS)


def _link_assets(tmp_path: Path, leave_out: str | None = None) -> Path:
    """A copy of the asset folder made of symbolic links (no data copied), minus one file."""
    for source in ASSETS.rglob("*"):
        relative = source.relative_to(ASSETS)
        if source.is_dir() or str(relative) == leave_out:
            continue
        target = tmp_path / relative
        target.parent.mkdir(parents=True, exist_ok=True)
        target.symlink_to(source)
    return tmp_path


@needs_assets
@pytest.mark.parametrize("missing", ["rigs/weights.cmu_mb.json", "mesh_metadata/basemesh_vertex_groups.json",
                                     "rigs/rig.cmu_mb.json"])
def test_a_missing_file_is_named(tmp_path, missing):
    folder = _link_assets(tmp_path, leave_out=missing)
    with pytest.raises(ValueError, match=f"body_assets: expected .*{missing}, not found"):
        load_makehuman(folder)


@needs_assets
def test_bad_content_is_named(tmp_path):
    folder = _link_assets(tmp_path, leave_out="rigs/rig.cmu_mb.json")
    (folder / "rigs" / "rig.cmu_mb.json").write_text("{not json")
    with pytest.raises(ValueError, match="rig.cmu_mb.json: expected JSON"):
        load_makehuman(folder)
    folder2 = _link_assets(tmp_path / "b", leave_out="targets/macrodetails/universal-male-young-averagemuscle-maxweight.target.gz")
    with pytest.raises(ValueError, match="universal-male-young-averagemuscle-maxweight.target.gz, not found"):
        load_makehuman(folder2, shape=BodyShape(weight=1.0))


def test_loads_with_documented_shapes(body):
    v, f = body.rest_vertices_m, body.faces
    count = len(v)
    assert v.shape == (count, 3) and v.dtype == np.float64 and count > 10_000
    assert f.dtype == np.int32 and f.shape[1] == 3 and f.min() == 0 and f.max() == count - 1
    assert len(np.unique(f)) == count  # only the vertices the body's faces use
    assert body.part_labels.shape == (count,) and body.part_labels.dtype == np.uint8
    assert len(body.joint_names) == 31 and body.joint_names[0] == "Hips"
    assert body.joint_heads_m.shape == body.joint_tails_m.shape == (31, 3)
    assert body.skin_weights.shape == (count, 31)


def test_body_stands_on_the_floor_facing_plus_z(body):
    v = body.rest_vertices_m
    assert 1.6 <= body.height_m <= 1.9
    assert v[:, 1].min() == pytest.approx(0.0, abs=1e-9)
    labels = body.part_labels
    head = v[np.isin(labels, [PART_INDEX[p] for p in PARTS if p.startswith("head_")])]
    nose = head[np.argmax(head[:, 2])]
    assert abs(nose[0]) < 0.01 and nose[2] > head[:, 2].mean() + 0.05  # the nose points +Z
    assert nose[1] < head[:, 1].max() - 0.1  # and it is the nose, not the crown
    for side in ("left", "right"):
        foot = v[labels == PART_INDEX[f"{side}_foot"]]
        ankle = body.joint_heads_m[body.bone(f"{side.capitalize()}Foot")]
        assert foot[:, 2].max() > ankle[2] + 0.12  # toes ahead (+Z) of the ankle
        assert foot[:, 2].min() > ankle[2] - 0.1  # the heel only a little behind
    # the pelvis above x = z = 0, joints inside the body's box
    assert np.allclose(body.joint_heads_m[0, [0, 2]], 0.0)
    assert np.all(body.joint_heads_m >= v.min(axis=0)) and np.all(body.joint_heads_m <= v.max(axis=0))


def test_weights_are_normalised(body):
    w = body.skin_weights
    assert np.all(w >= 0)
    assert np.allclose(w.sum(axis=1), 1.0, atol=1e-9)
    assert (w > 0).sum(axis=1).max() <= 8


def test_every_vertex_is_labelled_and_sides_are_the_persons_own(body):
    labels, x = body.part_labels, body.rest_vertices_m[:, 0]
    assert np.all(labels != BACKGROUND) and labels.max() < len(PARTS)
    assert len(np.unique(labels)) >= 20
    assert len(np.unique(labels)) == len(PARTS) - 1  # every part occurs
    for i, part in enumerate(PARTS):
        on = labels == i
        if "left" in part:
            assert np.all(x[on] >= 0), part  # the person's left is +X
        if "right" in part:
            assert np.all(x[on] < 0), part
    # a limb's side also matches its bones: left-arm vertices hang from Left* bones
    left_arm = np.isin(labels, [PART_INDEX[p] for p in ("left_upper_arm", "left_forearm", "left_hand")])
    assert x[left_arm].min() > 0.1


def test_neutral_shape_is_base_obj(body):
    vertices = []
    with open(ASSETS / "3dobjs" / "base.obj") as handle:
        for line in handle:
            if line.startswith("v "):
                vertices.append([float(t) for t in line.split()[1:4]])
    base = np.array(vertices)[body.source_vertex_ids] * 0.1  # decimetres -> metres
    shift = body.rest_vertices_m - base
    assert np.allclose(shift, shift[0], atol=1e-9)  # the same body, only moved
    assert np.allclose(load_makehuman(ASSETS, shape=BodyShape()).rest_vertices_m, body.rest_vertices_m)


def _waist_width(model) -> float:
    v, labels = model.rest_vertices_m, model.part_labels
    lower = np.isin(labels, [PART_INDEX["torso_lower_left"], PART_INDEX["torso_lower_right"]])
    y0 = np.median(v[lower, 1])
    band = lower & (np.abs(v[:, 1] - y0) < 0.03)
    return float(np.ptp(v[band, 0]) + np.ptp(v[band, 2]))


def test_shape_targets_change_the_body_sensibly(body):
    tall = load_makehuman(ASSETS, shape=BodyShape(height=1.0))
    short = load_makehuman(ASSETS, shape=BodyShape(height=0.0))
    assert tall.height_m > 1.1 * body.height_m and short.height_m < 0.9 * body.height_m
    # the rig follows the shape: knees and head higher on the tall body
    knee = body.bone("LeftLeg")
    assert tall.joint_heads_m[knee, 1] > body.joint_heads_m[knee, 1] + 0.05
    heavy = load_makehuman(ASSETS, shape=BodyShape(weight=1.0))
    thin = load_makehuman(ASSETS, shape=BodyShape(weight=0.0))
    assert _waist_width(heavy) > _waist_width(body) + 0.03 > _waist_width(thin) + 0.03
    male = load_makehuman(ASSETS, shape=BodyShape(gender=1.0))
    female = load_makehuman(ASSETS, shape=BodyShape(gender=0.0))
    assert male.height_m > female.height_m + 0.05
    for model in (tall, short, heavy, male):
        assert model.rest_vertices_m[:, 1].min() == pytest.approx(0.0, abs=1e-9)
        assert np.allclose(model.skin_weights.sum(axis=1), 1.0)


@pytest.mark.parametrize("height_m", [1.5, 1.72, 1.95])
def test_height_m_is_met(body, height_m):
    model = load_makehuman(ASSETS, shape=BodyShape(height_m=height_m, gender=0.8))
    assert model.height_m == pytest.approx(height_m, abs=1e-6)
    assert model.shape.height_m == height_m
    v = model.rest_vertices_m
    assert np.all(model.joint_heads_m[:, 1] < v[:, 1].max()) and np.all(model.joint_heads_m[:, 1] > 0)


def test_clothing_and_hair_move_along_normals(body):
    dressed = load_makehuman(ASSETS, shape=BodyShape(clothing_m=0.015, hair_m=0.03))
    v0, v1 = body.rest_vertices_m, dressed.rest_vertices_m
    hand = body.part_labels == PART_INDEX["left_hand"]
    lift = np.median(v1[hand, 1] - v0[hand, 1])  # thicker soles lift the whole body
    assert 0.01 < lift < 0.02
    offsets = np.linalg.norm(v1[hand] - v0[hand] - [0, lift, 0], axis=1)
    assert np.percentile(offsets, 90) < 1e-4 and offsets.max() < 0.005  # bare hands (tapering at the wrist)
    moved = np.linalg.norm(v1 - v0 - [0, lift, 0], axis=1)
    torso = np.isin(body.part_labels, [PART_INDEX["torso_upper_left"], PART_INDEX["torso_lower_right"]])
    assert np.median(moved[torso]) == pytest.approx(0.015, abs=0.002)  # clothes on the torso
    normals_out = (v1 - v0 - [0, lift, 0])[torso]
    centre = body.joint_heads_m[body.bone("Spine")]
    assert np.mean(np.einsum("ij,ij->i", normals_out, v0[torso] - centre) > 0) > 0.95  # outwards
    assert dressed.height_m > body.height_m + 0.02  # hair on top (and soles)
    assert np.array_equal(dressed.part_labels, body.part_labels)


# ----------------------------------------------------------------------------- posing


def _rest_motion(body, rotations=None) -> Motion:
    skeleton = body.rest_skeleton()
    local = np.tile(np.eye(3), (1, skeleton.joint_count, 1, 1)) if rotations is None else rotations
    return Motion(skeleton, 30.0, body.joint_heads_m[:1], local)


def test_identity_motion_of_the_rest_skeleton_gives_the_rest_mesh(body):
    motion = _rest_motion(body)
    posed = body.pose(motion, 0)
    assert posed.shape == body.rest_vertices_m.shape
    assert np.abs(posed - body.rest_vertices_m).max() < 1e-5
    # tracker joints agree with Motion.tracker_joints on the same skeleton
    assert np.allclose(body.tracker_joints(motion, 0), motion.tracker_joints()[0], atol=1e-9)


# A CMU-like skeleton in BVH style (MotionBuilder names, T pose, metres, facing +Z).
_CMU_JOINTS = [
    ("Hips", None, (0, 0, 0)),
    ("LHipJoint", "Hips", (0, 0, 0)), ("LeftUpLeg", "LHipJoint", (0.09, -0.09, 0.03)),
    ("LeftLeg", "LeftUpLeg", (0.0, -0.42, 0.0)), ("LeftFoot", "LeftLeg", (0.0, -0.40, 0.0)),
    ("LeftToeBase", "LeftFoot", (0.0, -0.03, 0.12)),
    ("RHipJoint", "Hips", (0, 0, 0)), ("RightUpLeg", "RHipJoint", (-0.09, -0.09, 0.03)),
    ("RightLeg", "RightUpLeg", (0.0, -0.42, 0.0)), ("RightFoot", "RightLeg", (0.0, -0.40, 0.0)),
    ("RightToeBase", "RightFoot", (0.0, -0.03, 0.12)),
    ("LowerBack", "Hips", (0, 0, 0)), ("Spine", "LowerBack", (0, 0.12, -0.01)),
    ("Spine1", "Spine", (0, 0.12, 0)), ("Neck", "Spine1", (0, 0, 0)),
    ("Neck1", "Neck", (0, 0.09, 0.01)), ("Head", "Neck1", (0, 0.09, 0)),
    ("LeftShoulder", "Spine1", (0, 0, 0)), ("LeftArm", "LeftShoulder", (0.19, 0.05, 0)),
    ("LeftForeArm", "LeftArm", (0.27, 0, 0)), ("LeftHand", "LeftForeArm", (0.25, 0, 0)),
    ("LeftFingerBase", "LeftHand", (0, 0, 0)), ("LeftHandIndex1", "LeftFingerBase", (0.04, 0, 0)),
    ("LThumb", "LeftHand", (0, 0, 0)),
    ("RightShoulder", "Spine1", (0, 0, 0)), ("RightArm", "RightShoulder", (-0.19, 0.05, 0)),
    ("RightForeArm", "RightArm", (-0.27, 0, 0)), ("RightHand", "RightForeArm", (-0.25, 0, 0)),
    ("RightFingerBase", "RightHand", (0, 0, 0)), ("RightHandIndex1", "RightFingerBase", (-0.04, 0, 0)),
    ("RThumb", "RightHand", (0, 0, 0)),
]
_CMU_ENDS = {"LeftToeBase": (0, 0, 0.06), "RightToeBase": (0, 0, 0.06), "Head": (0, 0.09, 0),
             "LeftHandIndex1": (0.03, 0, 0), "RightHandIndex1": (-0.03, 0, 0),
             "LThumb": (0.03, 0, 0.03), "RThumb": (-0.03, 0, 0.03)}


def _cmu_skeleton() -> Skeleton:
    names = tuple(n for n, _, _ in _CMU_JOINTS)
    parents = tuple(-1 if p is None else names.index(p) for _, p, _ in _CMU_JOINTS)
    offsets = np.array([o for _, _, o in _CMU_JOINTS], dtype=float)
    ends = np.full((len(names), 3), np.nan)
    for name, tip in _CMU_ENDS.items():
        ends[names.index(name)] = tip
    return Skeleton(names, parents, offsets, ends)


def _cmu_motion(changes: dict[str, np.ndarray] | None = None, frames: int = 1) -> Motion:
    skeleton = _cmu_skeleton()
    local = np.tile(np.eye(3), (frames, skeleton.joint_count, 1, 1))
    for name, rotation in (changes or {}).items():
        local[:, skeleton.index(name)] = rotation
    roots = np.tile([0.3, 0.95, -1.0], (frames, 1))
    return Motion(skeleton, 120.0, roots, local)


def _winding_numbers(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Generalised winding number of each point (≈1 inside a closed surface, ≈0 outside)."""
    out = []
    for p in points:
        a, b, c = (vertices[faces[:, k]].astype(np.float64) - p for k in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
        det = np.einsum("ij,ij->i", a, np.cross(b, c))
        div = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", a, c) * lb \
            + np.einsum("ij,ij->i", b, c) * la
        out.append(np.sum(2 * np.arctan2(det, div)) / (4 * math.pi))
    return np.array(out)


def test_retargeting_puts_the_body_in_the_motions_pose(body):
    motion = _cmu_motion()  # T pose: arms horizontal along ±X
    posed = body.pose(motion, 0)
    heads, _ = body.posed_bones(motion, 0)
    for side, sign in (("Left", 1), ("Right", -1)):
        arm = heads[body.bone(f"{side}Arm")]
        hand = heads[body.bone(f"{side}Hand")]
        direction = (hand - arm) / np.linalg.norm(hand - arm)
        assert direction @ [sign, 0, 0] > 0.999  # the arm points sideways like the motion's
        # the body keeps its own bone lengths
        rest = body.joint_heads_m
        assert np.linalg.norm(hand - arm) == pytest.approx(
            np.linalg.norm(rest[body.bone(f"{side}Hand")] - rest[body.bone(f"{side}ForeArm")])
            + np.linalg.norm(rest[body.bone(f"{side}ForeArm")] - rest[body.bone(f"{side}Arm")]), rel=1e-6)
    left_hand = posed[body.part_labels == PART_INDEX["left_hand"]]
    assert left_hand[:, 0].min() > 0.6 and abs(np.median(left_hand[:, 1]) - heads[body.bone("LeftArm"), 1]) < 0.08
    # the root follows the motion's root (scaled about frame 0: here the same point)
    assert np.allclose(heads[0], [0.3, 0.95 * body._retarget(motion.skeleton).root_scale, -1.0])


def test_bending_the_left_elbow_moves_only_the_left_forearm(body):
    straight = _cmu_motion()
    # a 90° elbow bend: the forearm (along +X) turns forward to +Z, about -Y
    bent = _cmu_motion({"LeftForeArm": rotation_y(-math.pi / 2)})
    a, b = body.pose(straight, 0), body.pose(bent, 0)
    moved = np.linalg.norm(b - a, axis=1)
    labels = body.part_labels
    for part in ("left_forearm", "left_wrist", "left_hand"):
        assert np.median(moved[labels == PART_INDEX[part]]) > 0.1, part
    right = body.rest_vertices_m[:, 0] < -0.02
    # (one right-hand vertex carries a 0.0006 weight on LeftHandFinger1 in MakeHuman's file)
    assert moved[right].max() < 1e-3 and np.percentile(moved[right], 99.9) < 1e-6
    trunk = np.isin(labels, [PART_INDEX[p] for p in ("torso_lower_left", "left_thigh", "head_upper_left")])
    assert moved[trunk].max() < 1e-5
    # the hand went forward (+Z): the elbow at 90°
    elbow = body.tracker_joints(bent, 0)[JOINTS.index("left_elbow")]
    hand = body.tracker_joints(bent, 0)[JOINTS.index("left_hand")]
    upper = elbow - body.tracker_joints(bent, 0)[JOINTS.index("left_shoulder")]
    fore = hand - elbow
    assert abs(upper @ fore) / np.linalg.norm(upper) / np.linalg.norm(fore) < 1e-6
    assert fore[2] > 0.2


def _check_joints_inside(body, motion, frame, **keywords):
    posed = body.pose(motion, frame, **keywords)
    joints = body.tracker_joints(motion, frame, **keywords)
    assert joints.shape == (15, 3)
    low, high = posed.min(axis=0) - 0.03, posed.max(axis=0) + 0.03
    assert np.all(joints >= low) and np.all(joints <= high)
    for k, joint in enumerate(JOINTS):  # near the parts that vote for it
        ids = [PART_INDEX[p] for p in JOINT_PARTS[joint]]
        pts = posed[np.isin(body.part_labels, ids)]
        gap = np.maximum(pts.min(axis=0) - joints[k], 0) + np.maximum(joints[k] - pts.max(axis=0), 0)
        assert np.linalg.norm(gap) < 0.05, joint
    winding = _winding_numbers(joints, posed, body.faces)
    assert np.all(winding > 0.5), dict(zip(JOINTS, np.round(winding, 2)))


def test_tracker_joints_lie_inside_the_posed_body(body):
    _check_joints_inside(body, _cmu_motion(), 0)
    twist = {"LeftForeArm": rotation_y(-math.pi / 2), "RightArm": rotation_z(-0.9),
             "LeftUpLeg": rotation_x(-0.8), "LeftLeg": rotation_x(1.0), "Spine": rotation_x(0.3),
             "Hips": rotation_y(2.0)}
    _check_joints_inside(body, _cmu_motion(twist), 0)
    _check_joints_inside(body, _rest_motion(body), 0)


def test_pose_is_fast(body):
    motion = _cmu_motion({"LeftForeArm": rotation_y(-1.0)}, frames=50)
    body.pose(motion, 0)  # warm up (retargeting is prepared once per skeleton)
    times = []
    for frame in range(50):
        start = time.perf_counter()
        body.pose(motion, frame)
        times.append(time.perf_counter() - start)
    assert np.median(times) < 0.1  # loose: the measured time is in docs/body.md


def test_bad_pose_arguments(body):
    motion = _cmu_motion()
    with pytest.raises(IndexError, match="frame"):
        body.pose(motion, 1)
    with pytest.raises(ValueError, match="motion"):
        body.pose("not a motion", 0)


# ------------------------------------------------------------------------- a real clip


def _load_real_clip(name: str):
    try:
        from mutualmocap.synth.bvh import load_bvh
    except ImportError:
        pytest.skip("mutualmocap.synth.bvh.load_bvh is not available")
    path = MOCAP / f"{name}.bvh"
    if not path.is_file():
        pytest.skip(f"CMU clip not found at {path} (shared data folder absent)")
    return load_bvh(path)


@pytest.mark.parametrize("clip", ["02_03", "16_23"])
def test_a_real_cmu_clip_poses_the_body(body, clip):
    motion = _load_real_clip(clip)
    frames = sorted({0, motion.frame_count // 3, motion.frame_count - 1})
    for frame in frames:
        posed = body.pose(motion, frame)
        assert np.all(np.isfinite(posed))
        assert -0.1 < posed[:, 1].min() < 0.2  # feet near the floor (within a few cm at rest)
        assert 1.4 < np.ptp(posed[:, 1]) < 1.9
        _check_joints_inside(body, motion, frame)
    # floor_m puts the lowest vertex of frame 0 on the floor exactly
    assert body.pose(motion, 0, floor_m=0.0)[:, 1].min() == pytest.approx(0.0, abs=1e-5)


@needs_assets
def test_skirt_is_added_skinned_and_labelled():
    plain = load_makehuman(ASSETS)
    skirted = load_makehuman(ASSETS, shape=BodyShape(skirt=True))
    assert skirted.vertex_count > plain.vertex_count and len(skirted.faces) > len(plain.faces)
    assert (skirted.part_labels > 0).all()
    extra = skirted.vertex_count - plain.vertex_count
    assert extra > 500  # MakeHuman's skirt helper
    rest = skirted.rest_vertices_m
    assert abs(skirted.height_m - plain.height_m) < 0.01  # the skirt stays between head and soles
    rig = skirted.rest_skeleton()
    motion = Motion(rig, 30.0, rig.offsets_m[:1], np.tile(np.eye(3), (1, rig.joint_count, 1, 1)))
    np.testing.assert_allclose(skirted.pose(motion, 0), rest, atol=1e-5)
