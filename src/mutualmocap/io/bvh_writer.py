"""BVH export of a person's skeleton over time (issue 6's sinks; docs/bvh.md, "Writing").

The hierarchy is the tracker's 15 joints, rooted at ``torso``, with one zero-offset joint per
bone (``neck_to_left_shoulder`` and so on) that carries that bone's rotation. A joint with
several children (the torso: neck and hips; the neck: head and shoulders) cannot point every
child bone where it is with one rotation, so each bone gets its own: then every bone's direction
is exact, and every joint reads back where it was, to within how much that bone's length varied
(the file's lengths are each bone's median).

- Units: centimetres (``unit_m`` 0.01 when reading back), Y up, as Blender's importer expects.
- Rest pose: a T-pose facing +Z (the person's left is +X): spine and neck up, arms out
  sideways, legs down.
- Channels: the root ``Xposition Yposition Zposition Zrotation Xrotation Yrotation``, every
  other joint ``Zrotation Xrotation Yrotation`` (v' = Rz Rx Ry v), degrees. The root and the
  real joints keep zero rotations; each bone's joint turns the rest direction onto the bone by
  the shortest arc (the twist about a bone is not observed by the tracker, so none is invented).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..geometry import rotation_between
from ..skeleton import BONES, JOINTS
from .atomic import atomic_file

__all__ = ["write_bvh", "write_session_bvh", "REST_DIRECTIONS"]

_UP, _DOWN, _LEFT, _RIGHT = (0.0, 1.0, 0.0), (0.0, -1.0, 0.0), (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0)
_HIP = 1 / math.sqrt(2)
# Each bone's direction at rest, from the joint nearer the torso to the farther one (a T-pose
# facing +Z, the person's left +X).
REST_DIRECTIONS = {
    ("torso", "neck"): _UP, ("neck", "head"): _UP,
    ("neck", "left_shoulder"): _LEFT, ("left_shoulder", "left_elbow"): _LEFT, ("left_elbow", "left_hand"): _LEFT,
    ("neck", "right_shoulder"): _RIGHT, ("right_shoulder", "right_elbow"): _RIGHT,
    ("right_elbow", "right_hand"): _RIGHT,
    ("torso", "left_hip"): (_HIP, -_HIP, 0.0), ("left_hip", "left_knee"): _DOWN, ("left_knee", "left_foot"): _DOWN,
    ("torso", "right_hip"): (-_HIP, -_HIP, 0.0), ("right_hip", "right_knee"): _DOWN,
    ("right_knee", "right_foot"): _DOWN,
}
END_SITE_CM = 5.0
ROOT = "torso"


def _tree() -> list[tuple[str, str]]:
    """The bones as (parent, child) from the root outwards (BONES lists head→neck and
    neck→torso from the top; rooted at the torso they run the other way)."""
    edges = {frozenset(b) for b in BONES}
    order, seen, frontier = [], {ROOT}, [ROOT]
    while frontier:
        parent = frontier.pop(0)
        for a, b in BONES:
            for p, c in ((a, b), (b, a)):
                if p == parent and c not in seen and frozenset((p, c)) in edges:
                    order.append((p, c))
                    seen.add(c)
                    frontier.append(c)
    return order


def _rest(parent: str, child: str) -> np.ndarray:
    return np.asarray(REST_DIRECTIONS[(parent, child)], np.float64)


def _zxy_degrees(R: np.ndarray) -> tuple[float, float, float]:
    """(z, x, y) degrees with R = Rz(z) Rx(x) Ry(y)."""
    x = math.asin(max(-1.0, min(1.0, R[2, 1])))
    if abs(R[2, 1]) < 1.0 - 1e-9:
        z = math.atan2(-R[0, 1], R[1, 1])
        y = math.atan2(-R[2, 0], R[2, 2])
    else:  # gimbal lock: z and y turn about the same axis
        z = math.atan2(R[1, 0], R[0, 0])
        y = 0.0
    return math.degrees(z), math.degrees(x), math.degrees(y)


def write_bvh(path, joints_in_world, frame_rate_hz: float) -> Path:
    """Writes ``joints_in_world`` (F, 15, 3) metres, JOINT_NAMES order, F >= 1, to a BVH file at
    ``path`` (atomically) at ``frame_rate_hz``; returns the path."""
    joints = np.asarray(joints_in_world, np.float64)
    if joints.ndim != 3 or joints.shape[1:] != (len(JOINTS), 3) or len(joints) < 1:
        raise ValueError(f"joints_in_world: expected (F, {len(JOINTS)}, 3) with F >= 1, got {joints.shape}")
    if not np.isfinite(joints).all():
        raise ValueError("joints_in_world: expected finite positions, got NaN or infinity")
    rate = float(frame_rate_hz)
    if not (math.isfinite(rate) and 0 < rate <= 1000):
        raise ValueError(f"frame_rate_hz: expected (0, 1000] frames per second, got {frame_rate_hz!r}")
    index = {name: k for k, name in enumerate(JOINTS)}
    bones = _tree()
    lengths = {bone: float(np.median(np.linalg.norm(joints[:, index[bone[1]]] - joints[:, index[bone[0]]], axis=1)))
               for bone in bones}
    children: dict[str, list[tuple[str, str]]] = {}
    for bone in bones:
        children.setdefault(bone[0], []).append(bone)

    lines = ["HIERARCHY", f"ROOT {ROOT}", "{", "  OFFSET 0.000000 0.000000 0.000000",
             "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"]
    channel_order: list[tuple[str, str, str] | None] = []  # per joint after the root: the bone it turns, or None

    def write_joint(name: str, depth: int) -> None:
        pad = "  " * depth
        for parent, child in children.get(name, []):
            lines.extend([f"{pad}JOINT {parent}_to_{child}", f"{pad}{{", f"{pad}  OFFSET 0.000000 0.000000 0.000000",
                          f"{pad}  CHANNELS 3 Zrotation Xrotation Yrotation"])
            channel_order.append((parent, child, "bone"))
            offset = _rest(parent, child) * lengths[(parent, child)] * 100.0 + 0.0  # + 0.0: no "-0.000000"
            lines.extend([f"{pad}  JOINT {child}", f"{pad}  {{",
                          f"{pad}    OFFSET {offset[0]:.6f} {offset[1]:.6f} {offset[2]:.6f}",
                          f"{pad}    CHANNELS 3 Zrotation Xrotation Yrotation"])
            channel_order.append(None)
            if child in children:
                write_joint(child, depth + 2)
            else:
                tip = _rest(parent, child) * END_SITE_CM + 0.0
                lines.extend([f"{pad}    End Site", f"{pad}    {{", f"{pad}      OFFSET {tip[0]:.6f} {tip[1]:.6f} {tip[2]:.6f}",
                              f"{pad}    }}"])
            lines.extend([f"{pad}  }}", f"{pad}}}"])

    write_joint(ROOT, 1)
    lines.append("}")
    lines.extend(["MOTION", f"Frames: {len(joints)}", f"Frame Time: {1.0 / rate:.8f}"])
    for frame in joints:
        values = [*(frame[index[ROOT]] * 100.0), 0.0, 0.0, 0.0]
        turned = {ROOT: np.eye(3)}  # each real joint's global rotation (that of the bone into it)
        for entry in channel_order:
            if entry is None:
                values.extend((0.0, 0.0, 0.0))
                continue
            parent, child, _ = entry
            direction = frame[index[child]] - frame[index[parent]]
            norm = float(np.linalg.norm(direction))
            target = direction / norm if norm > 1e-9 else _rest(parent, child)
            bone_global = rotation_between(_rest(parent, child), target)
            values.extend(_zxy_degrees(turned[parent].T @ bone_global))
            turned[child] = bone_global
        lines.append(" ".join(f"{v:.6f}" for v in values))
    with atomic_file(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    return Path(path)


def write_session_bvh(states: list, folder) -> list[Path]:
    """One BVH per person of a session's ``states`` ([(state_t_ns, {person: (user, joints (15, 3))})],
    in time order) in ``folder`` (created), ``person<id>_<user or no-headset>.bvh``: from the
    person's first state to their last, a state that misses them holding their last pose, at the
    states' median rate. Returns the paths."""
    if len(states) < 2:
        raise ValueError(f"states: expected a session with at least two states, this one has {len(states)}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rate = 1e9 / float(np.median(np.diff([t for t, _ in states])))
    people = sorted({pid for _, present in states for pid in present})
    written = []
    for pid in people:
        seen = [k for k, (_, present) in enumerate(states) if pid in present]
        frames, user, held = [], "", None
        for _, present in states[seen[0]:seen[-1] + 1]:
            if pid in present:
                user, held = present[pid]
            frames.append(held)
        name = f"person{pid}_{user or 'no-headset'}.bvh"
        written.append(write_bvh(folder / name, np.stack(frames), rate))
    return written
