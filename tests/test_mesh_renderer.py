"""The mesh renderer (mutualmocap.synth.mesh_renderer) against closed forms and the analytic ray caster."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mutualmocap as mm
from mutualmocap.synth import analytic
from mutualmocap.synth.mesh_renderer import STATIC_SCENE_ID, MeshRenderer
from mutualmocap.synth.room import box_mesh, scene_boxes_mesh

K = mm.Intrinsics.from_fov(160, 120, 60.0)


def test_room_matches_the_analytic_ray_caster():
    """The room's boxes as triangles give the ray caster's depth, pixel for pixel, except
    within a pixel of an edge (snapping and the pixel-centre rule)."""
    scene = analytic.room_scene(2.5, seed=3)
    boxes_only = analytic.Scene().add(*scene.boxes)
    world_from_camera = analytic.level_camera((0.2, 1.5, 0.1), pitch_rad=math.radians(-12),
                                              roll_rad=math.radians(15))
    truth, _ = analytic.render(boxes_only, K, world_from_camera)
    vertices, triangles = scene_boxes_mesh(scene)
    renderer = MeshRenderer(K)
    renderer.draw(vertices, triangles, camera_from_mesh=mm.invert_rigid(world_from_camera),
                  object_id=STATIC_SCENE_ID)
    frame = renderer.read()
    assert np.all(frame.depth_m > 0) and np.all(truth > 0)  # inside a closed room
    # away from edges and corners, the same surface: 1/depth of a plane is affine in the image,
    # so its second differences vanish except where two surfaces meet
    inverse = 1.0 / truth
    edges = np.zeros(truth.shape, bool)
    for axis in (0, 1):
        bend = np.abs(np.diff(inverse, 2, axis=axis)) > 1e-3
        for shift in (0, 1, 2):
            index = [slice(None), slice(None)]
            index[axis] = slice(shift, shift + bend.shape[axis])
            edges[tuple(index)] |= bend
    inner = ~edges
    assert inner.mean() > 0.8
    np.testing.assert_allclose(frame.depth_m[inner], truth[inner], rtol=2e-4, atol=1e-4)
    assert np.all(frame.object_ids == STATIC_SCENE_ID)


def test_labels_follow_the_nearest_vertex_and_ids_the_mesh():
    v, t = box_mesh(analytic.Box([-0.5, -0.5, 1.5], [0.5, 0.5, 2.5], (1, 2, 3)))
    labels = np.where(v[:, 0] < 0, 3, 9).astype(np.uint8)  # left corners 3, right corners 9
    renderer = MeshRenderer(K)
    renderer.draw(v, t, labels=labels, object_id=4)
    frame = renderer.read()
    row = frame.labels[60]
    seen = frame.object_ids[60] == 4
    assert seen.sum() > 20
    # the front face z = 1.5 spans x in [-0.5, 0.5]: the left half is labelled 3, the right 9
    columns = np.nonzero(seen)[0]
    assert set(row[columns[: len(columns) // 3]]) == {3}
    assert set(row[columns[-len(columns) // 3:]]) == {9}
    np.testing.assert_allclose(frame.depth_m[60, 80], 1.5, atol=1e-6)


def test_clear_and_redraw_are_deterministic():
    scene = analytic.room_scene(2.0, seed=1)
    vertices, triangles = scene_boxes_mesh(scene)
    pose = mm.invert_rigid(analytic.level_camera((0.0, 1.6, 0.0), roll_rad=0.3))
    renderer = MeshRenderer(K)
    renderer.draw(vertices, triangles, camera_from_mesh=pose, object_id=1)
    first = renderer.read()
    renderer.clear()
    assert not renderer.read().depth_m.any()
    renderer.draw(vertices, triangles, camera_from_mesh=pose, object_id=1)
    second = renderer.read()
    assert np.array_equal(first.depth_m, second.depth_m)


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(vertices=np.zeros((4, 2))), ValueError, "vertices: expected shape"),
        (dict(triangles=[[0, 1, 7]]), ValueError, r"triangles: expected vertex indices in \[0, 4\)"),
        (dict(triangles=[[0.5, 1, 2]]), TypeError, "triangles: expected integers"),
        (dict(labels=np.zeros(3, np.uint8)), ValueError, "labels: expected one label per vertex"),
        (dict(labels=[300, 0, 0, 0]), ValueError, r"labels: expected values in \[0, 255\]"),
        (dict(object_id=256), ValueError, "object_id"),
        (dict(object_id=1.0), TypeError, "object_id"),
        (dict(camera_from_mesh=np.diag([2.0, 1, 1, 1])), ValueError, "camera_from_mesh"),
        (dict(vertices=[[0, 0, np.nan], [1, 0, 1], [0, 1, 1], [1, 1, 1]]), ValueError,
         "vertices: expected finite coordinates, got nan at vertex 0"),
    ],
)
def test_bad_input_names_the_argument_and_draws_nothing(kwargs, error, match):
    renderer = MeshRenderer(K)
    args = dict(vertices=[[0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 1]], triangles=[[0, 1, 2]],
                labels=None, camera_from_mesh=None, object_id=1)
    args.update(kwargs)
    vertices, triangles = args.pop("vertices"), args.pop("triangles")
    with pytest.raises(error, match=match):
        renderer.draw(vertices, triangles, **args)
    assert not renderer.read().depth_m.any()


def test_intrinsics_must_be_intrinsics():
    with pytest.raises(TypeError, match="intrinsics"):
        MeshRenderer((100, 100, 50, 50, 100, 100))
