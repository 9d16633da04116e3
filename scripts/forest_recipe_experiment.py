"""What each choice of the forest's training recipe does (issue 4): small forests trained on the
same rendered images with one setting changed at a time, scored on the same held-out test images.

    python scripts/forest_recipe_experiment.py [--data ../shared/data] [--images 2000] [--test 300]
        [--out docs/benchmarks/forest-recipe.json]

Variants (name: pixels drawn, probe offset range, vertical offset learned):

- ``uniform, 65``: pixels uniform over the body, offsets to 65 pixel·m, no vertical offset
  (the first shipped model's recipe);
- ``+vertical offset``: the same forest, the joints' vertical offsets learned too;
- ``balanced, 65``: pixels evenly across each image's parts;
- ``balanced, 100``: and offsets to 100 pixel·m (the shipped recipe);
- ``uniform, 100`` and ``uniform, 130``: longer offsets without balancing;
- ``2x images, half the pixels``: twice the images at 250 pixels each (as many samples);
- ``balanced, 100, 2000 images`` and ``4000 images``: the shipped recipe on more images (the
  learning curve).

All use 1 000 of the images at 500 pixels each unless said, and forests smaller than the
shipped one (2 trees, depth 16, 50 offset pairs × 10 thresholds) so that the seven fit in
minutes; the figures compare recipes, they are not the shipped model's. About 15 minutes on 2
cores.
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
from mutualmocap.skeleton import JOINTS
from mutualmocap.tracking import BodyTracker, TrackerModel
from mutualmocap.tracking.evaluation import evaluate
from mutualmocap.tracking.labelled_images import PoseSource, load_clips, render_labelled_images
from mutualmocap.tracking.model import DEFAULT_PROPOSAL
from mutualmocap.tracking.training import TEST_CLIPS, held_out_images, learn_proposal, make_bodies

VARIANTS = {  # name: (images, pixels per image, balanced, offset range, vertical offset)
    "uniform, 65": (1000, 500, False, 65.0, False),
    "+vertical offset": (1000, 500, False, 65.0, True),
    "balanced, 65": (1000, 500, True, 65.0, True),
    "balanced, 100": (1000, 500, True, 100.0, True),
    "uniform, 100": (1000, 500, False, 100.0, True),
    "uniform, 130": (1000, 500, False, 130.0, True),
    "2x images, half the pixels": (2000, 250, False, 65.0, True),
    "balanced, 100, 2000 images": (2000, 500, True, 100.0, True),
    "balanced, 100, 4000 images": (4000, 500, True, 100.0, True),
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "data")
    parser.add_argument("--test", type=int, default=300)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    mocap = [args.data / "mocap" / "cmu", args.data / "mocap" / "cmu131"]
    assets = args.data / "bodymodel" / "makehuman"
    if not assets.is_dir() or not all(m.is_dir() for m in mocap):
        print(f"forest_recipe_experiment: needs the MakeHuman assets and CMU clips under {args.data}",
              file=sys.stderr)
        return 2
    K = mm.sensor_profile("xtion-pro-live").intrinsics
    clips = list(load_clips(mocap, exclude=TEST_CLIPS).values())
    bodies = make_bodies(assets, 1)
    poses = PoseSource(clips, seed=1)
    most = max(v[0] for v in VARIANTS.values())
    train = render_labelled_images(most, seed=1, poses=poses, bodies=bodies)
    validation = render_labelled_images(150, seed=99, poses=poses, bodies=bodies)
    test = held_out_images(args.test, mocap_dirs=mocap, body_assets=assets)
    result = {"test_images": args.test, "forest": "2 trees, depth 16, 50 x 10 candidates, min 40 samples",
              "variants": {}}
    forests = {}
    for name, (images, pixels, balanced, offset, vertical) in VARIANTS.items():
        start = time.perf_counter()
        key = (images, pixels, balanced, offset)
        if key not in forests:  # "+vertical offset" reuses the forest before it
            used = train[:images]
            forests[key] = _core.BodyPartForest.train([i.depth_m for i in used], [i.labels for i in used],
                                                      len(PARTS), pixels, 2, 16, 50, 10, 40, offset, 1,
                                                      args.threads, balanced)
        forest = forests[key]
        bandwidth, push_back, drop = learn_proposal(forest, validation, K, dict(DEFAULT_PROPOSAL))
        if not vertical:
            drop = [0.0] * len(JOINTS)
        model = TrackerModel(forest, push_back, bandwidth, vertical_offset_m=drop)
        scores = evaluate(BodyTracker(model, smoothing=False), test, K)
        result["variants"][name] = {
            "images": images, "pixels_per_image": pixels, "balanced": balanced, "max_offset_px_m": offset,
            "vertical_offset": vertical,
            **{k: scores[k] for k in ("pixel_accuracy", "mean_per_class_accuracy", "joint_map", "mean_error_mm")},
            "seconds": round(time.perf_counter() - start, 1)}
        print(name, json.dumps(result["variants"][name]), file=sys.stderr, flush=True)
    text = json.dumps(result, indent=2)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
