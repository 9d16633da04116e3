"""What each source of pose variety adds (issue 4): small forests trained on the same number
of images from different mixes of sources, scored on the same held-out test images.

    python scripts/pose_variety_experiment.py [--data ../shared/data] [--images 1000] [--test 300]
        [--out docs/benchmarks/pose-variety.json]

Mixes, each adding to the one before, then procedural poses alone:

- ``clips``: frames of the training CMU clips only;
- ``+mirror``: half of the images mirrored (left and right swapped);
- ``+blends``: a quarter of the poses blends of two clip frames;
- ``+procedural``: 35 % random poses within the joint limits and conversation (the shipped recipe);
- ``procedural only``: no clips at all.

The forests are smaller than the shipped one (2 trees, depth 16, 50 offset pairs × 10
thresholds) so that the five fit in minutes; the figures compare mixes, they are not the
shipped model's.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import mutualmocap as mm
from mutualmocap import _core
from mutualmocap.parts import PARTS
from mutualmocap.tracking import BodyTracker, TrackerModel
from mutualmocap.tracking.evaluation import evaluate
from mutualmocap.tracking.labelled_images import PoseSource, load_clips, render_labelled_images
from mutualmocap.tracking.model import DEFAULT_PROPOSAL
from mutualmocap.tracking.training import TEST_CLIPS, held_out_images, learn_proposal, make_bodies

MIXES = {  # name: (use clips, mirror share, blend share, procedural share)
    "clips": (True, 0.0, 0.0, 0.0),
    "+mirror": (True, 0.5, 0.0, 0.0),
    "+blends": (True, 0.5, 0.25, 0.0),
    "+procedural": (True, 0.5, 0.25, 0.35),
    "procedural only": (False, 0.5, 0.0, 1.0),
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "data")
    parser.add_argument("--images", type=int, default=1000)
    parser.add_argument("--test", type=int, default=300)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    mocap = [args.data / "mocap" / "cmu", args.data / "mocap" / "cmu131"]
    assets = args.data / "bodymodel" / "makehuman"
    K = mm.sensor_profile("xtion-pro-live").intrinsics
    clips = list(load_clips(mocap, exclude=TEST_CLIPS).values())
    bodies = make_bodies(assets, 1)
    test = held_out_images(args.test, mocap_dirs=mocap, body_assets=assets)
    validation_seed = 99
    result = {"images": args.images, "test_images": args.test, "forest": "2 trees, depth 16, 50 x 10 candidates",
              "mixes": {}}
    for name, (use_clips, mirror, blend, procedural) in MIXES.items():
        start = time.perf_counter()
        poses = PoseSource(clips if use_clips else [], blend_share=blend, procedural_share=procedural, seed=1)
        images = render_labelled_images(args.images, seed=1, poses=poses, bodies=bodies, mirror_share=mirror)
        forest = _core.BodyPartForest.train([i.depth_m for i in images], [i.labels for i in images], len(PARTS),
                                            500, 2, 16, 50, 10, 40, 65.0, 1, args.threads)
        validation = render_labelled_images(150, seed=validation_seed, poses=poses, bodies=bodies,
                                            mirror_share=mirror)
        bandwidth, push_back, vertical = learn_proposal(forest, validation, K, dict(DEFAULT_PROPOSAL))
        model = TrackerModel(forest, push_back, bandwidth, vertical_offset_m=vertical)
        scores = evaluate(BodyTracker(model, smoothing=False), test, K)
        result["mixes"][name] = {k: scores[k] for k in ("pixel_accuracy", "mean_per_class_accuracy", "joint_map",
                                                        "mean_error_mm")}
        result["mixes"][name]["seconds"] = round(time.perf_counter() - start, 1)
        print(name, json.dumps(result["mixes"][name]), file=sys.stderr, flush=True)
    text = json.dumps(result, indent=2)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
