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

pytestmark = pytest.mark.skipif(not (ASSETS.is_dir() and CLIP.is_file()),
                                reason=f"MakeHuman assets or CMU clip not found under {DATA} (shared data absent)")


def rendered_sequence(frames: int = 45):
    from mutualmocap.synth.bvh import load_bvh
    from mutualmocap.synth.makehuman import BodyShape, load_makehuman
    from mutualmocap.synth.mesh_renderer import MeshRenderer
    from mutualmocap.synth.scenarios import _in_place
    from mutualmocap.synth.sensor_noise import sensor_model
    from mutualmocap.tracking.labelled_images import _floor_mesh, _visible

    K = mm.sensor_profile("xtion-pro-live").intrinsics
    clip = _in_place(load_bvh(CLIP, skip_reference_frame=True).resample(30.0), frames, math.pi, (0.0, 0.0, 0.0))
    body = load_makehuman(ASSETS, shape=BodyShape(gender=0.8, height_m=1.78, clothing_m=0.008))
    # a level camera 1.3 m high, 2.6 m in front of the person (who faces -Z, towards it)
    camera_from_world = mm.invert_rigid(mm.camera_pose((0.0, 1.3, -2.6)))
    renderer = MeshRenderer(K)
    noise = sensor_model("xtion-pro-live")
    floor_vertices, floor_faces = _floor_mesh()
    rng = np.random.default_rng(4)
    for frame in range(frames):
        renderer.clear()
        renderer.draw(floor_vertices, floor_faces, camera_from_mesh=camera_from_world, object_id=2)
        renderer.draw(body.pose(clip, frame), body.faces, labels=body.part_labels,
                      camera_from_mesh=camera_from_world, object_id=1, cull_back_faces=True)
        image = renderer.read()
        depth = noise.apply(image.depth_m, K, rng)
        joints = mm.transform_points(camera_from_world, body.tracker_joints(clip, frame))
        labels = np.where((image.object_ids == 1) & (depth > 0), image.labels, 0)
        yield K, depth, joints, _visible(joints, K, labels), int(frame * 1e9 / 30)


def test_tracking_a_held_out_clip():
    tracker = mm.BodyTracker()
    errors, ids = [], set()
    for K, depth, truth, visible, t in rendered_sequence():
        people = tracker.track(depth, K, t)
        assert len(people) == 1
        person = people[0]
        ids.add(person.track_id)
        assert np.isfinite(person.joints).all()
        errors.append(np.linalg.norm(person.joints - truth, axis=1)[visible])
    errors = np.concatenate(errors)
    assert ids == {1}  # one track all along
    assert errors.mean() < 0.14, f"mean error of visible joints {errors.mean() * 1e3:.0f} mm"
    assert np.median(errors) < 0.09  # the shipped model: 94 mm mean, 57 mm median
