"""The body tracker's figures (issue 4): accuracy on held-out CMU clips, how it falls with
camera roll and pitch without correction, and its speed; JSON out.

Accuracy (mutualmocap.tracking.evaluation): test images of the clips never used in training
(mutualmocap.tracking.training.TEST_CLIPS) on MakeHuman bodies of other shapes than
training's, Xtion noise model at 320×240, people 1.5–3.5 m away:

- ``level``: a level camera 0.9–1.8 m high (the issue's targets);
- ``roll_deg`` / ``pitch_deg``: the camera rolled about its axis by exactly ±θ, or looking
  down at the body's middle at θ (from 1.5–3.5 m along the ray), uncorrected, for θ in 0, 10,
  30, 60, 90; for the shipped model and, with ``--augmented-model``, the model trained with
  full roll/pitch augmentation.

``level_by_facing``: the level figures split by the person's facing (0°: towards the camera).

Speed, one thread, whole sensor frames (floor and person) at 320×240: segmentation,
classification + joint proposals, the skeleton step, and all of ``BodyTracker.track``. No open
peer exists (NiTE is closed and gone); the issue's reference is the Kinect's ~200 frames/s on
its GPU (Shotton et al.).

    python benchmarks/bench_tracker.py [--data ../shared/data] [--images 500] [--curve-images 150]
        [--model MODEL] [--augmented-model MODEL] [--out bench.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import mutualmocap as mm  # noqa: E402
from machine import cpu_model  # noqa: E402  (benchmarks/machine.py)
from mutualmocap.tracking import BodyTracker, PersonSegmenter  # noqa: E402
from mutualmocap.tracking.evaluation import evaluate  # noqa: E402
from mutualmocap.tracking.labelled_images import CameraRange  # noqa: E402
from mutualmocap.tracking.training import held_out_images  # noqa: E402

ANGLES = (0, 10, 30, 60, 90)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "data")
    parser.add_argument("--images", type=int, default=500)
    parser.add_argument("--curve-images", type=int, default=150)
    parser.add_argument("--model", type=Path, help="tracker model (default: the shipped one)")
    parser.add_argument("--augmented-model", type=Path, help="the roll/pitch-augmented model, for the curve")
    parser.add_argument("--speed-frames", type=int, default=300)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    mocap = [args.data / "mocap" / "cmu", args.data / "mocap" / "cmu131"]
    assets = args.data / "bodymodel" / "makehuman"
    if not assets.is_dir() or not all(m.is_dir() for m in mocap):
        print(f"bench_tracker: needs the MakeHuman assets and CMU clips under {args.data}", file=sys.stderr)
        return 2
    K = mm.sensor_profile("xtion-pro-live").intrinsics
    models = {"shipped": BodyTracker(args.model, smoothing=False)}
    if args.augmented_model is not None:
        models["augmented"] = BodyTracker(args.augmented_model, smoothing=False)
    result: dict = {"sensor": "xtion-pro-live", "intrinsics": K.as_tuple(), "model": models["shipped"].model.training}

    level = held_out_images(args.images, mocap_dirs=mocap, body_assets=assets, keep_full=True)
    result["level"] = {name: evaluate(t, level, K) for name, t in models.items()}
    result["level_by_facing"] = by_facing(models["shipped"], level, K)
    curve: dict = {}
    for axis in ("roll_deg", "pitch_deg"):
        for angle in ANGLES:
            cameras = (CameraRange(pitch_deg=0.0, roll_deg=float(angle), exact=True) if axis == "roll_deg"
                       else CameraRange(pitch_deg=float(angle), roll_deg=0.0, exact=True, aim=True))
            images = held_out_images(args.curve_images, mocap_dirs=mocap, body_assets=assets, seed=100 + angle,
                                 cameras=cameras)
            for name, tracker in models.items():
                m = evaluate(tracker, images, K)
                curve.setdefault(name, {}).setdefault(axis, {})[angle] = {
                    k: m[k] for k in ("mean_per_class_accuracy", "joint_map", "mean_error_mm")}
            print(f"{axis} {angle}: " + json.dumps({n: curve[n][axis][angle] for n in curve}), file=sys.stderr)
    result["uncorrected_rotation"] = curve
    result["speed"] = speed(level, K, args.speed_frames, args.model)
    text = json.dumps(result, indent=2)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")
    return 0


def by_facing(tracker, images, K) -> dict:
    """The level figures split by how far the person faces away from the camera: the angle
    between the camera's x axis and the line from the right to the left shoulder, seen from
    above (0°: facing the camera, 180°: the back to it)."""
    left, right = mm.JOINT_NAMES.index("left_shoulder"), mm.JOINT_NAMES.index("right_shoulder")
    angles = []
    for image in images:
        d = image.joints[left] - image.joints[right]
        angles.append(abs(float(np.degrees(np.arctan2(d[2], d[0])))))
    out = {}
    for low, high in ((0, 45), (45, 90), (90, 135), (135, 180)):
        chosen = [im for im, a in zip(images, angles) if low <= a < high or (high == 180 and a == 180)]
        if chosen:
            m = evaluate(tracker, chosen, K)
            out[f"{low}-{high}"] = {k: m[k] for k in ("images", "mean_per_class_accuracy", "joint_map",
                                                       "mean_error_mm")}
    return out


def speed(images, K, frames: int, model, passes: int = 7) -> dict:
    """Milliseconds per frame of each stage, one thread.

    Each pass times segmentation, then segmentation + classification + joints
    (``propose``), then all of ``track`` over the same frames, one after the other. A stage is
    the median over passes of the difference between neighbouring timings within a pass: the
    machine's speed drifts between passes, and differences of medians taken minutes apart
    came out negative."""
    frames_full = [im.full_depth_m for im in images[:frames]]
    tracker = BodyTracker(model)
    segmenter = PersonSegmenter(K)
    clock = [0]

    def track(depth):
        clock[0] += 16_666_667
        tracker.track(depth, K, clock[0])

    def ms_per_frame(run) -> float:
        start = time.perf_counter()
        for depth in frames_full:
            run(depth)
        return (time.perf_counter() - start) / len(frames_full) * 1e3

    stages = (segmenter.segment, lambda d: tracker.propose(d, K), track)
    for run in stages:  # warm-up
        ms_per_frame(run)
    timings = np.array([[ms_per_frame(run) for run in stages] for _ in range(passes)])
    segmentation = float(np.median(timings[:, 0]))
    whole = float(np.median(timings[:, 2]))
    people = float(np.mean([len(tracker.propose(d, K)[1]) for d in frames_full]))
    return {
        "cpu_model": cpu_model(),
        "frames": len(frames_full), "people_per_frame": round(people, 2), "threads": 1,
        "segmentation_ms": round(segmentation, 3),
        "classification_and_joints_ms": round(float(np.median(timings[:, 1] - timings[:, 0])), 3),
        "skeleton_ms": round(float(np.median(timings[:, 2] - timings[:, 1])), 3),
        "track_ms": round(whole, 3), "track_fps": round(1e3 / whole, 1),
        "reference": "Kinect (Shotton et al. 2011): about 200 frames/s on the Xbox 360 GPU",
    }


if __name__ == "__main__":
    raise SystemExit(main())
