"""Accuracy of a tracker model on labelled images (the figures of issue 4 and the model card).

- Per-pixel: the tracker's most probable part (the forest's probabilities smoothed over
  neighbours, on the pixels the tracker classifies: every second one in x and y) against the
  true part; ``pixel_accuracy`` over all those pixels, ``mean_per_class_accuracy`` the mean over
  the parts that occur of each part's share classified right (Shotton et al.'s measure).
  ``forest_only``: the same two for the forest alone on every person pixel, unsmoothed.
- Joints, as Shotton et al.: one proposal per joint and image with its confidence; a proposal
  is a true positive when the joint is visible (its own surface is seen:
  :func:`~.labelled_images.joint_visibility`) and within ``distance_m`` (0.1 m) of it, and a
  false positive otherwise (a proposal for a joint out of the image included). A joint hidden
  behind the body counts neither way: the method sees surfaces only, and Shotton et al. score
  the visible joints. Average precision per joint over the confidence ranking, ``joint_map``
  its mean over the joints.
- ``mean_error_mm``: the mean 3-D distance of the proposal to the visible joints.
- ``on_body``: the joint figures with the looser visibility this project used before
  (docs/model-card.md): visible whenever the joint projects onto the person's pixels, so a hand
  behind the back counts as visible and the proposal's distance to it as error.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..parts import PARTS
from ..skeleton import JOINTS
from .labelled_images import LabelledImage, joint_visibility

__all__ = ["average_precision", "evaluate"]


def average_precision(confidence: np.ndarray, correct: np.ndarray, positives: int) -> float:
    """Area under the precision-recall curve of predictions ranked by confidence (precision
    made monotone from the right, as PASCAL VOC); 0 when there are no positives."""
    if positives <= 0:
        return 0.0
    order = np.argsort(-confidence, kind="stable")
    hits = correct[order].astype(np.float64)
    tp = np.cumsum(hits)
    precision = tp / np.arange(1, len(hits) + 1)
    recall = tp / positives
    precision = np.maximum.accumulate(precision[::-1])[::-1]
    previous = np.concatenate([[0.0], recall[:-1]])
    return float(np.sum((recall - previous) * precision))


def evaluate(tracker, images: Sequence[LabelledImage], intrinsics, *, distance_m: float = 0.1) -> dict:
    """The figures above for ``tracker`` (a :class:`~.body_tracker.BodyTracker`) on ``images``."""
    forest = tracker.model.forest
    probabilities = np.zeros(intrinsics.shape + (len(PARTS),), np.float32)
    parts = np.empty(intrinsics.shape, np.uint8)
    pixels = {rule: _PixelScores() for rule in ("tracker", "forest_only")}
    scored = {rule: _JointScores() for rule in ("seen", "on_body")}
    for image in images:
        body = image.labels > 0
        forest.classify(image.depth_m, (image.depth_m > 0).astype(np.uint8), probabilities)
        pixels["forest_only"].add(probabilities.argmax(axis=2)[body], image.labels[body])
        parts.fill(_UNCLASSIFIED)
        _, found = tracker.propose(image.depth_m, intrinsics, parts)
        classified = body & (parts != _UNCLASSIFIED)
        pixels["tracker"].add(parts[classified], image.labels[classified])
        seen, on_body = joint_visibility(image.joints, intrinsics, image.labels)
        # the person: the segment holding most of the labelled pixels (normally the only one)
        joints, joint_confidence = (max(found, key=lambda f: f[0].pixels)[1:] if found else (None, None))
        scored["seen"].add(joints, joint_confidence, image.joints, seen, ~seen & on_body, distance_m)
        scored["on_body"].add(joints, joint_confidence, image.joints, on_body, np.zeros_like(on_body), distance_m)
    main, loose = scored["seen"].figures(), scored["on_body"].figures()
    return {
        "images": len(images),
        **pixels["tracker"].figures(),
        **main,
        "forest_only": pixels["forest_only"].figures(),
        "on_body": {key: loose[key] for key in ("joint_map", "mean_error_mm")},
    }


_UNCLASSIFIED = 255  # a part image's value where the tracker classified nothing


class _PixelScores:
    """Per part: pixels of it, and those classified as it."""

    def __init__(self) -> None:
        self.hits = np.zeros(len(PARTS))
        self.counts = np.zeros(len(PARTS))

    def add(self, predicted: np.ndarray, truth: np.ndarray) -> None:
        np.add.at(self.counts, truth, 1)
        np.add.at(self.hits, truth[predicted == truth], 1)

    def figures(self) -> dict:
        seen = self.counts > 0
        return {"pixel_accuracy": round(float(self.hits.sum() / max(self.counts.sum(), 1)), 4),
                "mean_per_class_accuracy": round(float((self.hits[seen] / self.counts[seen]).mean()), 4)}


class _JointScores:
    """Per joint: the proposals' confidences and whether each is right, the positives, and the
    errors to visible joints."""

    def __init__(self) -> None:
        self.confidence: list[list[float]] = [[] for _ in JOINTS]
        self.correct: list[list[bool]] = [[] for _ in JOINTS]
        self.positives = np.zeros(len(JOINTS), int)
        self.errors: list[list[float]] = [[] for _ in JOINTS]

    def add(self, joints, confidence, truth, visible, ignored, distance_m: float) -> None:
        """One image: proposals ``joints`` (None when nobody was found), the true joints, which
        are visible, and which count neither way."""
        self.positives += visible
        if joints is None:
            return
        for j in range(len(JOINTS)):
            if ignored[j] or not np.isfinite(joints[j]).all():
                continue
            distance = float(np.linalg.norm(joints[j] - truth[j]))
            self.confidence[j].append(float(confidence[j]))
            self.correct[j].append(bool(visible[j]) and distance <= distance_m)
            if visible[j]:
                self.errors[j].append(distance)

    def figures(self) -> dict:
        per_joint_ap = [average_precision(np.array(self.confidence[j]), np.array(self.correct[j], bool),
                                          int(self.positives[j])) for j in range(len(JOINTS))]
        errors = [np.array(e) for e in self.errors if e]
        all_errors = np.concatenate(errors) if errors else np.array([np.nan])
        return {
            "joint_map": round(float(np.mean(per_joint_ap)), 4),
            "mean_error_mm": round(float(np.mean(all_errors)) * 1e3, 1),
            "per_joint_ap": {name: round(ap, 3) for name, ap in zip(JOINTS, per_joint_ap)},
            "per_joint_error_mm": {name: round(float(np.mean(e)) * 1e3, 1) if e else None
                                   for name, e in zip(JOINTS, self.errors)},
        }
