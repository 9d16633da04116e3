"""Body-part labels for a Shotton-style body tracker, and the joint each part votes for.

A per-pixel body-part classifier (Shotton et al., "Real-time human pose recognition in parts
from single depth images", CVPR 2011) labels every foreground pixel with one of a few dozen
parts chosen so that each tracker joint is surrounded by parts that pin it down; the joint is
then found by mean shift over the 3-D points of the part(s) that vote for it.

``PARTS`` is the label table: a label is an index into it (stored as ``uint8``). Index 0,
``"background"``, is reserved for "not a person" (floor, walls, nothing measured); body
parts are 1 … ``len(PARTS) - 1``. Sides are the person's own: ``left_*`` is the person's
left, which in the rest pose of :mod:`mutualmocap.synth.makehuman` (facing +Z, Y up) is +X.

Parts (33, as in Shotton et al.'s 31 with hips added and the wrist/ankle regions kept):
four head quarters (upper = above the eyes), the neck, four torso quarters (upper = above the
``torso`` joint), and per side the shoulder, upper arm, elbow, forearm, wrist, hand, hip,
thigh, knee, shin, ankle and foot.

``PART_TO_JOINT`` maps every body part (not the background) to the one tracker joint of
:data:`mutualmocap.skeleton.JOINTS` whose proposal its pixels vote for. Joint regions vote for
their joint (``left_elbow`` → ``left_elbow``); a limb segment votes for its proximal joint
(upper arm → shoulder, forearm → elbow, thigh → hip, shin → knee); wrist and hand vote for
the hand, ankle and foot for the foot; the head quarters for ``head``, the neck for ``neck``
and the torso quarters for ``torso``. Every one of the 15 joints has at least one part.

>>> from mutualmocap.parts import PARTS, PART_INDEX, PART_TO_JOINT, parts_for_joint
>>> PARTS[0], len(PARTS)
('background', 34)
>>> PART_INDEX["left_forearm"], PART_TO_JOINT["left_forearm"]
(12, 'left_elbow')
>>> parts_for_joint("left_hand")
('left_wrist', 'left_hand')
"""

from __future__ import annotations

from .skeleton import JOINTS

__all__ = ["BACKGROUND", "PARTS", "PART_INDEX", "PART_TO_JOINT", "JOINT_PARTS", "JOINT_SURFACE_PARTS",
           "parts_for_joint"]

BACKGROUND = 0  # the label of pixels that are not a person

PARTS: tuple[str, ...] = (
    "background",
    "head_upper_left",
    "head_upper_right",
    "head_lower_left",
    "head_lower_right",
    "neck",
    "left_shoulder",
    "right_shoulder",
    "left_upper_arm",
    "right_upper_arm",
    "left_elbow",
    "right_elbow",
    "left_forearm",
    "right_forearm",
    "left_wrist",
    "right_wrist",
    "left_hand",
    "right_hand",
    "torso_upper_left",
    "torso_upper_right",
    "torso_lower_left",
    "torso_lower_right",
    "left_hip",
    "right_hip",
    "left_thigh",
    "right_thigh",
    "left_knee",
    "right_knee",
    "left_shin",
    "right_shin",
    "left_ankle",
    "right_ankle",
    "left_foot",
    "right_foot",
)
PART_INDEX: dict[str, int] = {name: i for i, name in enumerate(PARTS)}

PART_TO_JOINT: dict[str, str] = {
    "head_upper_left": "head",
    "head_upper_right": "head",
    "head_lower_left": "head",
    "head_lower_right": "head",
    "neck": "neck",
    "torso_upper_left": "torso",
    "torso_upper_right": "torso",
    "torso_lower_left": "torso",
    "torso_lower_right": "torso",
}
for _side in ("left", "right"):
    PART_TO_JOINT.update({
        f"{_side}_shoulder": f"{_side}_shoulder",
        f"{_side}_upper_arm": f"{_side}_shoulder",
        f"{_side}_elbow": f"{_side}_elbow",
        f"{_side}_forearm": f"{_side}_elbow",
        f"{_side}_wrist": f"{_side}_hand",
        f"{_side}_hand": f"{_side}_hand",
        f"{_side}_hip": f"{_side}_hip",
        f"{_side}_thigh": f"{_side}_hip",
        f"{_side}_knee": f"{_side}_knee",
        f"{_side}_shin": f"{_side}_knee",
        f"{_side}_ankle": f"{_side}_foot",
        f"{_side}_foot": f"{_side}_foot",
    })
del _side
PART_TO_JOINT = {part: PART_TO_JOINT[part] for part in PARTS[1:]}  # in label order

# For each tracker joint, the parts that vote for it, in label order.
JOINT_PARTS: dict[str, tuple[str, ...]] = {
    joint: tuple(p for p in PARTS[1:] if PART_TO_JOINT[p] == joint) for joint in JOINTS
}

# For each tracker joint, the parts that meet at it: the joint region and the segments on
# either side. A joint is seen (not hidden behind the body) when the surface at its projection
# belongs to one of them; a hand behind the back projects onto the torso and is not seen.
_HEAD_PARTS = ("head_upper_left", "head_upper_right", "head_lower_left", "head_lower_right")
_TORSO_PARTS = ("torso_upper_left", "torso_upper_right", "torso_lower_left", "torso_lower_right")
JOINT_SURFACE_PARTS: dict[str, tuple[str, ...]] = {
    "head": _HEAD_PARTS + ("neck",),
    "neck": ("neck", "head_lower_left", "head_lower_right", "torso_upper_left", "torso_upper_right"),
    "torso": _TORSO_PARTS,
}
for _side in ("left", "right"):
    JOINT_SURFACE_PARTS.update({
        f"{_side}_shoulder": (f"{_side}_shoulder", f"{_side}_upper_arm"),
        f"{_side}_elbow": (f"{_side}_upper_arm", f"{_side}_elbow", f"{_side}_forearm"),
        f"{_side}_hand": (f"{_side}_forearm", f"{_side}_wrist", f"{_side}_hand"),
        f"{_side}_hip": (f"{_side}_hip", f"{_side}_thigh"),
        f"{_side}_knee": (f"{_side}_thigh", f"{_side}_knee", f"{_side}_shin"),
        f"{_side}_foot": (f"{_side}_shin", f"{_side}_ankle", f"{_side}_foot"),
    })
del _side
JOINT_SURFACE_PARTS = {joint: JOINT_SURFACE_PARTS[joint] for joint in JOINTS}  # in joint order


def parts_for_joint(joint: str) -> tuple[str, ...]:
    """The parts whose pixels vote for tracker joint ``joint`` (a name in ``skeleton.JOINTS``)."""
    try:
        return JOINT_PARTS[joint]
    except KeyError:
        raise KeyError(f"joint: expected one of {list(JOINTS)}, got {joint!r}") from None


def _check_tables() -> None:
    # Import-time consistency: a broken table fails loudly, not in a tracker far away.
    if len(PARTS) > 256 or len(set(PARTS)) != len(PARTS):
        raise RuntimeError("PARTS: expected at most 256 unique names")
    for part, joint in PART_TO_JOINT.items():
        if joint not in JOINTS:
            raise RuntimeError(f"PART_TO_JOINT[{part!r}] = {joint!r} is not a tracker joint")
    missing = [j for j, parts in JOINT_PARTS.items() if not parts]
    if missing:
        raise RuntimeError(f"PART_TO_JOINT: joints without a part: {missing}")
    for joint, parts in JOINT_SURFACE_PARTS.items():
        if not set(JOINT_PARTS[joint]) <= set(parts) <= set(PARTS[1:]):
            raise RuntimeError(f"JOINT_SURFACE_PARTS[{joint!r}]: expected body parts including the joint's "
                               f"voting parts {JOINT_PARTS[joint]}, got {parts}")


_check_tables()
