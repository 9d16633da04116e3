"""Whose body a skeleton is, and one skeleton per person from several observers (issue 6;
docs/fusion.md). Pure functions and one stateful class, no transport: the hub calls them.

- :func:`associate`: each observer's skeletons against the users' headsets, by the distance from
  the skeleton's head to where the headset puts that user's head, gated and optimally assigned
  (an observer never sees its own wearer); a skeleton no headset explains is someone without one.
- :func:`fuse_joints`: per joint, the confidence-weighted mean of the observers that support
  it, after dropping those farther than ``outlier_m`` from the weighted median.
- :class:`SessionFusion`: keeps the session's people (ids that last), fuses each state, puts the
  head of a headset user at their headset, and places every joint nobody sees now where it was
  last seen relative to the head and heading (or where a standing body has it), marked unseen.
  Someone nobody sees at all keeps the head and heading from their headset and such a body.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry import rotation_y
from ..skeleton import JOINTS
from ..synth.headset import heading_rad

__all__ = ["HEAD_IN_HMD_M", "Observation", "associate", "fuse_joints", "SessionFusion", "FusedPerson"]

HEAD = JOINTS.index("head")
# The tracker's head joint in the HMD frame (x left, y up, z forward, origin between the eyes):
# measured on the synthetic world's MakeHuman bodies (2-4 cm above the eyes, 8-9 cm behind).
HEAD_IN_HMD_M = np.array([0.0, 0.035, -0.085])


@dataclass(frozen=True)
class Observation:
    """One skeleton one observer saw: joints (15, 3) world metres, confidence (15,), supported
    (15,) bool, at ``t_ns`` on the hub's clock."""

    observer: str
    track_id: int
    t_ns: int
    joints: np.ndarray
    confidence: np.ndarray
    supported: np.ndarray


@dataclass(frozen=True)
class FusedPerson:
    """One person of the session now: ``person`` id, ``user`` (their headset's node, "" for
    none), joints (15, 3), confidence (15,), seen (15,) (False: from the headset, or held)."""

    person: int
    user: str
    joints: np.ndarray
    confidence: np.ndarray
    seen: np.ndarray


def head_from_headset(world_from_hmd: np.ndarray) -> np.ndarray:
    """Where a headset puts its wearer's head joint (world, metres)."""
    return world_from_hmd[:3, :3] @ HEAD_IN_HMD_M + world_from_hmd[:3, 3]


def associate(observations: list[Observation], headsets: dict[str, np.ndarray], gate_m: float = 0.4) -> list[str]:
    """For each observation the user (node id) whose headset explains it, or "" for none.

    Per observer, the cost of giving its skeleton k to user u is the distance between the
    skeleton's head and the head that u's headset gives; pairs beyond ``gate_m`` are not
    allowed; the assignment minimises the total cost (each user at most once per observer, and
    never the observer's own wearer)."""
    from scipy.optimize import linear_sum_assignment

    result = [""] * len(observations)
    users = sorted(headsets)
    heads = {u: head_from_headset(headsets[u]) for u in users}
    by_observer: dict[str, list[int]] = {}
    for k, o in enumerate(observations):
        by_observer.setdefault(o.observer, []).append(k)
    for observer, indices in by_observer.items():
        candidates = [u for u in users if u != observer]
        if not candidates:
            continue
        observed = np.array([observations[k].joints[HEAD] for k in indices])          # (M, 3)
        expected = np.array([heads[u] for u in candidates])                          # (U, 3)
        distance = np.linalg.norm(observed[:, None, :] - expected[None, :, :], axis=2)
        cost = np.where(distance <= gate_m, distance, 1e6)
        rows, columns = linear_sum_assignment(cost)
        for row, column in zip(rows, columns):
            if cost[row, column] < 1e6:
                result[indices[row]] = candidates[column]
    return result


def fuse_joints(observations: list[Observation], outlier_m: float = 0.25) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(joints (15, 3), confidence (15,), seen (15,)) from the observations of one person.

    Per joint, over the observations that support it with confidence > 0: the weighted median
    position (coordinate-wise, by confidence); those farther than ``outlier_m`` from it are
    dropped (if that drops all, the most confident stays); the rest are averaged by confidence.
    The confidence is the largest kept one's. Joints nobody supports come from the most
    confident observation that has them, unseen, with confidence 0. Vectorised over joints:
    the hub runs this for every person at its state rate."""
    if len(observations) == 1:  # the common case, without stacking (the same values)
        o = observations[0]
        confidence = np.asarray(o.confidence)
        supported = np.asarray(o.supported) & (confidence > 0)
        return np.array(o.joints), np.where(supported, confidence, 0.0), supported.astype(bool)
    joints = np.stack([o.joints for o in observations])            # (N, 15, 3)
    confidence = np.stack([o.confidence for o in observations])    # (N, 15)
    supported = np.stack([o.supported for o in observations]) & (confidence > 0)
    weights = np.where(supported, confidence, 0.0)
    seen = supported.any(axis=0)
    # the weighted median of each joint's coordinates: the first sorted value whose running
    # weight reaches half the total
    order = np.argsort(joints, axis=0, kind="stable")
    ordered = np.take_along_axis(joints, order, axis=0)
    running = np.cumsum(np.take_along_axis(np.broadcast_to(weights[:, :, None], joints.shape), order, axis=0), axis=0)
    middle = np.argmax(running >= 0.5 * running[-1:], axis=0)      # (15, 3)
    centre = np.take_along_axis(ordered, middle[None], axis=0)[0]
    keep = supported & (np.linalg.norm(joints - centre, axis=2) <= outlier_m)
    strongest = np.where(supported, weights, -1.0).max(axis=0)
    keep |= ~keep.any(axis=0) & supported & (weights == strongest)
    kept = np.where(keep, weights, 0.0)
    total = kept.sum(axis=0)
    fused = (kept[:, :, None] * joints).sum(axis=0) / np.where(total > 0, total, 1.0)[:, None]
    best = joints[np.argmax(confidence, axis=0), np.arange(len(JOINTS))]  # for joints nobody supports
    out = np.where(seen[:, None], fused, best)
    return out, kept.max(axis=0), seen


def _standing_body() -> np.ndarray:
    """A standing person's joints relative to their head, facing +Z (the built-in skeleton's
    first pose of the conversation motion, 1.75 m)."""
    from ..synth.capsule_body import CapsuleBody
    from ..synth.procedural import conversation_motion

    motion = conversation_motion(1.0, frame_rate_hz=10.0, seed=0, behaviours=())
    joints = CapsuleBody(motion.skeleton).tracker_joints(motion, 0)
    return joints - joints[HEAD]


class SessionFusion:
    """The session's people across states.

    gate_m: association gate; outlier_m: fusion's outlier distance. A headset user stays in the
    state while their headset reports; someone without one, while someone sees them.
    """

    def __init__(self, gate_m: float = 0.4, outlier_m: float = 0.25):
        self.gate_m = gate_m
        self.outlier_m = outlier_m
        self._user_person: dict[str, int] = {}
        self._track_person: dict[tuple[str, int], int] = {}
        # person -> each joint where it was last seen, relative to the head in the person's
        # facing frame (15, 3); NaN for a joint never seen
        self._seen_body: dict[int, np.ndarray] = {}
        self._next = 1
        self.last_owners: list[str] = []
        self._template = None

    def _id_for_user(self, user: str) -> int:
        if user not in self._user_person:
            self._user_person[user] = self._next
            self._next += 1
        return self._user_person[user]

    def update(self, t_ns: int, observations: list[Observation], headsets: dict[str, np.ndarray]) -> list[FusedPerson]:
        """The state at ``t_ns`` from the latest observation of each observer's tracks and the
        latest headset poses (``{user: world_from_hmd}``), all on the hub's clock."""
        owners = associate(observations, headsets, self.gate_m)
        self.last_owners = owners  # for evaluation: who each observation was given to
        groups: dict[int, list[Observation]] = {}
        users_of: dict[int, str] = {}
        for o, user in zip(observations, owners):
            if user:
                person = self._id_for_user(user)
                users_of[person] = user
            else:
                # someone without a headset: the same observer's track keeps its person; a
                # track another observer's headset-less track is near joins that person
                key = (o.observer, o.track_id)
                person = self._track_person.get(key)
                if person is None:
                    person = self._nearest_headless(o, groups, users_of)
                    if person is None:
                        person = self._next
                        self._next += 1
                    self._track_person[key] = person
                users_of.setdefault(person, "")
            groups.setdefault(person, []).append(o)
        for user in headsets:
            users_of.setdefault(self._id_for_user(user), user)
        people = []
        for person, user in sorted(users_of.items()):
            headset = headsets.get(user) if user else None
            if person in groups:
                joints, confidence, seen = fuse_joints(groups[person], self.outlier_m)
                if headset is not None:  # the head from the person's own headset
                    joints[HEAD] = head_from_headset(headset)
                    confidence[HEAD] = 1.0
                    seen[HEAD] = True
                heading = float(heading_rad(headset)) if headset is not None else self._body_heading(joints)
                self._place_unseen(person, joints, seen, heading)
            elif headset is not None:
                joints, confidence, seen = self._fallback(person, headset)
            else:
                continue  # someone without a headset whom nobody sees now: not in this state
            people.append(FusedPerson(person, user, joints, confidence, seen))
        return people

    def _nearest_headless(self, o: Observation, groups: dict, users_of: dict) -> int | None:
        best, best_distance = None, self.gate_m
        for person, members in groups.items():
            if users_of.get(person):
                continue
            distance = float(np.linalg.norm(members[0].joints[HEAD] - o.joints[HEAD]))
            if distance < best_distance and all(m.observer != o.observer for m in members):
                best, best_distance = person, distance
        return best

    @staticmethod
    def _body_heading(joints: np.ndarray) -> float:
        # facing: perpendicular to the shoulders, horizontal (left to right shoulder is -x when facing +z)
        across = joints[JOINTS.index("left_shoulder")] - joints[JOINTS.index("right_shoulder")]
        return math.atan2(-across[2], across[0])

    def _place_unseen(self, person: int, joints: np.ndarray, seen: np.ndarray, heading: float) -> None:
        """Remembers the seen joints relative to the head and heading, and puts each joint nobody
        sees now where it was last seen relative to them, or, never seen, where a standing body
        has it. The head is the anchor and stays. An observer's value for a joint it does not
        support is its tracker's guess (held from long ago, or the parent joint's); under a
        table or behind the body that guess can be a metre off, and the person's own last seen
        pose is the better one."""
        turn = rotation_y(heading)
        memory = self._seen_body.setdefault(person, np.full((len(JOINTS), 3), np.nan))
        memory[seen] = (turn.T @ (joints[seen] - joints[HEAD]).T).T
        unseen = ~seen
        unseen[HEAD] = False  # the anchor: the headset's, or the fused one
        if not unseen.any():
            return
        if self._template is None:
            self._template = _standing_body()
        body = np.where(np.isfinite(memory), memory, self._template)
        joints[unseen] = joints[HEAD] + (turn @ body[unseen].T).T

    def _fallback(self, person: int, headset: np.ndarray):
        joints = np.zeros((len(JOINTS), 3))
        joints[HEAD] = head_from_headset(headset)
        seen = np.zeros(len(JOINTS), bool)
        self._place_unseen(person, joints, seen, float(heading_rad(headset)))
        confidence = np.zeros(len(JOINTS))
        confidence[HEAD] = 1.0
        return joints, confidence, seen
