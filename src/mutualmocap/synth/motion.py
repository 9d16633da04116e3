"""Skeletal motion: a joint hierarchy, per-frame joint rotations, forward kinematics.

Every motion source (BVH files, the built-in conversation behaviour, random poses) produces a
:class:`Motion`; bodies are posed from it and the tracker's 15 joints are read from it.

Conventions: metres, world axes (right-handed, Y up), rotations as 3×3 matrices. A joint's
``offset`` is its rest position in its parent's frame; its ``local_rotation`` turns its own
frame relative to the parent's, so (forward kinematics)

    world_from_joint = world_from_parent @ T(offset) @ R(local_rotation)

and the root's world_from_joint is T(root_position) @ R(root local rotation).

>>> from mutualmocap.geometry import rotation_y
>>> skeleton = Skeleton(("root", "arm"), (-1, 0), np.array([[0, 0, 0], [1.0, 0, 0]]))
>>> turn = np.stack([np.eye(3), np.eye(3)])[None]           # one frame, no rotation
>>> turn[0, 0] = rotation_y(np.pi / 2)                       # the root turns 90° about Y
>>> motion = Motion(skeleton, 30.0, np.zeros((1, 3)), turn)
>>> np.round(motion.joint_positions()[0, 1], 6) + 0.0       # the arm swings from +X to -Z
array([ 0.,  0., -1.])
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry import quaternion_from_rotation, rotation_from_quaternion, slerp
from ..skeleton import JOINT_SOURCES, JOINTS

__all__ = ["Skeleton", "Motion"]


@dataclass(frozen=True)
class Skeleton:
    """A joint hierarchy at rest.

    names: joint names, unique, parents listed before their children.
    parents: index of each joint's parent, -1 for the root (exactly one, first).
    offsets_m: (J, 3) rest position of each joint in its parent's frame (the root's is unused:
        the root's position is part of the motion).
    end_sites_m: (J, 3) offset of each joint's end site (a bone tip without a joint, as BVH's
        ``End Site``) in the joint's frame; rows of ``nan`` where a joint has none.
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets_m: np.ndarray
    end_sites_m: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        names = tuple(self.names)
        parents = tuple(int(p) for p in self.parents)
        count = len(names)
        if count == 0:
            raise ValueError("names: expected at least one joint, got none")
        if len(set(names)) != count:
            repeated = sorted({n for n in names if names.count(n) > 1})
            raise ValueError(f"names: expected unique joint names, got repeats {repeated}")
        if len(parents) != count:
            raise ValueError(f"parents: expected {count} entries (one per joint), got {len(parents)}")
        if parents[0] != -1 or any(p == -1 for p in parents[1:]):
            raise ValueError("parents: expected the first joint to be the only root (parent -1)")
        for j, p in enumerate(parents[1:], start=1):
            if not 0 <= p < j:
                raise ValueError(f"parents: joint {names[j]!r} has parent {p}; expected a joint listed before it")
        offsets = np.array(self.offsets_m, dtype=np.float64)
        if offsets.shape != (count, 3) or not np.all(np.isfinite(offsets)):
            raise ValueError(f"offsets_m: expected finite ({count}, 3) metres, got shape {offsets.shape}")
        if self.end_sites_m is None:
            ends = np.full((count, 3), np.nan)
        else:
            ends = np.array(self.end_sites_m, dtype=np.float64)
            if ends.shape != (count, 3):
                raise ValueError(f"end_sites_m: expected ({count}, 3), got shape {ends.shape}")
        offsets.setflags(write=False)
        ends.setflags(write=False)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "offsets_m", offsets)
        object.__setattr__(self, "end_sites_m", ends)

    @property
    def joint_count(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """The index of joint ``name``; ``KeyError`` naming the joints there are."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"joint {name!r} is not in this skeleton; it has {list(self.names)}") from None

    def naming(self) -> str:
        """Which CMU BVH naming the skeleton uses: "cmu_motionbuilder" or "cmu_3dsmax"."""
        for naming in ("cmu_motionbuilder", "cmu_3dsmax"):
            wanted = {getattr(s, naming) for s in JOINT_SOURCES.values()} - {None}
            if wanted <= set(self.names):
                return naming
        raise ValueError(
            "skeleton: its joint names match neither CMU naming (MotionBuilder: LeftUpLeg, "
            "LeftArm, ...; 3ds Max: LeftHip, LeftShoulder, ...), so the 15 tracker joints "
            f"cannot be found; it has {list(self.names)}")


@dataclass(frozen=True)
class Motion:
    """Frames of a :class:`Skeleton` in motion.

    frame_rate_hz: frames per second (> 0).
    root_positions_m: (F, 3) the root joint's position in the world, metres.
    local_rotations: (F, J, 3, 3) each joint's rotation relative to its parent's frame.
    """

    skeleton: Skeleton
    frame_rate_hz: float
    root_positions_m: np.ndarray
    local_rotations: np.ndarray

    def __post_init__(self) -> None:
        rate = float(self.frame_rate_hz)
        if not np.isfinite(rate) or rate <= 0:
            raise ValueError(f"frame_rate_hz: expected a positive frame rate, got {self.frame_rate_hz}")
        roots = np.array(self.root_positions_m, dtype=np.float64)
        rotations = np.array(self.local_rotations, dtype=np.float64)
        joints = self.skeleton.joint_count
        if roots.ndim != 2 or roots.shape[1] != 3 or roots.shape[0] == 0:
            raise ValueError(f"root_positions_m: expected (F, 3) with F >= 1, got shape {roots.shape}")
        frames = roots.shape[0]
        if rotations.shape != (frames, joints, 3, 3):
            raise ValueError(f"local_rotations: expected ({frames}, {joints}, 3, 3), got shape {rotations.shape}")
        if not (np.all(np.isfinite(roots)) and np.all(np.isfinite(rotations))):
            raise ValueError("root_positions_m, local_rotations: expected finite values")
        roots.setflags(write=False)
        rotations.setflags(write=False)
        object.__setattr__(self, "frame_rate_hz", rate)
        object.__setattr__(self, "root_positions_m", roots)
        object.__setattr__(self, "local_rotations", rotations)

    @property
    def frame_count(self) -> int:
        return self.root_positions_m.shape[0]

    @property
    def duration_s(self) -> float:
        """Time from the first frame to the last."""
        return (self.frame_count - 1) / self.frame_rate_hz

    def world_from_joints(self) -> np.ndarray:
        """(F, J, 4, 4) every joint's frame in the world (forward kinematics)."""
        skeleton = self.skeleton
        frames, joints = self.frame_count, skeleton.joint_count
        result = np.zeros((frames, joints, 4, 4))
        result[..., 3, 3] = 1.0
        for j, parent in enumerate(skeleton.parents):
            if parent < 0:
                result[:, j, :3, :3] = self.local_rotations[:, j]
                result[:, j, :3, 3] = self.root_positions_m
                continue
            parent_rotation = result[:, parent, :3, :3]
            result[:, j, :3, :3] = parent_rotation @ self.local_rotations[:, j]
            result[:, j, :3, 3] = result[:, parent, :3, 3] + parent_rotation @ skeleton.offsets_m[j]
        return result

    def joint_positions(self) -> np.ndarray:
        """(F, J, 3) every joint's position in the world, metres."""
        return self.world_from_joints()[..., :3, 3]

    def end_site_positions(self) -> np.ndarray:
        """(F, J, 3) each joint's end site in the world (nan where it has none)."""
        frames = self.world_from_joints()
        return frames[..., :3, 3] + np.einsum("fjab,jb->fja", frames[..., :3, :3], self.skeleton.end_sites_m)

    def tracker_joints(self) -> np.ndarray:
        """(F, 15, 3) the tracker's joints (``mutualmocap.skeleton.JOINTS`` order) in the world,
        placed as ``mutualmocap.skeleton`` documents."""
        skeleton = self.skeleton
        naming = skeleton.naming()
        frames = self.world_from_joints()
        positions = frames[..., :3, 3]
        out = np.empty((self.frame_count, len(JOINTS), 3))
        for k, joint in enumerate(JOINTS):
            name = getattr(JOINT_SOURCES[joint], naming)
            if name is not None:
                out[:, k] = positions[:, skeleton.index(name)]
        head = skeleton.index(getattr(JOINT_SOURCES["head"], naming))
        tip = skeleton.end_sites_m[head]
        if np.all(np.isfinite(tip)):  # the middle of the head bone
            out[:, JOINTS.index("head")] = positions[:, head] + 0.5 * frames[:, head, :3, :3] @ tip
        hips = 0.5 * (out[:, JOINTS.index("left_hip")] + out[:, JOINTS.index("right_hip")])
        out[:, JOINTS.index("torso")] = 0.5 * (out[:, JOINTS.index("neck")] + hips)
        return out

    def resample(self, frame_rate_hz: float) -> "Motion":
        """The motion at another frame rate over the same duration: root positions linearly,
        rotations by slerp, between the two nearest frames."""
        rate = float(frame_rate_hz)
        if not np.isfinite(rate) or rate <= 0:
            raise ValueError(f"frame_rate_hz: expected a positive frame rate, got {frame_rate_hz}")
        count = int(np.floor(self.duration_s * rate + 1e-9)) + 1
        position = np.arange(count) * (self.frame_rate_hz / rate)  # in source frames
        lower = np.minimum(np.floor(position).astype(np.int64), self.frame_count - 1)
        upper = np.minimum(lower + 1, self.frame_count - 1)
        fraction = position - lower
        roots = (1 - fraction)[:, None] * self.root_positions_m[lower] + \
            fraction[:, None] * self.root_positions_m[upper]
        quaternions = quaternion_from_rotation(self.local_rotations)
        mixed = slerp(quaternions[lower], quaternions[upper], fraction[:, None])
        return Motion(self.skeleton, rate, roots, rotation_from_quaternion(mixed))

    def frames(self, start: int, stop: int) -> "Motion":
        """Frames [start, stop) as a motion of their own."""
        if not 0 <= start < stop <= self.frame_count:
            raise ValueError(f"start, stop: expected 0 <= start < stop <= {self.frame_count}, got {start}, {stop}")
        return Motion(self.skeleton, self.frame_rate_hz, self.root_positions_m[start:stop],
                      self.local_rotations[start:stop])
