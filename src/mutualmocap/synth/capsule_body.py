"""A body that needs no files: a capsule around every bone of a CMU-named skeleton.

The interface is the MakeHuman body's (``faces``, ``part_labels``, ``pose(motion, frame)``,
``tracker_joints(motion, frame)``), with the same 33 part labels (``mutualmocap.parts``), so the
demo, the tests and the scenarios run on a fresh machine. Each capsule is rigid on its bone
(no skinning: joints show small creases, which a depth camera at 2 m hardly resolves); radii
are typical adult girths scaled with height. Parts: a bone's capsule takes its part's label;
capsules split into two labels along their length where the part table does (head
upper/lower, torso upper/lower), and left/right by the side of the body's mid-plane.

>>> from mutualmocap.synth.procedural import builtin_skeleton, conversation_motion
>>> motion = conversation_motion(2.0, seed=1)
>>> body = CapsuleBody(motion.skeleton)
>>> vertices = body.pose(motion, 30)
>>> vertices.shape == (body.vertex_count, 3), body.faces.shape[1], int(body.part_labels.max()) < 34
(True, 3, True)
"""

from __future__ import annotations

import numpy as np

from ..parts import PART_INDEX
from .motion import Motion, Skeleton

__all__ = ["CapsuleBody"]

# (joint, child joint or None for its end site, radius at 1.75 m, part along the bone from its
# joint: one name, or (first part, second part, fraction of the length where the second starts)).
# Sides: "{side}" becomes left/right from the joint's name; left is the person's own left.
_SEGMENTS: tuple[tuple[str, str | None, float, object], ...] = (
    ("Head", None, 0.095, ("head_lower_{side}", "head_upper_{side}", 0.45)),
    ("Neck1", "Head", 0.055, "neck"),
    ("Neck", "Neck1", 0.06, "neck"),
    ("Spine1", "Neck", 0.15, "torso_upper_{side}"),
    ("Spine", "Spine1", 0.14, ("torso_lower_{side}", "torso_upper_{side}", 0.5)),
    ("LowerBack", "Spine", 0.14, "torso_lower_{side}"),
    ("LHipJoint", "LeftUpLeg", 0.11, "left_hip"),
    ("RHipJoint", "RightUpLeg", 0.11, "right_hip"),
    ("LeftUpLeg", "LeftLeg", 0.075, ("left_thigh", "left_knee", 0.85)),
    ("RightUpLeg", "RightLeg", 0.075, ("right_thigh", "right_knee", 0.85)),
    ("LeftLeg", "LeftFoot", 0.055, ("left_shin", "left_ankle", 0.88)),
    ("RightLeg", "RightFoot", 0.055, ("right_shin", "right_ankle", 0.88)),
    ("LeftFoot", "LeftToeBase", 0.045, "left_foot"),
    ("RightFoot", "RightToeBase", 0.045, "right_foot"),
    ("LeftToeBase", None, 0.035, "left_foot"),
    ("RightToeBase", None, 0.035, "right_foot"),
    ("LeftShoulder", "LeftArm", 0.055, "left_shoulder"),
    ("RightShoulder", "RightArm", 0.055, "right_shoulder"),
    ("LeftArm", "LeftForeArm", 0.047, ("left_upper_arm", "left_elbow", 0.85)),
    ("RightArm", "RightForeArm", 0.047, ("right_upper_arm", "right_elbow", 0.85)),
    ("LeftForeArm", "LeftHand", 0.038, ("left_forearm", "left_wrist", 0.85)),
    ("RightForeArm", "RightHand", 0.038, ("right_forearm", "right_wrist", 0.85)),
    ("LeftHand", "LeftFingerBase", 0.034, "left_hand"),
    ("RightHand", "RightFingerBase", 0.034, "right_hand"),
    ("LeftFingerBase", "LeftHandIndex1", 0.03, "left_hand"),
    ("RightFingerBase", "RightHandIndex1", 0.03, "right_hand"),
)
_AROUND = 12  # vertices around a capsule
_ALONG = 6    # rings along its straight part
_CAP = 3      # rings in each hemispherical end


def _capsule(length: float, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A capsule along +axis 0..length (unit direction (0, 0, 1)), as (vertices (N, 3), triangles
    (M, 3), t (N,) position along the bone in [0, 1])."""
    rings = []
    for k in range(_CAP - 1, 0, -1):  # the cap below the joint (its pole is added below)
        angle = 0.5 * np.pi * k / _CAP
        rings.append((-radius * np.sin(angle), radius * np.cos(angle)))
    for k in range(_ALONG + 1):
        rings.append((length * k / _ALONG, radius))
    for k in range(1, _CAP):  # the cap beyond the far end
        angle = 0.5 * np.pi * k / _CAP
        rings.append((length + radius * np.sin(angle), radius * np.cos(angle)))
    phi = np.linspace(0.0, 2 * np.pi, _AROUND, endpoint=False)
    vertices, along = [], []
    for z, r in rings:
        vertices.append(np.stack([r * np.cos(phi), r * np.sin(phi), np.full(_AROUND, z)], axis=1))
        along.append(np.full(_AROUND, np.clip(z / length if length > 0 else 0.0, 0.0, 1.0)))
    vertices.append(np.array([[0.0, 0.0, -radius], [0.0, 0.0, length + radius]]))  # the poles
    along.append(np.array([0.0, 1.0]))
    triangles = []
    count = len(rings)
    for i in range(count - 1):
        for j in range(_AROUND):
            a, b = i * _AROUND + j, i * _AROUND + (j + 1) % _AROUND
            c, d = a + _AROUND, b + _AROUND
            triangles += [(a, b, d), (a, d, c)]
    bottom, top = count * _AROUND, count * _AROUND + 1
    for j in range(_AROUND):
        triangles.append((bottom, (j + 1) % _AROUND, j))
        last = (count - 1) * _AROUND
        triangles.append((top, last + j, last + (j + 1) % _AROUND))
    return np.concatenate(vertices), np.array(triangles, np.int32), np.concatenate(along)


def _align_z_to(direction: np.ndarray) -> np.ndarray:
    """A rotation taking +z to the unit vector ``direction``."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, direction)
    s, c = np.linalg.norm(axis), float(np.dot(z, direction))
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / s
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * cross + (1 - c) * cross @ cross


class CapsuleBody:
    """Capsules on the bones of ``skeleton`` (CMU MotionBuilder names, e.g. the built-in
    skeleton of :mod:`.procedural` or a CMU BVH clip's); ``height_scale`` scales the radii
    (default: the skeleton's standing height / 1.75 m)."""

    def __init__(self, skeleton: Skeleton, height_scale: float | None = None):
        if skeleton.naming() != "cmu_motionbuilder":
            raise ValueError("skeleton: expected the CMU MotionBuilder joint names (Hips, LeftUpLeg, "
                             "LeftArm, ...) that the capsules are placed on")
        self.skeleton = skeleton
        if height_scale is None:
            rest = Motion(skeleton, 30.0, np.zeros((1, 3)),
                          np.tile(np.eye(3), (1, skeleton.joint_count, 1, 1))).joint_positions()[0]
            height_scale = float(np.ptp(rest[:, 1])) / 1.55  # joints span ~1.55 m of a 1.75 m person
        vertices, triangles, labels, joints = [], [], [], []
        count = 0
        for joint, child, radius, part in _SEGMENTS:
            if joint not in skeleton.names:
                continue
            j = skeleton.index(joint)
            if child is not None and child in skeleton.names:
                offset = skeleton.offsets_m[skeleton.index(child)]
            else:
                offset = skeleton.end_sites_m[j]
                if not np.all(np.isfinite(offset)):
                    continue
            length = float(np.linalg.norm(offset))
            r = radius * height_scale
            if length < 1e-6:
                continue
            v, t, along = _capsule(length, r)
            v = v @ _align_z_to(offset / length).T  # in the joint's frame
            side = "left" if joint.startswith("L") else "right" if joint.startswith("R") else None
            if isinstance(part, tuple):
                first, second, split = part
                names = np.where(along < split, first, second)
            else:
                names = np.full(len(v), part)
            if side is None:  # a mid-line bone: the side from the vertex's x in the rest frame
                names = [n.format(side="left" if x >= 0 else "right") for n, x in zip(names, v[:, 0])]
            else:
                names = [n.format(side=side) for n in names]
            vertices.append(v)
            triangles.append(t + count)
            labels.append(np.array([PART_INDEX[n] for n in names], np.uint8))
            joints.append(np.full(len(v), j, np.int32))
            count += len(v)
        self._local = np.concatenate(vertices)
        self.faces = np.concatenate(triangles).astype(np.int32)
        self.part_labels = np.concatenate(labels)
        self._joint = np.concatenate(joints)

    @property
    def vertex_count(self) -> int:
        return len(self._local)

    def pose(self, motion: Motion, frame: int) -> np.ndarray:
        """(V, 3) float32 vertices in the world at ``frame`` of ``motion`` (which must move this
        body's skeleton)."""
        frames = self._frames(motion, frame)
        rotation = frames[self._joint, :3, :3]
        return (np.einsum("vab,vb->va", rotation, self._local) + frames[self._joint, :3, 3]).astype(np.float32)

    def tracker_joints(self, motion: Motion, frame: int) -> np.ndarray:
        """(15, 3) the tracker's joints (mutualmocap.skeleton.JOINTS) at ``frame``."""
        self._frames(motion, frame)
        return motion.frames(frame, frame + 1).tracker_joints()[0]

    def _frames(self, motion: Motion, frame: int) -> np.ndarray:
        if motion.skeleton.names != self.skeleton.names:
            raise ValueError("motion: expected a motion of this body's skeleton (same joints)")
        if not 0 <= frame < motion.frame_count:
            raise ValueError(f"frame: expected 0 <= frame < {motion.frame_count}, got {frame}")
        return motion.frames(frame, frame + 1).world_from_joints()[0]
