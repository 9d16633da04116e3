"""Re-learns a tracker model's joint-proposal stage on its own forest: the last stage of
`mutualmocap train`, run again with the same seed, data and validation images, so the result
is what `mutualmocap train` with the same arguments would now write. For a change to the
proposal stage, without the 30-minute forest training. The forest is kept bit for bit.

    python scripts/relearn_proposals.py --model MODEL --out NEW \\
        --mocap ../shared/data/mocap/cmu --mocap ../shared/data/mocap/cmu131 \\
        --body-assets ../shared/data/bodymodel/makehuman
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from mutualmocap.tracking.labelled_images import CameraRange
from mutualmocap.tracking.model import TrackerModel
from mutualmocap.tracking.training import learn_proposal_for


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--mocap", type=Path, action="append", required=True)
    parser.add_argument("--body-assets", type=Path)
    args = parser.parse_args()
    model = TrackerModel.load(args.model)
    training = dict(model.training)
    if sorted(d.name for d in args.mocap) != sorted(training.get("mocap_dirs", [])):
        parser.error(f"--mocap: the model was trained on {training.get('mocap_dirs')}, got {[d.name for d in args.mocap]}")
    cameras = CameraRange(**training["cameras"]) if "cameras" in training else CameraRange()
    start = time.perf_counter()
    relearned = learn_proposal_for(model.forest, mocap_dirs=args.mocap, body_assets=args.body_assets,
                                   seed=int(training["seed"]), cameras=cameras, sensor=training.get("sensor", "xtion-pro-live"),
                                   validation_images=int(training.get("validation_images", 300)))
    relearned.training = {**training, "proposals_relearned_s": round(time.perf_counter() - start, 1)}
    relearned.save(args.out)
    print(f"wrote {args.out}: head push per unit of facing {relearned.head_facing_push_m} m; "
          f"push-back {relearned.push_back_m}; in {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
