"""The body tracker: people, their 15 joints and a track id per person, from level depth images.

:class:`Tracker` is the interface every backend implements (this forest is the built-in one;
an RGB or a vendor tracker can plug in later). :class:`BodyTracker` runs, per frame:

1. person segmentation (:class:`~.segmentation.PersonSegmenter`, C++);
2. per person, body-part classification and weighted mean shift per joint with a learned
   push-back (:cpp:class:`JointProposer`, C++) and a learned vertical offset;
3. the skeleton step (here): a track id per person kept across frames by the nearest
   centroid, bone lengths learned per track and joints that break them marked unsupported,
   unsupported joints held at their last estimate (or their parent joint), and a One Euro
   filter per track. Parameters and reasons: docs/body-tracker.md.

Joints are in the input image's camera frame (OpenCV axes, metres). Feed it Base images (the
corrector's output) so that the camera is level, as the forest was trained.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field

import numpy as np

from .. import _core
from ..camera import Intrinsics
from ..parts import PART_INDEX, PARTS
from ..skeleton import BONES, JOINT_INDEX, JOINTS
from .model import TrackerModel, shipped_model_path
from .one_euro import OneEuroFilter
from .segmentation import PersonSegment, PersonSegmenter, check_depth_image

__all__ = ["Tracker", "TrackedPerson", "BodyTracker", "BONES", "JOINT_NAMES", "JOINT_VOTES"]

JOINT_NAMES: tuple[str, ...] = JOINTS

# (parent, child) joint pairs of the tracker skeleton, from the torso outwards.
BONES: tuple[tuple[str, str], ...] = (
    ("torso", "neck"), ("neck", "head"),
    ("neck", "left_shoulder"), ("left_shoulder", "left_elbow"), ("left_elbow", "left_hand"),
    ("neck", "right_shoulder"), ("right_shoulder", "right_elbow"), ("right_elbow", "right_hand"),
    ("torso", "left_hip"), ("left_hip", "left_knee"), ("left_knee", "left_foot"),
    ("torso", "right_hip"), ("right_hip", "right_knee"), ("right_knee", "right_foot"),
)
# The parts whose pixels vote for each joint: the region around the joint itself (the wrist
# region for the hand joint at the wrist, the ankle region for the foot joint at the ankle), not
# the limb segments of parts.PART_TO_JOINT, whose centres lie 10-20 cm from the joint
# (docs/body-tracker.md, "Which parts vote").
JOINT_VOTES: dict[str, tuple[str, ...]] = {
    "head": ("head_upper_left", "head_upper_right", "head_lower_left", "head_lower_right"),
    "neck": ("neck",),
    "torso": ("torso_upper_left", "torso_upper_right", "torso_lower_left", "torso_lower_right"),
}
for _side in ("left", "right"):
    JOINT_VOTES.update({f"{_side}_shoulder": (f"{_side}_shoulder",), f"{_side}_elbow": (f"{_side}_elbow",),
                        f"{_side}_hand": (f"{_side}_wrist",), f"{_side}_hip": (f"{_side}_hip",),
                        f"{_side}_knee": (f"{_side}_knee",), f"{_side}_foot": (f"{_side}_ankle",)})
del _side
_VOTE_OF_PART = [-1] * len(PARTS)
for _joint, _parts in JOINT_VOTES.items():
    for _part in _parts:
        _VOTE_OF_PART[PART_INDEX[_part]] = JOINT_INDEX[_joint]
del _joint, _parts, _part

_BONE_INDEX = np.array([(JOINT_INDEX[a], JOINT_INDEX[b]) for a, b in BONES])
# No bone of the 15-joint skeleton is longer (the thigh and the shin of a 2 m person are about
# 0.5 m); a longer one is a misplaced joint and is not learned.
MAX_BONE_M = 0.7
# Frames in a row a bone may be broken before its learned length is dropped (0.33 s at 30 Hz).
RELEARN_AFTER = 10
_PARENT = {JOINT_INDEX[b]: JOINT_INDEX[a] for a, b in BONES}
_ROOT_FIRST = ("torso",) + tuple(b for _, b in BONES)  # parents before children


_TORSO, _NECK = JOINT_INDEX["torso"], JOINT_INDEX["neck"]
_HIPS = [JOINT_INDEX["left_hip"], JOINT_INDEX["right_hip"]]


_HEAD = JOINT_INDEX["head"]
_SHOULDERS = [JOINT_INDEX["left_shoulder"], JOINT_INDEX["right_shoulder"]]


def _finite(*rows: list[float]) -> bool:
    return all(math.isfinite(v) for row in rows for v in row)


def facing_cosine(joints: np.ndarray) -> float | None:
    """How much a person faces the camera, from their shoulders in a level image: the cosine of
    the angle between their facing and the direction to the camera (1: facing it; -1: the back
    to it), or None when a shoulder is missing or the two are less than 5 cm apart across."""
    # Plain floats: numpy's per-call cost on 15 joints was most of the tracker's Python time.
    left, right = joints[_SHOULDERS[0]].tolist(), joints[_SHOULDERS[1]].tolist()
    if not _finite(left, right):
        return None
    across_x, across_z = left[0] - right[0], left[2] - right[2]  # right to left shoulder
    length = float(np.hypot(across_x, across_z))  # (not math.hypot: it rounds differently)
    # facing the camera, the left shoulder is on the image's right (+x)
    return across_x / length if length >= 0.05 else None


def _push_head_by_facing(joints: np.ndarray, push_per_facing_m: float) -> None:
    """The head's mode lies on the face when the person faces the camera and on the back of the
    head when they turn away, and the centre of the head is at a different depth behind each:
    one learned push-back cannot fit both (on held-out images the head sat 3 cm toward the camera
    facing it and 2.5 cm beyond it from behind). So the head goes a further
    ``push_per_facing_m`` × :func:`facing_cosine` along its ray, learned at training time
    (``training.learn_head_facing``). In place; nothing without both shoulders."""
    cosine = facing_cosine(joints)
    head = joints[_HEAD].tolist()
    if cosine is None or push_per_facing_m == 0.0 or not _finite(head):
        return
    norm = float(np.linalg.norm(joints[_HEAD]))
    if not norm > 0.0:  # a head at the camera's centre has no ray
        return
    push = push_per_facing_m * cosine
    joints[_HEAD] = [v + push * (v / norm) for v in head]


#: How far a bone's length may stray from its typical ratio to the trunk, as a share of it,
#: before its far joint's confidence falls by 1/e (docs/body-tracker.md).
BONE_RATIO_WIDTH = 0.8
_LIMB_BONES = np.array([k for k, (a, b) in enumerate(BONES) if b not in ("head", "neck", "torso")])
_LIMB_PARENT, _LIMB_CHILD = _BONE_INDEX[_LIMB_BONES, 0], _BONE_INDEX[_LIMB_BONES, 1]


def trunk_length(joints: np.ndarray) -> float | None:
    """The neck to the middle of the hips, metres (None when one of them is missing)."""
    neck, hip_l, hip_r = joints[_NECK].tolist(), joints[_HIPS[0]].tolist(), joints[_HIPS[1]].tolist()
    if not _finite(neck, hip_l, hip_r):
        return None
    d = [n - (a + b) / 2 for n, a, b in zip(neck, hip_l, hip_r)]
    return math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])


def _weigh_by_bone_lengths(joints: np.ndarray, confidence: np.ndarray, bone_ratios) -> None:
    """A limb joint whose bone to its parent is far longer or shorter than that bone's typical
    share of the trunk (learned at training time, ``training.learn_bone_ratios``) is likely the
    wrong part's mode: its confidence is multiplied by exp(-((ratio - typical) / (width ×
    typical))²). The proposal does not move; its rank does (average precision), and in
    ``track`` a joint pushed under ``min_confidence`` loses its support. In place; nothing
    without a trunk or without learned ratios."""
    if not len(bone_ratios):
        return
    trunk = trunk_length(joints)
    if trunk is None or trunk < 0.1:
        return
    typical = np.asarray(bone_ratios, np.float64)[_LIMB_BONES]  # an array already, from BodyTracker
    d = joints[_LIMB_CHILD] - joints[_LIMB_PARENT]
    ratio = np.sqrt((d * d).sum(axis=1)) / trunk  # NaN for a missing joint: no factor
    factor = np.exp(-(((ratio - typical) / (BONE_RATIO_WIDTH * typical)) ** 2))
    factor[np.isnan(factor)] = 1.0
    confidence[_LIMB_CHILD] *= factor


def _derive_torso(joints: np.ndarray, confidence: np.ndarray) -> None:
    """The torso joint is defined as halfway between the neck and the middle of the hips
    (mutualmocap.skeleton), and that is where it is put when the neck and both hips were found:
    the torso parts' own mode is a poor estimate (their pixels spread over the whole trunk), and
    the middle of the hips is right even when the forest swaps left and right. On held-out
    images this took the torso from AP 0.64 and 84 mm to 0.80 and 55 mm (docs/model-card.md).
    In place; the confidence is the torso's own, or the weakest of the three when it had none."""
    neck, hip_l, hip_r = joints[_NECK].tolist(), joints[_HIPS[0]].tolist(), joints[_HIPS[1]].tolist()
    if not _finite(neck, hip_l, hip_r):
        return
    joints[_TORSO] = [0.5 * (n + (a + b) / 2) for n, a, b in zip(neck, hip_l, hip_r)]
    if not confidence[_TORSO] > 0:
        confidence[_TORSO] = confidence[[_NECK] + _HIPS].min()


@dataclass
class TrackedPerson:
    """One person in one frame. joints: (15, 3) metres in the input camera frame, in
    ``JOINT_NAMES`` order; confidence: (15,) in [0, 1]; supported: (15,) the joint was found in
    this frame (False: held from before or put at its parent, confidence 0)."""

    track_id: int
    joints: np.ndarray
    confidence: np.ndarray
    supported: np.ndarray
    segment: PersonSegment
    timestamp_ns: int


class Tracker(abc.ABC):
    """A body tracker backend: depth images in, people out."""

    @abc.abstractmethod
    def track(self, depth_m: np.ndarray, intrinsics: Intrinsics, timestamp_ns: int) -> list[TrackedPerson]:
        """The people in one (H, W) float32 depth image (metres, 0 = none) taken at
        ``timestamp_ns``; frames of one stream in time order."""

    @abc.abstractmethod
    def reset(self) -> None:
        """Forget all tracks (a new stream starts)."""


@dataclass
class _Track:
    track_id: int
    centroid: np.ndarray
    last_ns: int
    joints: np.ndarray
    filter: OneEuroFilter
    bone_sum: np.ndarray = field(default_factory=lambda: np.zeros(len(BONES)))
    bone_count: np.ndarray = field(default_factory=lambda: np.zeros(len(BONES)))
    bone_rejected: np.ndarray = field(default_factory=lambda: np.zeros(len(BONES), int))  # frames in a row


class BodyTracker(Tracker):
    """The forest body tracker.

    model: a :class:`TrackerModel`, a path to a model file, or None for the shipped model.
    smoothing: run the One Euro filter (min_cutoff_hz, beta) over each track's joints.
    min_confidence: joints below it are unsupported. bone_tolerance: a joint whose bone to its
    parent differs from the track's learned length by more than this share is unsupported.
    max_match_m: a person continues a track whose centroid was within this distance.
    forget_after_s: tracks unseen this long end.
    """

    def __init__(self, model=None, *, smoothing: bool = True, min_cutoff_hz: float = 1.5, beta: float = 0.8,
                 min_confidence: float = 0.2, bone_tolerance: float = 0.35, max_match_m: float = 0.5,
                 forget_after_s: float = 1.0):
        if model is None:
            model = TrackerModel.load(shipped_model_path())
        elif not isinstance(model, TrackerModel):
            model = TrackerModel.load(model)
        self.model = model
        self._vertical_offset = np.asarray(model.vertical_offset_m, np.float64)
        self._bone_ratios = np.asarray(model.bone_ratios, np.float64)
        self.smoothing = bool(smoothing)
        self.min_cutoff_hz, self.beta = min_cutoff_hz, beta
        OneEuroFilter(min_cutoff_hz, beta)  # checks the parameters now
        if not 0.0 <= min_confidence <= 1.0:
            raise ValueError(f"min_confidence: expected a value in [0, 1], got {min_confidence!r}")
        if not bone_tolerance > 0:
            raise ValueError(f"bone_tolerance: expected a share > 0, got {bone_tolerance!r}")
        if not max_match_m > 0 or not forget_after_s > 0:
            raise ValueError("max_match_m, forget_after_s: expected positive values")
        self.min_confidence = min_confidence
        self.bone_tolerance = bone_tolerance
        self.max_match_m = max_match_m
        self.forget_after_ns = int(forget_after_s * 1e9)
        self._stages: dict[tuple, tuple[PersonSegmenter, object]] = {}
        self._tracks: list[_Track] = []
        self._next_id = 1
        self._last_ns: int | None = None

    def reset(self) -> None:
        self._tracks = []
        self._last_ns = None

    def _stages_for(self, intrinsics: Intrinsics):
        key = intrinsics.as_tuple()
        if key not in self._stages:
            p = self.model.proposal
            proposer = _core.JointProposer(self.model.forest, _VOTE_OF_PART, self.model.push_back_m,
                                           self.model.bandwidth_m, *key, int(p["stride"]),
                                           float(p["min_probability"]), int(p["max_points"]), int(p["seeds"]),
                                           int(p["iterations"]), float(p["full_confidence_area_m2"]),
                                           int(p["smoothing_radius"]), float(p["smoothing_depth_gate_m"]))
            self._stages[key] = (PersonSegmenter(intrinsics), proposer)
        return self._stages[key]

    def propose(self, depth_m, intrinsics: Intrinsics, parts: np.ndarray | None = None):
        """Stages 1 and 2 only: (labels, [(segment, joints (15, 3) with NaN where no vote,
        confidence (15,))]). parts: an (H, W) uint8 image that receives, at every pixel the
        proposals classified, its most probable part (the smoothed probabilities the joints were
        found from); other pixels are left as they are."""
        if not isinstance(intrinsics, Intrinsics):
            raise TypeError(f"intrinsics: expected mutualmocap.Intrinsics, got {type(intrinsics).__name__}")
        depth_m = check_depth_image(depth_m, intrinsics)
        segmenter, proposer = self._stages_for(intrinsics)
        labels, segments = segmenter._segment_checked(depth_m)
        found = []
        for s in segments:
            joints = np.empty((len(JOINTS), 3), np.float32)
            confidence = np.empty(len(JOINTS), np.float32)
            proposer.propose(depth_m, labels, s.id, *s.box, joints, confidence)
            if parts is not None:
                proposer.last_parts(parts)
            joints = joints.astype(np.float64)
            joints[:, 1] += self._vertical_offset  # NaN (no vote) stays NaN
            confidence = confidence.astype(np.float64)
            _push_head_by_facing(joints, self.model.head_facing_push_m)
            _derive_torso(joints, confidence)
            _weigh_by_bone_lengths(joints, confidence, self._bone_ratios)
            found.append((s, joints, confidence))
        return labels, found

    def track(self, depth_m, intrinsics: Intrinsics, timestamp_ns: int) -> list[TrackedPerson]:
        if isinstance(timestamp_ns, bool) or not isinstance(timestamp_ns, (int, np.integer)):
            raise TypeError(f"timestamp_ns: expected an integer time in nanoseconds, got {type(timestamp_ns).__name__}")
        timestamp_ns = int(timestamp_ns)
        if self._last_ns is not None and timestamp_ns <= self._last_ns:
            raise ValueError(f"timestamp_ns: expected times that increase, got {timestamp_ns} after {self._last_ns} "
                             "(call reset() to start a new stream)")
        _, found = self.propose(depth_m, intrinsics)
        self._last_ns = timestamp_ns
        self._tracks = [t for t in self._tracks if timestamp_ns - t.last_ns <= self.forget_after_ns]
        people = []
        taken: set[int] = set()
        # Greedy nearest-centroid association, closest pairs first.
        pairs = []
        if found and self._tracks:
            here = np.array([s.centroid for s, _, _ in found], np.float64)
            there = np.array([t.centroid for t in self._tracks], np.float64)
            distance = np.sqrt(((here[:, None, :] - there[None, :, :]) ** 2).sum(axis=2)).tolist()
            pairs = sorted((distance[i][k], i, k) for i in range(len(found)) for k in range(len(self._tracks)))
        match: dict[int, _Track] = {}
        for distance, i, k in pairs:
            if distance > self.max_match_m or i in match or k in taken:
                continue
            match[i] = self._tracks[k]
            taken.add(k)
        for i, (segment, joints, confidence) in enumerate(found):
            track = match.get(i)
            if track is None:
                track = _Track(self._next_id, np.asarray(segment.centroid), timestamp_ns, joints.copy(),
                               OneEuroFilter(self.min_cutoff_hz, self.beta))
                self._next_id += 1
                self._tracks.append(track)
            people.append(self._skeleton(track, segment, joints, confidence, timestamp_ns))
        return people

    def _skeleton(self, track: _Track, segment: PersonSegment, joints, confidence, timestamp_ns) -> TrackedPerson:
        supported = np.isfinite(joints).all(axis=1) & (confidence >= self.min_confidence)
        # Bone lengths: learned from bones whose both ends are supported; a joint that makes
        # its bone much longer or shorter than learned loses its support.
        lengths = np.linalg.norm(joints[_BONE_INDEX[:, 1]] - joints[_BONE_INDEX[:, 0]], axis=1)
        both = supported[_BONE_INDEX[:, 0]] & supported[_BONE_INDEX[:, 1]]
        known = track.bone_count >= 5
        mean = np.where(known, track.bone_sum / np.maximum(track.bone_count, 1), np.nan)
        broken = both & known & (np.abs(lengths - mean) > self.bone_tolerance * mean)
        # A length learned from bad frames (a track begun on half a body, say) would reject the
        # right joint for ever: a bone broken RELEARN_AFTER frames in a row is learned anew.
        track.bone_rejected = np.where(broken, track.bone_rejected + 1, 0)
        relearn = track.bone_rejected >= RELEARN_AFTER
        track.bone_sum[relearn] = 0.0
        track.bone_count[relearn] = 0
        track.bone_rejected[relearn] = 0
        broken &= ~relearn
        supported[_BONE_INDEX[broken, 1]] = False
        keep = both & ~broken & (lengths <= MAX_BONE_M)
        track.bone_sum[keep] += lengths[keep]
        track.bone_count[keep] += 1
        confidence = np.where(supported, confidence, 0.0)
        out = np.where(supported[:, None], joints, np.nan)
        # Unsupported joints: the track's last estimate, else the parent joint, else the centroid.
        held = np.isfinite(track.joints).all(axis=1)
        out[~supported & held] = track.joints[~supported & held]
        if not np.isfinite(out).all():  # (most frames hold every joint by now)
            for name in _ROOT_FIRST:
                j = JOINT_INDEX[name]
                if not np.isfinite(out[j]).all():
                    parent = _PARENT.get(j)
                    out[j] = out[parent] if parent is not None and np.isfinite(out[parent]).all() else segment.centroid
        if self.smoothing:
            out = track.filter(out, timestamp_ns * 1e-9)
        track.joints = out
        track.centroid = np.asarray(segment.centroid)
        track.last_ns = timestamp_ns
        return TrackedPerson(track.track_id, out, confidence, supported, segment, timestamp_ns)
