"""Draws the body tracker's pictures for docs/: predicted part labels beside the truth, and
skeletons drawn on depth, on test images of the held-out CMU clips (never seen in training).

    python scripts/tracker_pictures.py [--data ../shared/data] [--model MODEL] [--count 4]

Writes docs/images/tracker-labels.png (rows: depth, true parts, the tracker's parts) and
docs/images/tracker-skeletons.png (grey depth with the true skeleton in white and the tracked
one in green, a joint's dot bright when its confidence is high).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import mutualmocap as mm
from mutualmocap.io.images import colourise_depth, write_rgb_png
from mutualmocap.skeleton import JOINT_INDEX
from mutualmocap.tracking import BONES, BodyTracker
from mutualmocap.tracking.training import held_out_images

sys.path.insert(0, str(Path(__file__).resolve().parent))
from body_picture import label_colours  # noqa: E402


def draw_line(image: np.ndarray, a, b, colour) -> None:
    """A 2-px line from pixel a to pixel b (clipped to the image)."""
    steps = int(max(abs(b[0] - a[0]), abs(b[1] - a[1]))) + 1
    for t in np.linspace(0.0, 1.0, max(steps, 2)):
        x, y = np.rint(np.asarray(a) + t * (np.asarray(b) - np.asarray(a))).astype(int)
        image[max(y - 1, 0):y + 1, max(x - 1, 0):x + 1] = colour


def draw_skeleton(image: np.ndarray, joints: np.ndarray, K, colour, confidence=None) -> None:
    uv = K.project(joints)
    for a, b in BONES:
        draw_line(image, uv[JOINT_INDEX[a]], uv[JOINT_INDEX[b]], colour)
    for j, (x, y) in enumerate(np.rint(uv).astype(int)):
        c = np.array(colour) if confidence is None else np.array(colour) * (0.4 + 0.6 * confidence[j])
        image[max(y - 2, 0):y + 3, max(x - 2, 0):x + 3] = c.astype(np.uint8)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "data")
    parser.add_argument("--model", type=Path)
    parser.add_argument("--count", type=int, default=4)
    parser.add_argument("--out-dir", type=Path, default=Path("docs/images"))
    args = parser.parse_args()
    K = mm.sensor_profile("xtion-pro-live").intrinsics
    images = held_out_images(args.count, mocap_dirs=[args.data / "mocap" / "cmu", args.data / "mocap" / "cmu131"],
                         body_assets=args.data / "bodymodel" / "makehuman", seed=21, keep_full=True)
    tracker = BodyTracker(args.model, smoothing=False)
    colours = label_colours()
    parts = np.empty(K.shape, np.uint8)
    depth_row, truth_row, predicted_row, skeleton_row = [], [], [], []
    for image in images:
        # the tracker's own parts (smoothed probabilities, every second pixel in x and y), each
        # shown over its 2 x 2 block
        parts.fill(255)
        tracker.propose(image.depth_m, K, parts)
        block = np.repeat(np.repeat(parts[::2, ::2], 2, axis=0), 2, axis=1)[:K.height, :K.width]
        predicted = np.where((image.depth_m > 0) & (block != 255), block, 0)
        depth_row.append(colourise_depth(image.depth_m, 0.5, 4.0))
        truth_row.append(colours[image.labels])
        predicted_row.append(colours[predicted])
        # grey depth (near bright) so that the skeletons stand out
        near = np.clip(1.0 - (image.full_depth_m - 0.5) / 5.5, 0.0, 1.0) * (image.full_depth_m > 0)
        picture = np.repeat(np.round(40 + 150 * near)[..., None] * (image.full_depth_m[..., None] > 0), 3,
                            axis=2).astype(np.uint8)
        people = tracker.track(image.full_depth_m, K, 1)
        tracker.reset()
        draw_skeleton(picture, image.joints, K, (255, 255, 255))
        for person in people:
            draw_skeleton(picture, person.joints, K, (40, 255, 90), person.confidence)
        skeleton_row.append(picture)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    labels_path = args.out_dir / "tracker-labels.png"
    write_rgb_png(labels_path, np.concatenate([np.concatenate(r, axis=1)
                                               for r in (depth_row, truth_row, predicted_row)], axis=0))
    skeletons_path = args.out_dir / "tracker-skeletons.png"
    write_rgb_png(skeletons_path, np.concatenate(skeleton_row, axis=1))
    print(f"wrote {labels_path} and {skeletons_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
