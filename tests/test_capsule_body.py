"""The file-free capsule body (mutualmocap.synth.capsule_body)."""

from __future__ import annotations

import numpy as np
import pytest

from mutualmocap.parts import PARTS, PART_TO_JOINT
from mutualmocap.skeleton import JOINTS
from mutualmocap.synth.capsule_body import CapsuleBody
from mutualmocap.synth.motion import Motion, Skeleton
from mutualmocap.synth.procedural import builtin_skeleton, conversation_motion


def rest_motion(skeleton):
    # the built-in skeleton keeps its rest root position in the root offset
    return Motion(skeleton, 30.0, skeleton.offsets_m[:1], np.tile(np.eye(3), (1, skeleton.joint_count, 1, 1)))


def test_every_part_is_there_on_its_side():
    skeleton = builtin_skeleton(1.75)
    body = CapsuleBody(skeleton)
    assert body.faces.dtype == np.int32 and body.part_labels.dtype == np.uint8
    assert set(np.unique(body.part_labels)) == set(range(1, len(PARTS)))  # all 33, no background
    vertices = body.pose(rest_motion(skeleton), 0)
    for index, name in enumerate(PARTS[1:], start=1):
        x = vertices[body.part_labels == index, 0]
        if name.startswith("left") or name.endswith("_left"):
            assert np.median(x) > 0, name  # the person's own left is +X (facing +Z)
        elif name.startswith("right") or name.endswith("_right"):
            assert np.median(x) < 0, name


def test_height_and_the_joints_inside_the_capsules():
    for height in (1.55, 1.75, 1.95):
        skeleton = builtin_skeleton(height)
        body = CapsuleBody(skeleton)
        motion = rest_motion(skeleton)
        vertices = body.pose(motion, 0)
        assert abs(vertices[:, 1].max() - height) < 0.12
        assert vertices[:, 1].min() > -0.05
        joints = body.tracker_joints(motion, 0)
        for k, name in enumerate(JOINTS):
            # every joint has vertices of a part voting for it within a capsule's girth
            parts = [i for i, p in enumerate(PARTS[1:], start=1) if PART_TO_JOINT[p] == name]
            near = vertices[np.isin(body.part_labels, parts)]
            assert np.min(np.linalg.norm(near - joints[k], axis=1)) < 0.2, name


def test_pose_follows_the_motion():
    motion = conversation_motion(3.0, seed=4)
    body = CapsuleBody(motion.skeleton)
    first, later = body.pose(motion, 0), body.pose(motion, motion.frame_count - 1)
    assert first.shape == later.shape == (body.vertex_count, 3)
    assert np.abs(later - first).max() > 0.02  # something moved
    head = body.part_labels == PARTS.index("head_upper_left")
    skull = motion.joint_positions()[:, motion.skeleton.index("Head")]
    for frame in (0, motion.frame_count // 2):
        centre = body.pose(motion, frame)[head].mean(axis=0)
        assert np.linalg.norm(centre - skull[frame]) < 0.25


def test_bad_input():
    skeleton = builtin_skeleton()
    body = CapsuleBody(skeleton)
    with pytest.raises(ValueError, match="frame"):
        body.pose(rest_motion(skeleton), 1)
    other = Motion(Skeleton(("a", "b"), (-1, 0), [[0, 0, 0], [1, 0, 0]]), 30.0,
                   [[0, 0, 0]], np.tile(np.eye(3), (1, 2, 1, 1)))
    with pytest.raises(ValueError, match="skeleton"):
        body.pose(other, 0)
    with pytest.raises(ValueError, match="CMU naming"):
        CapsuleBody(other.skeleton)


def test_capsules_are_closed_and_wound_outwards():
    """Culling back faces (counter-clockwise seen from outside) changes no pixel."""
    import mutualmocap as mm
    from mutualmocap.synth.mesh_renderer import MeshRenderer

    motion = conversation_motion(1.0, seed=2, facing_rad=np.pi, position_m=(0.0, 0.0, 2.2))
    body = CapsuleBody(motion.skeleton)
    K = mm.Intrinsics.from_fov(160, 120, 58.0)
    camera_from_world = mm.invert_rigid(mm.camera_pose((0.0, 1.2, 0.0)))
    images = []
    for cull in (False, True):
        renderer = MeshRenderer(K)
        renderer.draw(body.pose(motion, 20), body.faces, labels=body.part_labels,
                      camera_from_mesh=camera_from_world, cull_back_faces=cull)
        images.append(renderer.read())
    assert images[0].depth_m.any()
    assert np.array_equal(images[0].depth_m, images[1].depth_m)
    assert np.array_equal(images[0].labels, images[1].labels)
