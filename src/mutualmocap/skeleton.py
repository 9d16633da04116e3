"""The tracker's 15-joint skeleton and the one table that maps it to other skeletons.

The joints are OpenNI/NiTE's, in NiTE's order (DESIGN.md). ``JOINT_SOURCES`` says, for each
joint, where it sits on a CMU skeleton in both BVH namings found in ``../shared/data/mocap/``
(the MotionBuilder-friendly conversion: ``LeftUpLeg``, ``LeftArm`` …; the 3ds Max-friendly one:
``LeftHip``, ``LeftShoulder`` …), and which Unity ``HumanBodyBones`` bone carries it.

Placement, as NiTE places them (a joint is a point inside the body, not a bone's end):

- ``head``: the middle of the head bone (between the ``Head`` joint and its end site);
- ``neck``: the top of the neck (the ``Head`` joint), where the head turns;
- ``torso``: halfway between the neck and the middle of the two hips;
- shoulders, elbows, hands (wrists), hips, knees, feet (ankles): the joint of that name.

>>> len(JOINTS), JOINTS[0], JOINTS[-1]
(15, 'head', 'right_foot')
>>> JOINT_SOURCES["left_elbow"].cmu_motionbuilder, JOINT_SOURCES["left_elbow"].cmu_3dsmax
('LeftForeArm', 'LeftElbow')
"""

from __future__ import annotations

from dataclasses import dataclass

JOINTS: tuple[str, ...] = (
    "head",
    "neck",
    "torso",
    "left_shoulder",
    "left_elbow",
    "left_hand",
    "right_shoulder",
    "right_elbow",
    "right_hand",
    "left_hip",
    "left_knee",
    "left_foot",
    "right_hip",
    "right_knee",
    "right_foot",
)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINTS)}

# Bones (parent, child) of the 15-joint skeleton, for drawing and for bone-length checks.
BONES: tuple[tuple[str, str], ...] = (
    ("head", "neck"),
    ("neck", "torso"),
    ("neck", "left_shoulder"),
    ("left_shoulder", "left_elbow"),
    ("left_elbow", "left_hand"),
    ("neck", "right_shoulder"),
    ("right_shoulder", "right_elbow"),
    ("right_elbow", "right_hand"),
    ("torso", "left_hip"),
    ("left_hip", "left_knee"),
    ("left_knee", "left_foot"),
    ("torso", "right_hip"),
    ("right_hip", "right_knee"),
    ("right_knee", "right_foot"),
)


@dataclass(frozen=True)
class JointSource:
    """Where a tracker joint sits on other skeletons (``None``: placed by a rule, see above)."""

    cmu_motionbuilder: str | None
    cmu_3dsmax: str | None
    unity: str


JOINT_SOURCES: dict[str, JointSource] = {
    "head": JointSource("Head", "Head", "Head"),  # the bone's middle (see the module docstring)
    "neck": JointSource("Head", "Head", "Neck"),  # the head bone's start: top of the neck
    "torso": JointSource(None, None, "Chest"),  # halfway between neck and mid-hips
    "left_shoulder": JointSource("LeftArm", "LeftShoulder", "LeftUpperArm"),
    "left_elbow": JointSource("LeftForeArm", "LeftElbow", "LeftLowerArm"),
    "left_hand": JointSource("LeftHand", "LeftWrist", "LeftHand"),
    "right_shoulder": JointSource("RightArm", "RightShoulder", "RightUpperArm"),
    "right_elbow": JointSource("RightForeArm", "RightElbow", "RightLowerArm"),
    "right_hand": JointSource("RightHand", "RightWrist", "RightHand"),
    "left_hip": JointSource("LeftUpLeg", "LeftHip", "LeftUpperLeg"),
    "left_knee": JointSource("LeftLeg", "LeftKnee", "LeftLowerLeg"),
    "left_foot": JointSource("LeftFoot", "LeftAnkle", "LeftFoot"),
    "right_hip": JointSource("RightUpLeg", "RightHip", "RightUpperLeg"),
    "right_knee": JointSource("RightLeg", "RightKnee", "RightLowerLeg"),
    "right_foot": JointSource("RightFoot", "RightAnkle", "RightFoot"),
}
