"""The shipped tracker model on a rendered sequence of a held-out CMU clip (needs
../shared/data: the MakeHuman assets and the clip; skipped without them).

The issue's targets (mean per-class accuracy ≥ 0.65, joint mAP ≥ 0.75, mean error ≤ 70 mm)
are measured by benchmarks/bench_tracker.py; the bounds here are what the shipped model
reaches (docs/model-card.md) with a margin, so that a regression fails."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import mutualmocap as mm
from mutualmocap.skeleton import JOINTS

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
ASSETS = DATA / "bodymodel" / "makehuman"
CLIP = DATA / "mocap" / "cmu" / "16_27.bvh"  # held out of training (training.TEST_CLIPS)
SECOND_CLIP = DATA / "mocap" / "cmu131" / "131_03.bvh"  # held out too

pytestmark = pytest.mark.skipif(not (ASSETS.is_dir() and CLIP.is_file() and SECOND_CLIP.is_file()),
                                reason=f"MakeHuman assets or CMU clip not found under {DATA} (shared data absent)")


def rendered_sequence(frames: int = 45, people=((CLIP, 0.0, 0.8, 1.78),)):
    """Frames of people walking in place, facing a level camera 1.3 m high, 2.6 m away; each
    person (clip, x in metres, MakeHuman gender, height). Yields (K, depth, joints (people, 15,
    3), visible (people, 15), timestamp)."""
    from mutualmocap.synth.bvh import load_bvh
    from mutualmocap.synth.makehuman import BodyShape, load_makehuman
    from mutualmocap.synth.mesh_renderer import MeshRenderer
    from mutualmocap.synth.scenarios import _in_place
    from mutualmocap.synth.sensor_noise import sensor_model
    from mutualmocap.tracking.labelled_images import _floor_mesh, joint_visibility

    K = mm.sensor_profile("xtion-pro-live").intrinsics
    cast = []
    for path, x, gender, height in people:
        clip = _in_place(load_bvh(path, skip_reference_frame=True).resample(30.0), frames, math.pi, (x, 0.0, 0.0))
        cast.append((clip, load_makehuman(ASSETS, shape=BodyShape(gender=gender, height_m=height, clothing_m=0.008))))
    # a level camera 1.3 m high, 2.6 m in front of the people (who face -Z, towards it)
    camera_from_world = mm.invert_rigid(mm.camera_pose((0.0, 1.3, -2.6)))
    renderer = MeshRenderer(K)
    noise = sensor_model("xtion-pro-live")
    floor_vertices, floor_faces = _floor_mesh()
    rng = np.random.default_rng(4)
    for frame in range(frames):
        renderer.clear()
        renderer.draw(floor_vertices, floor_faces, camera_from_mesh=camera_from_world, object_id=2)
        for k, (clip, body) in enumerate(cast):
            renderer.draw(body.pose(clip, frame), body.faces, labels=body.part_labels,
                          camera_from_mesh=camera_from_world, object_id=3 + k, cull_back_faces=True)
        image = renderer.read()
        depth = noise.apply(image.depth_m, K, rng)
        joints, visible = [], []
        for k, (clip, body) in enumerate(cast):
            truth = mm.transform_points(camera_from_world, body.tracker_joints(clip, frame))
            labels = np.where((image.object_ids == 3 + k) & (depth > 0), image.labels, 0)
            joints.append(truth)
            visible.append(joint_visibility(truth, K, labels)[0])
        yield K, depth, np.array(joints), np.array(visible), int(frame * 1e9 / 30)


def test_tracking_a_held_out_clip():
    tracker = mm.BodyTracker()
    errors, ids = [], set()
    for K, depth, truth, visible, t in rendered_sequence():
        people = tracker.track(depth, K, t)
        assert len(people) == 1
        person = people[0]
        ids.add(person.track_id)
        assert np.isfinite(person.joints).all()
        errors.append(np.linalg.norm(person.joints - truth[0], axis=1)[visible[0]])
    errors = np.concatenate(errors)
    assert ids == {1}  # one track all along
    assert errors.mean() < 0.11, f"mean error of visible joints {errors.mean() * 1e3:.0f} mm"
    assert np.median(errors) < 0.07  # the shipped model: 75 mm mean, 47 mm median


def test_tracking_two_people_side_by_side():
    # two held-out clips on two bodies, 1.4 m apart: each keeps its own track id, and each
    # track's joints follow its own person (the shipped model: 59 mm and 31 mm mean error)
    tracker = mm.BodyTracker()
    errors = {0: [], 1: []}
    owner: dict[int, int] = {}
    cast = ((CLIP, -0.7, 0.8, 1.78), (SECOND_CLIP, 0.7, 0.2, 1.62))
    for K, depth, truth, visible, t in rendered_sequence(30, cast):
        people = tracker.track(depth, K, t)
        assert len(people) == 2
        for person in people:
            # the person whose torso is nearest the track's torso
            k = int(np.argmin(np.linalg.norm(truth[:, JOINTS.index("torso")]
                                             - person.joints[JOINTS.index("torso")], axis=1)))
            assert owner.setdefault(person.track_id, k) == k, "a track changed person"
            errors[k].append(np.linalg.norm(person.joints - truth[k], axis=1)[visible[k]])
    assert sorted(owner.values()) == [0, 1] and len(owner) == 2
    for k, e in errors.items():
        e = np.concatenate(e)
        assert e.mean() < 0.09, f"person {k}: mean error of visible joints {e.mean() * 1e3:.0f} mm"
