"""A first experiment with the body-part forest (issue 4, not the shipped model).

Renders people (MakeHuman bodies when --body-assets is given, else capsule bodies) in random
poses within joint limits and in conversation, seen by a level Xtion-like camera at 1.5–3.5 m
with the structured-light sensor model; trains a small forest on the part labels and reports
per-pixel accuracy on images rendered with another seed.

    python scripts/forest_experiment.py [--body-assets DIR] [--train 120] [--test 30] [--trees 2]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

import mutualmocap as mm
from mutualmocap import _core
from mutualmocap.parts import PARTS
from mutualmocap.synth.capsule_body import CapsuleBody
from mutualmocap.synth.mesh_renderer import MeshRenderer
from mutualmocap.synth.procedural import conversation_motion, random_poses
from mutualmocap.synth.sensor_noise import sensor_model


def images(count: int, seed: int, body_assets: Path | None):
    """(depth with sensor noise, ideal labels where the person is) for ``count`` frames."""
    rng = np.random.default_rng(seed)
    K = mm.sensor_profile("xtion-pro-live").intrinsics
    model = sensor_model("xtion-pro-live")
    poses = random_poses(count, seed=seed)
    talk = conversation_motion(max(2.0, count / 30.0), frame_rate_hz=30.0, seed=seed)
    if body_assets is not None:
        from mutualmocap.synth.makehuman import load_makehuman

        body_for = {id(m): load_makehuman(body_assets) for m in (poses, talk)}
    else:
        body_for = {id(m): CapsuleBody(m.skeleton) for m in (poses, talk)}
    renderer = MeshRenderer(K)
    out = []
    for k in range(count):
        motion = poses if k % 2 == 0 else talk
        frame = k % motion.frame_count
        body = body_for[id(motion)]
        vertices = body.pose(motion, frame)
        centre = vertices.mean(axis=0)
        heading = rng.uniform(0, 2 * math.pi)
        turn = mm.rotation_y(heading)
        distance = rng.uniform(1.5, 3.5)
        placed = (vertices - [centre[0], 0.0, centre[2]]) @ turn.T + [0.0, 0.0, distance]
        height = rng.uniform(1.2, 1.8)
        pitch = math.atan2(height - 0.9, distance)  # look at the body's middle, level otherwise
        camera_from_world = mm.invert_rigid(mm.camera_pose((0.0, height, 0.0), pitch_rad=pitch))
        renderer.clear()
        renderer.draw(placed.astype(np.float32), body.faces, labels=body.part_labels,
                      camera_from_mesh=camera_from_world, object_id=1, cull_back_faces=True)
        image = renderer.read()
        depth = model.apply(image.depth_m, K, rng)
        labels = np.where((image.object_ids == 1) & (depth > 0), image.labels, 0).astype(np.uint8)
        out.append((np.where(labels > 0, depth, 0.0).astype(np.float32), labels))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--body-assets", type=Path)
    parser.add_argument("--train", type=int, default=120)
    parser.add_argument("--test", type=int, default=30)
    parser.add_argument("--trees", type=int, default=2)
    parser.add_argument("--depth", type=int, default=16)
    parser.add_argument("--pixels", type=int, default=1000)
    args = parser.parse_args()
    start = time.perf_counter()
    train = images(args.train, 1, args.body_assets)
    test = images(args.test, 2, args.body_assets)
    made = time.perf_counter()
    forest = _core.BodyPartForest.train([d for d, _ in train], [l for _, l in train], len(PARTS), args.pixels,
                                        args.trees, args.depth, 100, 10, 20, 65.0, 7, 2)
    trained = time.perf_counter()
    correct = total = 0
    per_class_hits = np.zeros(len(PARTS))
    per_class_count = np.zeros(len(PARTS))
    for depth, labels in test:
        probabilities = np.zeros(depth.shape + (len(PARTS),), np.float32)
        forest.classify(depth, (labels > 0).astype(np.uint8), probabilities)
        predicted = probabilities.argmax(axis=2)
        body = labels > 0
        correct += int((predicted[body] == labels[body]).sum())
        total += int(body.sum())
        np.add.at(per_class_count, labels[body], 1)
        np.add.at(per_class_hits, labels[body][predicted[body] == labels[body]], 1)
    seen = per_class_count > 0
    print(json.dumps({
        "body": "makehuman" if args.body_assets else "capsule",
        "train_images": args.train, "test_images": args.test, "trees": args.trees, "depth": args.depth,
        "pixels_per_image": args.pixels, "nodes": forest.node_count,
        "pixel_accuracy": round(correct / max(total, 1), 3),
        "mean_per_class_accuracy": round(float((per_class_hits[seen] / per_class_count[seen]).mean()), 3),
        "render_s": round(made - start, 1), "train_s": round(trained - made, 1),
    }, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
