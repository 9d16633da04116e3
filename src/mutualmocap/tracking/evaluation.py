"""Accuracy of a tracker model on labelled images (the figures of issue 4 and the model card).

- Per-pixel: the forest's most probable part against the true part on every person pixel;
  ``pixel_accuracy`` over all pixels, ``mean_per_class_accuracy`` the mean over the parts that
  occur of each part's share classified right (Shotton et al.'s measure).
- Joints, as Shotton et al.: one proposal per joint and image with its confidence; a proposal
  is a true positive when the joint is visible and within ``distance_m`` (0.1 m) of it, a false
  positive otherwise (a proposal for an invisible joint included); average precision per joint
  over the confidence ranking, ``joint_map`` its mean over the joints.
- ``mean_error_mm``: the mean 3-D distance of the proposal to the visible joints.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..parts import PARTS
from ..skeleton import JOINTS
from .labelled_images import LabelledImage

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
    classes = len(PARTS)
    hits = np.zeros(classes)
    counts = np.zeros(classes)
    probabilities = np.zeros(intrinsics.shape + (classes,), np.float32)
    confidence = [[] for _ in JOINTS]
    correct = [[] for _ in JOINTS]
    positives = np.zeros(len(JOINTS), int)
    errors = [[] for _ in JOINTS]
    for image in images:
        body = image.labels > 0
        forest.classify(image.depth_m, (image.depth_m > 0).astype(np.uint8), probabilities)
        predicted = probabilities.argmax(axis=2)[body]
        truth = image.labels[body]
        np.add.at(counts, truth, 1)
        np.add.at(hits, truth[predicted == truth], 1)
        _, found = tracker.propose(image.depth_m, intrinsics)
        positives += image.visible
        if not found:
            continue
        # the person: the segment holding most of the labelled pixels (normally the only one)
        _, joints, joint_confidence = max(found, key=lambda f: f[0].pixels)
        for j in range(len(JOINTS)):
            if not np.isfinite(joints[j]).all():
                continue
            distance = float(np.linalg.norm(joints[j] - image.joints[j]))
            confidence[j].append(joint_confidence[j])
            correct[j].append(bool(image.visible[j]) and distance <= distance_m)
            if image.visible[j]:
                errors[j].append(distance)
    seen = counts > 0
    per_joint_ap = [average_precision(np.array(confidence[j]), np.array(correct[j], bool), int(positives[j]))
                    for j in range(len(JOINTS))]
    all_errors = np.concatenate([np.array(e) for e in errors if e]) if any(errors) else np.array([np.nan])
    return {
        "images": len(images),
        "pixel_accuracy": round(float(hits.sum() / max(counts.sum(), 1)), 4),
        "mean_per_class_accuracy": round(float((hits[seen] / counts[seen]).mean()), 4),
        "joint_map": round(float(np.mean(per_joint_ap)), 4),
        "mean_error_mm": round(float(np.mean(all_errors)) * 1e3, 1),
        "per_joint_ap": {name: round(ap, 3) for name, ap in zip(JOINTS, per_joint_ap)},
        "per_joint_error_mm": {name: round(float(np.mean(e)) * 1e3, 1) if e else None
                               for name, e in zip(JOINTS, errors)},
    }
