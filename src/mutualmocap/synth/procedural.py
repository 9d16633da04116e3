"""Built-in motion that needs no files: a CMU-style skeleton, standing conversation, random poses.

Three motion sources, all producing :class:`mutualmocap.synth.motion.Motion`:

- :func:`builtin_skeleton`: a human skeleton with the 31 joints (names and hierarchy) of the CMU
  MotionBuilder-friendly BVH, sized from anthropometric fractions of standing height;
- :func:`conversation_motion`: a person standing and talking (weight shifts, gestures, pointing,
  reaching, nodding, head turns, small body turns), keyframed with seeded random variation;
- :func:`random_pose` / :func:`random_poses`: whole-body poses sampled inside documented
  anatomical joint limits (``JOINT_LIMITS``; the table is in ``docs/joint-limits.md``).

Conventions (DESIGN.md): metres, seconds, radians in code (degrees only in the limit table and
the behaviour parameters, which people read); world right-handed, Y up, floor at y = 0.

**Rest pose.** With every local rotation the identity the skeleton stands upright in a T-pose,
as the CMU BVH does: facing +Z, its left side toward +X, legs straight down, arms horizontal
along ±X with palms down and thumbs forward (+Z), the soles on the floor. Every joint frame is
then parallel to the world's, so in any joint's frame X is the body's lateral axis (toward the
left), Y its long axis (up) and Z forward. Behaviours lower the arms from there.

**Euler angles.** A joint's local rotation (parent_from_joint) is written with three intrinsic
rotations about its own axes, ``R = R_a(α) @ R_b(β) @ R_c(γ)``, in one of two orders:

- ``"XZY"`` for joints whose bone runs along Y (spine, neck, head, legs, feet, toes):
  flexion/extension about X first, then ab/adduction (lateral bending) about Z, then axial
  rotation about the bone (Y) — the order Grood & Suntay (1983) and the ISB recommendation
  (Wu et al. 2002) use for the hip and knee;
- ``"YZX"`` for joints whose bone runs along X (clavicle, shoulder, elbow, wrist, fingers):
  horizontal flexion about Y, elevation (or wrist flexion) about Z, then axial rotation
  about the bone (X).

The middle angle of every documented range stays inside (−90°, 90°), so a rotation decomposes
back to the angles it was made from (:func:`euler_angles`). Angles are given for the left side
and the centre line; a right-side joint's rotation is the mirror image ``M @ R @ M`` with
``M = diag(−1, 1, 1)`` (mirroring across the body's sagittal plane), so the same angles mean
the same anatomical motion on both sides.

Example:
    >>> motion = conversation_motion(2.0, frame_rate_hz=30.0, seed=1)
    >>> motion.frame_count, motion.local_rotations.shape
    (61, (61, 31, 3, 3))
    >>> bool(abs(motion.end_site_positions()[0, motion.skeleton.index("Head"), 1] - 1.75) < 0.05)
    True
    >>> poses = random_poses(4, seed=2)
    >>> bool(np.allclose(floor_points_in_world(poses)[..., 1].min(axis=1), 0.0))   # on the floor
    True
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from ..geometry import quaternion_from_rotation, rotation_from_quaternion, slerp
from .motion import Motion, Skeleton

__all__ = [
    "PROPORTIONS",
    "BEHAVIOURS",
    "JOINT_LIMITS",
    "JointLimit",
    "builtin_skeleton",
    "conversation_motion",
    "random_pose",
    "random_poses",
    "euler_rotation",
    "euler_angles",
    "mirror_rotation",
    "floor_points_in_world",
    "limits_table_markdown",
]

# --------------------------------------------------------------------------------------------
# The skeleton
# --------------------------------------------------------------------------------------------

#: Segment lengths as fractions of standing height. The limb lengths and joint heights are
#: Drillis & Contini's (1966), as drawn in Winter, *Biomechanics and Motor Control of Human
#: Movement* (4th ed., 2009), Fig. 4.1: ankle height 0.039 H, knee 0.285 H, hip (greater
#: trochanter) 0.530 H, shoulder 0.818 H; shank 0.246 H, thigh 0.245 H, upper arm 0.186 H,
#: forearm 0.146 H, hand 0.108 H, foot length 0.152 H, shoulder (biacromial) width 0.259 H.
#: The split of the trunk and neck among CMU's joints is ours: the pelvis centre (CMU's Hips)
#: 0.045 H above the hip joints, the base of the neck (Spine1) at 0.800 H so that the shoulder
#: joints sit 0.018 H above it at 0.818 H, the head joint (atlanto-occipital) at 0.900 H and the
#: top of the head at 1.000 H. The hip joint centres are 0.095 H apart (about half the
#: bitrochanteric width 0.191 H of the same figure, since the trochanters lie outside the joints).
PROPORTIONS: dict[str, float] = {
    "ankle_height": 0.039,
    "shank": 0.246,
    "thigh": 0.245,
    "pelvis_above_hip": 0.045,
    "trunk": 0.225,
    "neck": 0.100,
    "head": 0.100,
    "hip_width": 0.095,
    "shoulder_width": 0.259,
    "shoulder_rise": 0.018,
    "upper_arm": 0.186,
    "forearm": 0.146,
    "hand": 0.108,
    "foot_length": 0.152,
}
# The fractions that stack up from the floor to the top of the head; they are normalised to sum
# to 1 so that the standing height is height_m whatever proportions a caller gives.
_VERTICAL = ("ankle_height", "shank", "thigh", "pelvis_above_hip", "trunk", "neck", "head")

# Where the ankle sits over the foot: the heel 0.2 foot lengths behind it, the ball of the foot
# (the toe joint) 0.73 foot lengths from the heel, at 0.3 of the ankle's height.
_ANKLE_FROM_HEEL = 0.20
_BALL_FROM_HEEL = 0.73
_BALL_HEIGHT = 0.30

# The 31 joints of the CMU MotionBuilder-friendly BVH, in its file order, with their parents.
_JOINTS: tuple[tuple[str, str | None], ...] = (
    ("Hips", None),
    ("LHipJoint", "Hips"), ("LeftUpLeg", "LHipJoint"), ("LeftLeg", "LeftUpLeg"),
    ("LeftFoot", "LeftLeg"), ("LeftToeBase", "LeftFoot"),
    ("RHipJoint", "Hips"), ("RightUpLeg", "RHipJoint"), ("RightLeg", "RightUpLeg"),
    ("RightFoot", "RightLeg"), ("RightToeBase", "RightFoot"),
    ("LowerBack", "Hips"), ("Spine", "LowerBack"), ("Spine1", "Spine"),
    ("Neck", "Spine1"), ("Neck1", "Neck"), ("Head", "Neck1"),
    ("LeftShoulder", "Spine1"), ("LeftArm", "LeftShoulder"), ("LeftForeArm", "LeftArm"),
    ("LeftHand", "LeftForeArm"), ("LeftFingerBase", "LeftHand"),
    ("LeftHandIndex1", "LeftFingerBase"), ("LThumb", "LeftHand"),
    ("RightShoulder", "Spine1"), ("RightArm", "RightShoulder"), ("RightForeArm", "RightArm"),
    ("RightHand", "RightForeArm"), ("RightFingerBase", "RightHand"),
    ("RightHandIndex1", "RightFingerBase"), ("RThumb", "RightHand"),
)
_NAMES = tuple(name for name, _ in _JOINTS)
_INDEX = {name: i for i, name in enumerate(_NAMES)}

MIN_HEIGHT_M = 1.0
MAX_HEIGHT_M = 2.3


def _check_height(height_m) -> float:
    try:
        height = float(height_m)
    except (TypeError, ValueError):
        raise ValueError(f"height_m: expected a standing height in metres, got {height_m!r}") from None
    if not (MIN_HEIGHT_M <= height <= MAX_HEIGHT_M):  # also rejects nan
        raise ValueError(f"height_m: expected a standing height in [{MIN_HEIGHT_M}, {MAX_HEIGHT_M}] m, "
                         f"got {height_m!r}")
    return height


def builtin_skeleton(height_m: float = 1.75, *,
                     proportions: Mapping[str, float] | None = None) -> Skeleton:
    """A human skeleton with the 31 joints of the CMU MotionBuilder-friendly BVH.

    Names and hierarchy are those of ``../shared/data/mocap/cmu/*.bvh`` (Hips, LHipJoint,
    LeftUpLeg, …, RThumb), with end sites where CMU has them (toes, index fingers, thumbs, head).
    Segment lengths are :data:`PROPORTIONS` (Drillis & Contini 1966, via Winter 2009) times
    ``height_m``. The rest pose (every local rotation the identity) is a T-pose facing +Z, left
    toward +X, soles on the floor; the root's offset is its rest position (the pelvis centre
    above the origin), so the top of the head (the Head end site) is at ``height_m``.

    height_m: standing height in metres, in [1.0, 2.3].
    proportions: optional overrides of :data:`PROPORTIONS` (fractions of height, each in (0, 1));
        the floor-to-crown fractions are rescaled to sum to 1, keeping the standing height.

    Returns a :class:`Skeleton`: offsets_m (31, 3) and end_sites_m (31, 3) in metres.

    >>> skeleton = builtin_skeleton(1.8)
    >>> skeleton.joint_count, skeleton.names[2], round(float(skeleton.offsets_m[3, 1]), 3)
    (31, 'LeftUpLeg', -0.441)
    """
    height = _check_height(height_m)
    fractions = dict(PROPORTIONS)
    if proportions is not None:
        if not isinstance(proportions, Mapping):
            raise ValueError("proportions: expected a mapping of names to fractions, "
                             f"got {type(proportions).__name__}")
        unknown = sorted(set(proportions) - set(PROPORTIONS))
        if unknown:
            raise ValueError(f"proportions: unknown names {unknown}; expected some of {sorted(PROPORTIONS)}")
        for key, value in proportions.items():
            try:
                fraction = float(value)
            except (TypeError, ValueError):
                fraction = math.nan
            if not 0.0 < fraction < 1.0:
                raise ValueError(f"proportions: {key!r} must be a fraction of height in (0, 1), got {value!r}")
            fractions[key] = fraction
    vertical = sum(fractions[k] for k in _VERTICAL)
    f = {k: v * height / (vertical if k in _VERTICAL else 1.0) for k, v in fractions.items()}  # metres

    hips_height = f["ankle_height"] + f["shank"] + f["thigh"] + f["pelvis_above_hip"]
    ball_forward = (_BALL_FROM_HEEL - _ANKLE_FROM_HEEL) * f["foot_length"]
    toe_forward = (1.0 - _BALL_FROM_HEEL) * f["foot_length"]
    left = {  # offsets of the left side and the centre line; the right side mirrors x
        "Hips": (0.0, hips_height, 0.0),
        "LHipJoint": (0.0, 0.0, 0.0),
        "LeftUpLeg": (f["hip_width"] / 2, -f["pelvis_above_hip"], 0.0),
        "LeftLeg": (0.0, -f["thigh"], 0.0),
        "LeftFoot": (0.0, -f["shank"], 0.0),
        "LeftToeBase": (0.0, -(1.0 - _BALL_HEIGHT) * f["ankle_height"], ball_forward),
        "LowerBack": (0.0, 0.0, 0.0),
        "Spine": (0.0, f["trunk"] / 2, 0.0),
        "Spine1": (0.0, f["trunk"] / 2, 0.0),
        "Neck": (0.0, 0.0, 0.0),
        "Neck1": (0.0, f["neck"] / 2, 0.0),
        "Head": (0.0, f["neck"] / 2, 0.0),
        "LeftShoulder": (0.0, 0.0, 0.0),
        "LeftArm": (f["shoulder_width"] / 2, f["shoulder_rise"], 0.0),
        "LeftForeArm": (f["upper_arm"], 0.0, 0.0),
        "LeftHand": (f["forearm"], 0.0, 0.0),
        "LeftFingerBase": (0.0, 0.0, 0.0),
        "LeftHandIndex1": (0.5 * f["hand"], 0.0, 0.0),
        "LThumb": (0.0, 0.0, 0.0),
    }
    left_ends = {
        "LeftToeBase": (0.0, -_BALL_HEIGHT * f["ankle_height"], toe_forward),
        "Head": (0.0, f["head"], 0.0),
        "LeftHandIndex1": (0.5 * f["hand"], 0.0, 0.0),
        "LThumb": (0.3 * f["hand"], 0.0, 0.3 * f["hand"]),  # thumb forward of a palm-down hand
    }
    offsets = np.zeros((len(_NAMES), 3))
    ends = np.full((len(_NAMES), 3), np.nan)
    for i, name in enumerate(_NAMES):
        source, sign = _left_counterpart(name)
        offsets[i] = left[source]
        offsets[i, 0] *= sign
        if source in left_ends:
            ends[i] = left_ends[source]
            ends[i, 0] *= sign
    parents = tuple(-1 if parent is None else _INDEX[parent] for _, parent in _JOINTS)
    return Skeleton(_NAMES, parents, offsets, ends)


def _left_counterpart(name: str) -> tuple[str, float]:
    """The left-side (or centre) joint a joint mirrors, and the sign of its x."""
    if name.startswith("Right"):
        return "Left" + name[5:], -1.0
    if name in ("RHipJoint", "RThumb"):
        return "L" + name[1:], -1.0
    return name, 1.0


# --------------------------------------------------------------------------------------------
# Rotations
# --------------------------------------------------------------------------------------------

_MIRROR = np.diag([-1.0, 1.0, 1.0])


def _axis_rotation(axis: str, angle_rad) -> np.ndarray:
    """Right-handed rotations about one axis, (..., 3, 3) for angles (...)."""
    a = np.asarray(angle_rad, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    if axis == "X":
        rows = ((one, zero, zero), (zero, c, -s), (zero, s, c))
    elif axis == "Y":
        rows = ((c, zero, s), (zero, one, zero), (-s, zero, c))
    else:
        rows = ((c, -s, zero), (s, c, zero), (zero, zero, one))
    return np.stack([np.stack(row, -1) for row in rows], -2)


_ORDERS = ("XZY", "YZX")


def euler_rotation(order: str, angles_rad) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from intrinsic Euler angles (..., 3) in radians:
    ``R = R_order[0](α) @ R_order[1](β) @ R_order[2](γ)``; ``order`` is "XZY" or "YZX".

    >>> import numpy as np
    >>> R = euler_rotation("XZY", np.radians([30.0, -20.0, 10.0]))
    >>> np.round(np.degrees(euler_angles(R, "XZY")), 6) + 0.0
    array([ 30., -20.,  10.])
    """
    if order not in _ORDERS:
        raise ValueError(f"order: expected one of {list(_ORDERS)}, got {order!r}")
    angles = np.asarray(angles_rad, dtype=np.float64)
    if angles.shape[-1:] != (3,):
        raise ValueError(f"angles_rad: expected shape (..., 3), got {angles.shape}")
    return (_axis_rotation(order[0], angles[..., 0]) @ _axis_rotation(order[1], angles[..., 1])
            @ _axis_rotation(order[2], angles[..., 2]))


def euler_angles(rotation, order: str) -> np.ndarray:
    """The inverse of :func:`euler_rotation`: angles (..., 3) in radians, the middle one in
    [−π/2, π/2] and the others in (−π, π], of rotations (..., 3, 3)."""
    if order not in _ORDERS:
        raise ValueError(f"order: expected one of {list(_ORDERS)}, got {order!r}")
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape[-2:] != (3, 3):
        raise ValueError(f"rotation: expected shape (..., 3, 3), got {r.shape}")
    if order == "XZY":
        # Rx(a) Rz(b) Ry(c): row 0 is (cb cc, -sb, cb sc); column 1 is (-sb, ca cb, sa cb).
        b = np.arcsin(np.clip(-r[..., 0, 1], -1.0, 1.0))
        a = np.arctan2(r[..., 2, 1], r[..., 1, 1])
        c = np.arctan2(r[..., 0, 2], r[..., 0, 0])
    else:
        # Ry(a) Rz(b) Rx(c): row 1 is (sb, cb cc, -cb sc); column 0 is (ca cb, sb, -sa cb).
        b = np.arcsin(np.clip(r[..., 1, 0], -1.0, 1.0))
        a = np.arctan2(-r[..., 2, 0], r[..., 0, 0])
        c = np.arctan2(-r[..., 1, 2], r[..., 1, 1])
    return np.stack([a, b, c], -1)


def mirror_rotation(rotation) -> np.ndarray:
    """``M @ R @ M`` with ``M = diag(−1, 1, 1)``: a left-side joint rotation as the same
    anatomical motion of the right side (and back); (..., 3, 3)."""
    return _MIRROR @ np.asarray(rotation, dtype=np.float64) @ _MIRROR


def _euler_deg(order: str, a: float, b: float, c: float) -> np.ndarray:
    return euler_rotation(order, np.radians([a, b, c]))


# --------------------------------------------------------------------------------------------
# Joint limits
# --------------------------------------------------------------------------------------------

# Sources of the ranges (full references in docs/joint-limits.md).
_AAOS = "AAOS 1965"
_OURS = "ours"


@dataclass(frozen=True)
class JointLimit:
    """The sampled range of one joint: intrinsic Euler ``order`` and, per angle, (min, max) in
    degrees, what it means anatomically, and where the range comes from. ``mirrored``: the
    joint is a right-side one, its rotation is ``mirror_rotation`` of these angles."""

    order: str
    limits_deg: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    meaning: tuple[str, str, str]
    source: str
    mirrored: bool = False


def _left_limits() -> dict[str, JointLimit]:
    # The AAOS ranges (Joint Motion: Method of Measuring and Recording, 1965, as tabulated by
    # Greene & Heckman 1994 and Norkin & White 2016), turned into our angles' signs. The spine
    # and neck ranges are spread evenly over CMU's three joints each.
    third = 1.0 / 3.0
    spine = JointLimit("XZY", ((-25 * third, 80 * third), (-35 * third, 35 * third), (-45 * third, 45 * third)),
                       ("+flexion / -extension (thoracolumbar 80/25, per joint 1/3)",
                        "lateral bending (35 each way, per joint 1/3)",
                        "axial rotation (45 each way, per joint 1/3)"), _AAOS)
    neck = JointLimit("XZY", ((-45 * third, 45 * third), (-45 * third, 45 * third), (-60 * third, 60 * third)),
                      ("+flexion / -extension (cervical 45/45, per joint 1/3)",
                       "lateral bending (45 each way, per joint 1/3)",
                       "axial rotation (60 each way, per joint 1/3)"), _AAOS)
    return {
        "LowerBack": spine, "Spine": spine, "Spine1": spine,
        "Neck": neck, "Neck1": neck, "Head": neck,
        "LeftUpLeg": JointLimit("XZY", ((-120, 30), (-30, 45), (-45, 45)),
                                ("-flexion / +extension (120/30)", "+abduction / -adduction (45/30)",
                                 "-internal / +external rotation (45/45)"), _AAOS),
        "LeftLeg": JointLimit("XZY", ((0, 135), (0, 0), (0, 0)),
                              ("+flexion (0-135; no hyperextension)", "-", "-"), _AAOS),
        "LeftFoot": JointLimit("XZY", ((-20, 50), (-35, 15), (0, 0)),
                               ("+plantarflexion / -dorsiflexion (50/20)",
                                "-inversion / +eversion (35/15)", "-"), _AAOS),
        "LeftToeBase": JointLimit("XZY", ((-70, 45), (0, 0), (0, 0)),
                                  ("+flexion / -extension of the toes (MTP 45/70)", "-", "-"), _AAOS),
        "LeftShoulder": JointLimit("YZX", ((-15, 15), (-5, 20), (0, 0)),
                                   ("-protraction / +retraction of the clavicle",
                                    "+elevation / -depression of the clavicle", "-"), _OURS),
        "LeftArm": JointLimit("YZX", ((-135, 45), (-85, 85), (-90, 70)),
                              ("-horizontal adduction / +horizontal abduction from the T-pose (135/45)",
                               "elevation above horizontal = abduction - 90 (abduction 0-180, kept 5 off the poles)",
                               "+internal / -external rotation (70/90)"), _AAOS),
        "LeftForeArm": JointLimit("YZX", ((-150, 0), (0, 0), (-80, 80)),
                                  ("-flexion of the elbow (0-150; no hyperextension)", "-",
                                   "+pronation / -supination of the forearm (80/80)"), _AAOS),
        "LeftHand": JointLimit("YZX", ((-20, 30), (-80, 70), (0, 0)),
                               ("-radial / +ulnar deviation (20/30)", "-flexion / +extension of the wrist (80/70)",
                                "-"), _AAOS),
        "LeftHandIndex1": JointLimit("YZX", ((0, 0), (-90, 0), (0, 0)),
                                     ("-", "-flexion of the fingers (MCP 0-90)", "-"), _AAOS),
        "LThumb": JointLimit("YZX", ((0, 0), (-50, 0), (0, 0)),
                             ("-", "-flexion of the thumb (MCP 0-50)", "-"), _AAOS),
    }


def _all_limits() -> dict[str, JointLimit]:
    left = _left_limits()
    out: dict[str, JointLimit] = {}
    for name in _NAMES:
        source, sign = _left_counterpart(name)
        if source in left:
            limit = left[source]
            out[name] = JointLimit(limit.order, limit.limits_deg, limit.meaning, limit.source, sign < 0)
    return out


#: Per joint (right-side joints included, marked ``mirrored``), the ranges random poses are
#: sampled from. Joints not listed (Hips, LHipJoint, RHipJoint, the finger bases) keep the
#: identity; the root turns about the vertical only.
JOINT_LIMITS: dict[str, JointLimit] = _all_limits()


def _degrees(value: float) -> str:
    return f"{value:.2f}".rstrip("0").rstrip(".")


def limits_table_markdown() -> str:
    """The rows of ``JOINT_LIMITS`` as a Markdown table (the one in docs/joint-limits.md)."""
    lines = ["| joint | order | angle 1 (deg) | angle 2 (deg) | angle 3 (deg) | source |",
             "|---|---|---|---|---|---|"]
    for name, limit in JOINT_LIMITS.items():
        if limit.mirrored:
            continue
        cells = [f"{_degrees(lo)} to {_degrees(hi)}: {meaning}" if (lo, hi) != (0, 0) else "0"
                 for (lo, hi), meaning in zip(limit.limits_deg, limit.meaning)]
        lines.append(f"| {name} | {limit.order} | " + " | ".join(cells) + f" | {limit.source} |")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
# Checks shared by the sources
# --------------------------------------------------------------------------------------------


def _rest_height_m(skeleton: Skeleton) -> float:
    identity = np.broadcast_to(np.eye(3), (1, skeleton.joint_count, 3, 3))
    rest = Motion(skeleton, 1.0, skeleton.offsets_m[:1], identity)
    points = floor_points_in_world(rest)[0]
    return float(points[:, 1].max() - points[:, 1].min())


def _heel_offsets(skeleton: Skeleton) -> dict[int, np.ndarray]:
    """Heel points in the ankle frames (LeftFoot, RightFoot) of a CMU-named skeleton: under the
    ankle at the height of the rest sole, behind it by the fraction of the foot the heel has."""
    heels: dict[int, np.ndarray] = {}
    for foot, toe in (("LeftFoot", "LeftToeBase"), ("RightFoot", "RightToeBase")):
        if foot not in skeleton.names or toe not in skeleton.names:
            continue
        toe_offset = skeleton.offsets_m[skeleton.index(toe)]
        toe_end = skeleton.end_sites_m[skeleton.index(toe)]
        drop = -toe_offset[1] - (toe_end[1] if np.all(np.isfinite(toe_end)) else 0.0)
        back = toe_offset[2] * _ANKLE_FROM_HEEL / (_BALL_FROM_HEEL - _ANKLE_FROM_HEEL)
        heels[skeleton.index(foot)] = np.array([0.0, -drop, -back])
    return heels


def floor_points_in_world(motion: Motion) -> np.ndarray:
    """(F, P, 3) the skeleton points that must not go below the floor: every joint, every end
    site, and a heel point under each ankle (the skeleton has no heel joint), in metres."""
    frames = motion.world_from_joints()
    rotations, positions = frames[..., :3, :3], frames[..., :3, 3]
    ends = motion.skeleton.end_sites_m
    has_end = np.all(np.isfinite(ends), axis=1)
    parts = [positions, positions[:, has_end] + np.einsum("fjab,jb->fja", rotations[:, has_end], ends[has_end])]
    for joint, heel in _heel_offsets(motion.skeleton).items():
        parts.append((positions[:, joint] + rotations[:, joint] @ heel)[:, None])
    return np.concatenate(parts, axis=1)


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points (..., 3) from segments a-b (..., 3)."""
    ab = b - a
    t = np.clip(np.sum((points - a) * ab, -1) / np.maximum(np.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[..., None] * ab), axis=-1)


# Radii of the capsules arm points must stay out of, as fractions of height: the torso (its axis
# from the pelvis centre through the spine to mid-neck; chest half-depth and waist half-width are
# about 0.06-0.09 H) and the thighs.
_TORSO_RADIUS = 0.07
_THIGH_RADIUS = 0.04


def _arm_collisions(motion: Motion, height_m: float) -> np.ndarray:
    """(F,) True where an elbow, wrist or fingertip is inside the torso or a thigh capsule."""
    s = motion.skeleton
    frames = motion.world_from_joints()
    p = frames[..., :3, 3]
    axis = [p[:, s.index(n)] for n in ("Hips", "Spine", "Spine1", "Neck1")]
    bad = np.zeros(motion.frame_count, dtype=bool)
    for side in ("Left", "Right"):
        tip_joint = s.index(side + "HandIndex1")
        tip = p[:, tip_joint] + frames[:, tip_joint, :3, :3] @ np.nan_to_num(s.end_sites_m[tip_joint])
        points = [p[:, s.index(side + "ForeArm")], p[:, s.index(side + "Hand")], tip]
        for point in points:
            for a, b in zip(axis[:-1], axis[1:]):
                bad |= _segment_distance(point, a, b) < _TORSO_RADIUS * height_m
            for leg in ("Left", "Right"):
                hip, knee = p[:, s.index(leg + "UpLeg")], p[:, s.index(leg + "Leg")]
                bad |= _segment_distance(point, hip, knee) < _THIGH_RADIUS * height_m
    return bad


# --------------------------------------------------------------------------------------------
# Random poses
# --------------------------------------------------------------------------------------------

_ARM_JOINTS = ("LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftHandIndex1", "LThumb",
               "RightShoulder", "RightArm", "RightForeArm", "RightHand", "RightHandIndex1", "RThumb")


def _sample_joints(rng: np.random.Generator, count: int, names: Iterable[str], rotations: np.ndarray,
                   skeleton: Skeleton) -> None:
    """Fill rotations (count, J, 3, 3) of joints ``names`` with angles uniform in their limits."""
    for name in names:
        limit = JOINT_LIMITS[name]
        lo = np.radians([r[0] for r in limit.limits_deg])
        hi = np.radians([r[1] for r in limit.limits_deg])
        angles = lo + (hi - lo) * rng.random((count, 3))
        rotation = euler_rotation(limit.order, angles)
        rotations[:, skeleton.index(name)] = mirror_rotation(rotation) if limit.mirrored else rotation


def _random_rotations(rng: np.random.Generator, count: int, skeleton: Skeleton) -> np.ndarray:
    missing = [n for n in JOINT_LIMITS if n not in skeleton.names]
    if missing:
        raise ValueError(f"skeleton: expected the CMU MotionBuilder joint names; it lacks {missing}")
    rotations = np.broadcast_to(np.eye(3), (count, skeleton.joint_count, 3, 3)).copy()
    yaw = rng.uniform(-math.pi, math.pi, count)
    rotations[:, 0] = _axis_rotation("Y", yaw)
    _sample_joints(rng, count, JOINT_LIMITS, rotations, skeleton)
    # Arms that pass through the torso or a thigh are drawn again (rejection sampling keeps the
    # accepted angles uniform within the limits and outside the body).
    height = _rest_height_m(skeleton)
    zeros = np.zeros((count, 3))
    bad = _arm_collisions(Motion(skeleton, 1.0, zeros, rotations), height)
    for _ in range(100):
        if not bad.any():
            break
        rows = np.flatnonzero(bad)
        redo = rotations[rows]
        _sample_joints(rng, rows.size, _ARM_JOINTS, redo, skeleton)
        rotations[rows] = redo
        bad[rows] = _arm_collisions(Motion(skeleton, 1.0, zeros[rows], redo), height)
    if bad.any():  # practically never: fall back to the T-pose's arms, which touch nothing
        for name in _ARM_JOINTS:
            rotations[np.flatnonzero(bad), skeleton.index(name)] = np.eye(3)
    return rotations


def random_pose(rng: np.random.Generator, skeleton: Skeleton | None = None) -> np.ndarray:
    """One random whole-body pose: (J, 3, 3) local rotations (parent_from_joint).

    Every joint of :data:`JOINT_LIMITS` gets Euler angles drawn uniformly within its limits (in
    its documented order; right-side joints mirrored); the root turns uniformly about the
    vertical; the other joints keep the identity. Arms whose elbow, wrist or fingertip would lie
    inside the torso or a thigh are drawn again. The angles are relative to the built-in rest
    pose (T-pose, legs straight down): a ``skeleton`` from elsewhere must use the CMU
    MotionBuilder names, and the angles mean the same only if its rest pose is that T-pose.

    rng: a ``numpy.random.Generator`` (its state advances).
    skeleton: defaults to :func:`builtin_skeleton` ().

    >>> import numpy as np
    >>> pose = random_pose(np.random.default_rng(0))
    >>> pose.shape, bool(np.allclose(pose @ pose.transpose(0, 2, 1), np.eye(3)))
    ((31, 3, 3), True)
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng: expected a numpy.random.Generator (np.random.default_rng(seed)), "
                        f"got {type(rng).__name__}")
    if skeleton is None:
        skeleton = builtin_skeleton()
    elif not isinstance(skeleton, Skeleton):
        raise TypeError(f"skeleton: expected a mutualmocap Skeleton, got {type(skeleton).__name__}")
    return _random_rotations(rng, 1, skeleton)[0]


def _check_seed(seed) -> int:
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
    return int(seed)


def random_poses(count: int, *, seed: int = 0, height_m: float = 1.75) -> Motion:
    """``count`` independent random poses (:func:`random_pose`) of :func:`builtin_skeleton`
    (``height_m``), each placed at the origin with its lowest point (joints, end sites, heels:
    :func:`floor_points_in_world`) on the floor, as the frames of one :class:`Motion`.

    The frames are unrelated poses, not a motion: the frame rate is a placeholder 1 Hz.
    count: in [1, 1_000_000]. seed: a non-negative integer; the same seed gives the same poses.

    >>> poses = random_poses(3, seed=7)
    >>> poses.frame_count, poses.local_rotations.shape
    (3, (3, 31, 3, 3))
    """
    integer = isinstance(count, (int, np.integer)) and not isinstance(count, (bool, np.bool_))
    if not integer or not 1 <= count <= 1_000_000:
        raise ValueError(f"count: expected an integer in [1, 1000000], got {count!r}")
    skeleton = builtin_skeleton(height_m)
    rng = np.random.default_rng(_check_seed(seed))
    rotations = _random_rotations(rng, int(count), skeleton)
    at_origin = Motion(skeleton, 1.0, np.zeros((count, 3)), rotations)
    lowest = floor_points_in_world(at_origin)[..., 1].min(axis=1)
    roots = np.zeros((count, 3))
    roots[:, 1] = -lowest
    return Motion(skeleton, 1.0, roots, rotations)


# --------------------------------------------------------------------------------------------
# Conversation
# --------------------------------------------------------------------------------------------

#: The named behaviours and the body part ("channel") each one moves. Behaviours of one channel
#: follow each other; different channels overlap (a person nods while gesturing).
BEHAVIOURS: dict[str, str] = {
    "weight_shift": "body",
    "body_turn": "body",
    "gesturing": "arms",
    "pointing": "arms",
    "reaching": "arms",
    "nodding": "head",
    "head_turn": "head",
}
_CHANNELS = ("body", "arms", "head")

MAX_SECONDS = 3600.0
_MIN_KNEE = math.radians(4.0)  # the straightest a standing knee gets
MAX_RATE_HZ = 1000.0


def _minimum_jerk(u: np.ndarray) -> np.ndarray:
    """Easing from 0 to 1 with zero velocity and acceleration at both ends: the minimum-jerk
    profile 10u³ − 15u⁴ + 6u⁵ of point-to-point arm movements (Flash & Hogan 1985)."""
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


class _Track:
    """Keyframes of one channel: times, per-joint rotation factors, a root shift (body frame)."""

    def __init__(self, neutral: dict[str, np.ndarray]) -> None:
        self.neutral = neutral
        self.times: list[float] = [0.0]
        self.poses: list[dict[str, np.ndarray]] = [neutral]
        self.shifts: list[np.ndarray] = [np.zeros(3)]

    def key(self, time_s: float, pose: dict[str, np.ndarray] | None = None, shift=None) -> None:
        # keyframes must advance; behaviours only ever add durations > 0 to the clock
        self.times.append(time_s)
        self.poses.append(self.neutral if pose is None else {**self.neutral, **pose})
        self.shifts.append(np.zeros(3) if shift is None else np.asarray(shift, dtype=np.float64))

    def sample(self, t: np.ndarray, joint_count: int) -> tuple[np.ndarray, np.ndarray]:
        """(F, J, 3, 3) rotation factors and (F, 3) root shifts at times t, by slerp (and linear
        mixing of shifts) between keyframes with minimum-jerk easing."""
        times = np.asarray(self.times)
        keys = np.broadcast_to(np.eye(3), (len(times), joint_count, 3, 3)).copy()
        for k, pose in enumerate(self.poses):
            for name, rotation in pose.items():
                keys[k, _INDEX[name]] = rotation
        quaternions = quaternion_from_rotation(keys)
        shifts = np.asarray(self.shifts)
        k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
        span = np.maximum(times[k + 1] - times[k], 1e-9)
        u = np.clip((t - times[k]) / span, 0.0, 1.0)
        w = _minimum_jerk(u)
        mixed = slerp(quaternions[k], quaternions[k + 1], w[:, None])
        root_shift = (1.0 - w)[:, None] * shifts[k] + w[:, None] * shifts[k + 1]
        return rotation_from_quaternion(mixed), root_shift


def _arm(side: str, flex: float, abd: float, rot: float, elbow: float, pron: float,
         wrist_flex: float = 0.0, wrist_dev: float = 0.0, fingers: float = 20.0) -> dict[str, np.ndarray]:
    """An arm pose in anatomical degrees measured from the arm hanging at the side (palm facing
    the thigh): shoulder flexion (forward), abduction (outward), internal rotation; elbow
    flexion; forearm pronation (0: thumb forward); wrist flexion and radial deviation; finger
    flexion. Returns local rotations of that side's arm joints."""
    # The shoulder's rotation: anatomical angles on the hanging arm, whose T-pose bone (+X) is
    # first brought down by Rz(−90°). Elbow and hand use the YZX angles of JOINT_LIMITS.
    shoulder = _euler_deg("XZY", -flex, abd, -rot) @ _axis_rotation("Z", -math.pi / 2)
    pose = {
        "LeftArm": shoulder,
        "LeftForeArm": _euler_deg("YZX", -elbow, 0.0, pron),
        "LeftHand": _euler_deg("YZX", -wrist_dev, -wrist_flex, 0.0),
        "LeftHandIndex1": _euler_deg("YZX", 0.0, -fingers, 0.0),
        "LThumb": _euler_deg("YZX", 0.0, -0.5 * fingers, 0.0),
    }
    if side == "L":
        return pose
    return {_mirror_name(name): mirror_rotation(r) for name, r in pose.items()}


def _mirror_name(name: str) -> str:
    if name.startswith("Left"):
        return "Right" + name[4:]
    return "R" + name[1:]  # LThumb, LHipJoint


def _spread(names: tuple[str, ...], flex: float, lateral: float, twist: float) -> dict[str, np.ndarray]:
    """A bend (degrees: flexion, lateral bending toward the right, axial twist to the left)
    spread evenly over a chain of XZY joints."""
    n = len(names)
    rotation = _euler_deg("XZY", flex / n, lateral / n, twist / n)
    return {name: rotation for name in names}


_SPINE = ("LowerBack", "Spine", "Spine1")
_NECK = ("Neck", "Neck1", "Head")


def _relaxed_arms(rng: np.random.Generator) -> dict[str, np.ndarray]:
    pose: dict[str, np.ndarray] = {}
    for side in "LR":
        pose.update(_arm(side, flex=rng.uniform(0, 8), abd=rng.uniform(8, 13), rot=rng.uniform(0, 10),
                         elbow=rng.uniform(10, 20), pron=rng.uniform(-5, 15), fingers=rng.uniform(15, 30)))
    return pose


def _which_hands(rng: np.random.Generator, both_probability: float) -> str:
    if rng.random() < both_probability:
        return "LR"
    return "L" if rng.random() < 0.5 else "R"


def _gesturing(track: _Track, t: float, rng: np.random.Generator) -> float:
    """Talking gestures: hand(s) up in front of the belly, a few beats, back down."""
    hands = _which_hands(rng, 0.3)
    base = dict(flex=rng.uniform(15, 35), abd=rng.uniform(10, 20), rot=rng.uniform(10, 30),
                elbow=rng.uniform(75, 100), pron=rng.uniform(-50, -10), wrist_flex=-rng.uniform(0, 15))

    def pose(variation: float) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for side in hands:
            out.update(_arm(side, flex=base["flex"] + 4 * variation, abd=base["abd"], rot=base["rot"],
                            elbow=base["elbow"] + 10 * variation, pron=base["pron"] - 10 * variation,
                            wrist_flex=base["wrist_flex"] + 8 * variation, fingers=15.0))
        return out

    t += rng.uniform(0.7, 1.0)
    track.key(t, pose(0.0))
    for beat in range(int(rng.integers(2, 7))):
        t += rng.uniform(0.3, 0.55)
        track.key(t, pose(rng.uniform(0.5, 1.0) * (1 if beat % 2 == 0 else -1)))
    t += rng.uniform(0.3, 0.5)
    track.key(t, pose(0.0))
    t += rng.uniform(0.6, 0.9)
    track.key(t)
    return t


def _pointing(track: _Track, t: float, rng: np.random.Generator) -> float:
    """One arm raised forward, nearly straight, pointing at something in front."""
    side = "L" if rng.random() < 0.5 else "R"
    pose = _arm(side, flex=rng.uniform(70, 95), abd=rng.uniform(-10, 25), rot=rng.uniform(-10, 10),
                elbow=rng.uniform(5, 15), pron=rng.uniform(40, 80), wrist_flex=0.0, fingers=5.0)
    t += rng.uniform(0.8, 1.1)
    track.key(t, pose)
    t += rng.uniform(0.8, 1.6)
    track.key(t, pose)
    t += rng.uniform(0.8, 1.1)
    track.key(t)
    return t


def _reaching(track: _Track, t: float, rng: np.random.Generator) -> float:
    """Reaching forward (to take or hand over something): arm(s) forward at chest-to-waist
    height, the trunk leaning in a little."""
    hands = _which_hands(rng, 0.3)
    pose = _spread(_SPINE, rng.uniform(6, 12), 0.0, 0.0)
    for side in hands:
        pose.update(_arm(side, flex=rng.uniform(50, 70), abd=rng.uniform(0, 10), rot=rng.uniform(0, 15),
                         elbow=rng.uniform(10, 30), pron=rng.uniform(30, 60), wrist_flex=-10.0,
                         fingers=rng.uniform(20, 40)))
    t += rng.uniform(0.7, 1.0)
    track.key(t, pose)
    t += rng.uniform(0.6, 1.2)
    track.key(t, pose)
    t += rng.uniform(0.7, 1.0)
    track.key(t)
    return t


def _nodding(track: _Track, t: float, rng: np.random.Generator) -> float:
    """A few nods: the head pitches down and back up, the amplitude fading."""
    amplitude = rng.uniform(6, 14)
    half_period = rng.uniform(0.18, 0.3)
    for nod in range(int(rng.integers(2, 5))):
        size = amplitude * (1.0 - 0.15 * nod)
        t += half_period
        track.key(t, _spread(("Neck1", "Head"), size, 0.0, 0.0))
        t += half_period
        track.key(t, _spread(("Neck1", "Head"), -0.2 * size, 0.0, 0.0))
    t += half_period
    track.key(t)
    return t


def _head_turn(track: _Track, t: float, rng: np.random.Generator) -> float:
    """The head turns to one side (to look at someone or something), holds, and comes back."""
    yaw = rng.uniform(15, 40) * (1 if rng.random() < 0.5 else -1)
    pose = _spread(_NECK, rng.uniform(-5, 5), 0.0, yaw)
    t += rng.uniform(0.4, 0.7)
    track.key(t, pose)
    t += rng.uniform(0.8, 2.0)
    track.key(t, pose)
    t += rng.uniform(0.5, 0.8)
    track.key(t)
    return t


def _weight_shift(track: _Track, t: float, rng: np.random.Generator, height: float) -> float:
    """The pelvis moves a few cm over one foot and tilts down on the other side; the lower back
    bends back so the chest stays upright. The legs follow by inverse kinematics."""
    sign = 1.0 if rng.random() < 0.5 else -1.0  # +1: weight onto the left foot (+X)
    shift = np.array([sign * rng.uniform(0.010, 0.020) * height, 0.0, rng.uniform(-0.004, 0.004) * height])
    tilt = sign * rng.uniform(1.5, 3.0)
    pose = {"Hips": _axis_rotation("Z", math.radians(tilt)),
            "LowerBack": _axis_rotation("Z", math.radians(-tilt))}
    t += rng.uniform(0.8, 1.4)
    track.key(t, pose, shift)
    t += rng.uniform(1.0, 3.0)
    track.key(t, pose, shift)
    t += rng.uniform(0.8, 1.4)
    track.key(t)
    return t


def _body_turn(track: _Track, t: float, rng: np.random.Generator) -> float:
    """The upper body turns a little toward one side (the feet stay): a twist of the spine."""
    pose = _spread(_SPINE, rng.uniform(-2, 3), 0.0, rng.uniform(8, 20) * (1 if rng.random() < 0.5 else -1))
    t += rng.uniform(0.7, 1.2)
    track.key(t, pose)
    t += rng.uniform(1.0, 2.5)
    track.key(t, pose)
    t += rng.uniform(0.7, 1.2)
    track.key(t)
    return t


def _check_behaviours(behaviours) -> tuple[str, ...]:
    if behaviours is None:
        return tuple(BEHAVIOURS)
    if isinstance(behaviours, str):
        behaviours = (behaviours,)
    try:
        names = tuple(behaviours)
    except TypeError:
        raise ValueError(f"behaviours: expected a collection of names from {list(BEHAVIOURS)}, "
                         f"got {behaviours!r}") from None
    unknown = [n for n in names if n not in BEHAVIOURS]
    if unknown:
        raise ValueError(f"behaviours: unknown {unknown}; valid behaviours are {list(BEHAVIOURS)}")
    return tuple(dict.fromkeys(names))


def _leg_ik(d: np.ndarray, thigh: float, shank: float) -> tuple[np.ndarray, np.ndarray]:
    """Hip rotations (F, 3, 3) and knee flexions (F,) that put the ankle at d (F, 3), the
    ankle in the hip's parent frame, knee pointing forward (analytic two-bone IK)."""
    length = np.linalg.norm(d, axis=1)
    cos_knee = (length ** 2 - thigh ** 2 - shank ** 2) / (2.0 * thigh * shank)
    knee = np.arccos(np.clip(cos_knee, -1.0, 1.0))  # 0 when out of reach: the leg goes straight
    # In the leg's plane the bent leg's ankle lies behind straight down by delta; turning the
    # thigh forward by delta brings it back under the hip, knee forward.
    delta = np.arctan2(shank * np.sin(knee), thigh + shank * np.cos(knee))
    bend = _axis_rotation("X", -delta)
    # then the smallest rotation taking straight down (-Y) to the ankle's direction
    down = np.array([0.0, -1.0, 0.0])
    target = d / length[:, None]
    axis = np.cross(down, target)
    sin = np.linalg.norm(axis, axis=1)
    cos = target @ down
    unit = axis / np.maximum(sin, 1e-12)[:, None]
    k = np.zeros((len(d), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -unit[:, 2], unit[:, 1], -unit[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = unit[:, 2], -unit[:, 1], unit[:, 0]
    angle = np.arctan2(sin, cos)[:, None, None]
    align = np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)
    return align @ bend, knee


def conversation_motion(seconds: float, *, frame_rate_hz: float = 60.0, seed: int = 0,
                        height_m: float = 1.75, facing_rad: float = 0.0, position_m=(0.0, 0.0, 0.0),
                        behaviours: Iterable[str] | None = None) -> Motion:
    """A person standing in a conversation, on :func:`builtin_skeleton` (``height_m``).

    Three channels run at once, each a sequence of behaviours (:data:`BEHAVIOURS`) separated by
    pauses of 0.3-1.5 s: the body (``weight_shift``, ``body_turn``), the arms (``gesturing``,
    ``pointing``, ``reaching``) and the head (``nodding``, ``head_turn``). Each channel first
    plays each of its behaviours once in a random order, then random ones. Amplitudes, timings
    and which hand are drawn from ``numpy.random.default_rng(seed)`` (the parameters are in
    docs/joint-limits.md); keyframes are joined by slerp with minimum-jerk easing, so motion
    starts and stops smoothly, and a slow breathing sway runs underneath. The feet stay planted:
    the pelvis moves only by weight shifts of 1.75-3.5 % of height and the legs follow by
    two-bone inverse kinematics, the feet flat on the floor.

    seconds: duration, in (0, 3600]; the motion has round(seconds · frame_rate_hz) + 1 frames.
    frame_rate_hz: in (0, 1000].
    seed: a non-negative integer; the same arguments give identical motion.
    facing_rad: the heading, a turn about +Y from facing +Z.
    position_m: (3,) the floor point midway between the feet (its y is the floor's height).
    behaviours: names from :data:`BEHAVIOURS` to use (default all; an empty list: standing and
        breathing only). A behaviour appears only if the motion is long enough to reach it:
        about 8 s let every channel play each of its behaviours once.

    Returns a :class:`Motion`: root_positions_m (F, 3), local_rotations (F, 31, 3, 3).

    >>> motion = conversation_motion(1.0, frame_rate_hz=30.0, behaviours=["nodding"])
    >>> motion.frame_count, motion.skeleton.names[16]
    (31, 'Head')
    """
    try:
        duration = float(seconds)
    except (TypeError, ValueError):
        duration = math.nan
    if not 0.0 < duration <= MAX_SECONDS:
        raise ValueError(f"seconds: expected a duration in (0, {MAX_SECONDS:g}] s, got {seconds!r}")
    try:
        rate = float(frame_rate_hz)
    except (TypeError, ValueError):
        rate = math.nan
    if not 0.0 < rate <= MAX_RATE_HZ:
        raise ValueError(f"frame_rate_hz: expected a rate in (0, {MAX_RATE_HZ:g}] Hz, got {frame_rate_hz!r}")
    seed = _check_seed(seed)
    height = _check_height(height_m)
    try:
        facing = float(facing_rad)
    except (TypeError, ValueError):
        facing = math.nan
    if not math.isfinite(facing):
        raise ValueError(f"facing_rad: expected a finite angle in radians, got {facing_rad!r}")
    try:
        origin = np.asarray(position_m, dtype=np.float64)
    except (TypeError, ValueError):
        origin = np.full(1, np.nan)
    if origin.shape != (3,) or not np.all(np.isfinite(origin)):
        raise ValueError(f"position_m: expected a finite (3,) point in metres, got {position_m!r}")
    wanted = _check_behaviours(behaviours)

    skeleton = builtin_skeleton(height)
    rng = np.random.default_rng(seed)
    joints = skeleton.joint_count
    frame_count = int(round(duration * rate)) + 1
    t = np.arange(frame_count) / rate

    # The stance, drawn first so that it does not depend on which behaviours are asked for.
    stance_half_width = rng.uniform(0.055, 0.070) * height
    toe_out = math.radians(rng.uniform(4.0, 10.0))
    knee_soft = math.radians(rng.uniform(6.0, 12.0))  # knees never locked straight
    breath_period = rng.uniform(3.5, 5.0)
    breath_phase = rng.uniform(0.0, 2.0 * math.pi)
    relaxed = _relaxed_arms(rng)

    tracks = {"body": _Track({}), "arms": _Track(relaxed), "head": _Track({})}
    makers = {
        "weight_shift": lambda track, t0, r: _weight_shift(track, t0, r, height),
        "body_turn": _body_turn, "gesturing": _gesturing, "pointing": _pointing,
        "reaching": _reaching, "nodding": _nodding, "head_turn": _head_turn,
    }
    for channel in _CHANNELS:
        # each channel draws from its own generator, so the channels do not shift one another
        channel_rng = np.random.default_rng([seed, _CHANNELS.index(channel)])
        names = [n for n in BEHAVIOURS if BEHAVIOURS[n] == channel and n in wanted]
        track = tracks[channel]
        clock = channel_rng.uniform(0.0, 0.8)
        queue = list(channel_rng.permutation(names)) if names else []
        while names and clock < duration:
            name = str(queue.pop(0)) if queue else str(channel_rng.choice(names))
            track.key(clock)  # hold the neutral pose until the behaviour starts
            clock = makers[name](track, clock, channel_rng)
            clock += channel_rng.uniform(0.3, 1.5)
        track.key(max(clock, duration) + 1.0)

    rotations = np.broadcast_to(np.eye(3), (frame_count, joints, 3, 3)).copy()
    root_shift = np.zeros((frame_count, 3))
    for channel in _CHANNELS:
        factors, shift = tracks[channel].sample(t, joints)
        rotations = rotations @ factors
        root_shift += shift
    # breathing: the chest rises and the upper spine extends slightly, a slow sine
    breath = math.radians(0.8) * np.sin(2.0 * math.pi * t / breath_period + breath_phase)
    rotations[:, _INDEX["Spine1"]] = rotations[:, _INDEX["Spine1"]] @ _axis_rotation("X", -breath)

    # Root: heading, pelvis over the feet at the height that gives soft knees, plus the shift.
    heading = _axis_rotation("Y", facing)
    thigh = -skeleton.offsets_m[_INDEX["LeftLeg"], 1]
    shank = -skeleton.offsets_m[_INDEX["LeftFoot"], 1]
    hip_offset = skeleton.offsets_m[_INDEX["LeftUpLeg"]]
    toe = _INDEX["LeftToeBase"]
    ankle_height = -skeleton.offsets_m[toe, 1] - skeleton.end_sites_m[toe, 1]
    reach = math.sqrt(thigh ** 2 + shank ** 2 + 2.0 * thigh * shank * math.cos(knee_soft))
    sideways = stance_half_width - hip_offset[0]
    hips_height = ankle_height + math.sqrt(reach ** 2 - sideways ** 2) - hip_offset[1]
    root_in_body = root_shift + np.array([0.0, hips_height, 0.0])
    roots = origin + root_in_body @ heading.T
    world_from_hips = heading @ rotations[:, 0]
    rotations[:, 0] = world_from_hips

    # A weight shift moves the other hip away from its foot: lower the pelvis where needed so
    # that no knee straightens beyond _MIN_KNEE (a straight leg could not keep its foot down).
    sides = (("Left", 1.0), ("Right", -1.0))
    ankles_in_world = {side: origin + heading @ np.array([sign * stance_half_width, ankle_height, 0.0])
                       for side, sign in sides}
    longest = math.sqrt(thigh ** 2 + shank ** 2 + 2.0 * thigh * shank * math.cos(_MIN_KNEE))
    drop = np.zeros(frame_count)
    for side, _ in sides:
        hip_in_world = roots + world_from_hips @ skeleton.offsets_m[_INDEX[side + "UpLeg"]]
        apart = hip_in_world - ankles_in_world[side]
        across = np.hypot(apart[:, 0], apart[:, 2])
        drop = np.maximum(drop, apart[:, 1] - np.sqrt(longest ** 2 - across ** 2))
    roots[:, 1] -= np.maximum(drop, 0.0)

    # Legs: the ankles stay where they stand, the feet flat and turned out a little.
    for side, sign in sides:
        up, knee_joint, foot = _INDEX[side + "UpLeg"], _INDEX[side + "Leg"], _INDEX[side + "Foot"]
        offset = skeleton.offsets_m[up]
        hip_in_world = roots + world_from_hips @ offset
        ankle_in_world = ankles_in_world[side]
        d = np.einsum("fba,fb->fa", world_from_hips, ankle_in_world - hip_in_world)  # in the Hips frame
        hip_rotation, knee = _leg_ik(d, thigh, shank)
        rotations[:, up] = hip_rotation
        rotations[:, knee_joint] = _axis_rotation("X", knee)
        world_from_foot = heading @ _axis_rotation("Y", sign * toe_out)
        world_from_shank = world_from_hips @ hip_rotation @ rotations[:, knee_joint]
        rotations[:, foot] = np.swapaxes(world_from_shank, 1, 2) @ world_from_foot
    return Motion(skeleton, rate, roots, rotations)
