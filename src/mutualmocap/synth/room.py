"""Triangle meshes of the static scene (room, table, clutter) for :mod:`.mesh_renderer`.

The boxes are those of :mod:`.analytic` scenes, so the mesh renderer and the analytic ray caster
draw the same room (a cross-check of both, in the tests).

>>> from mutualmocap.synth.analytic import room_scene
>>> vertices, triangles = scene_boxes_mesh(room_scene(2.5, seed=0))
>>> vertices.shape, triangles.shape
((64, 3), (96, 3))
"""

from __future__ import annotations

import numpy as np

from .analytic import Box, Scene

__all__ = ["box_mesh", "scene_boxes_mesh"]

# The 12 triangles of a box over its corners, corner k = (x, y, z) bits of k (x lowest).
_BOX_TRIANGLES = np.array([
    [0, 2, 3], [0, 3, 1],  # z = lo
    [4, 5, 7], [4, 7, 6],  # z = hi
    [0, 1, 5], [0, 5, 4],  # y = lo
    [2, 6, 7], [2, 7, 3],  # y = hi
    [0, 4, 6], [0, 6, 2],  # x = lo
    [1, 3, 7], [1, 7, 5],  # x = hi
], np.int32)


def box_mesh(box: Box) -> tuple[np.ndarray, np.ndarray]:
    """The box's surface: (8, 3) float32 corners in the world, (12, 3) int32 triangles (both
    windings are drawn by the renderer, so a room seen from inside needs nothing special)."""
    corners = np.array([[box.hi[0] if k & 1 else box.lo[0],
                         box.hi[1] if k & 2 else box.lo[1],
                         box.hi[2] if k & 4 else box.lo[2]] for k in range(8)], np.float32)
    return corners, _BOX_TRIANGLES.copy()


def scene_boxes_mesh(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """All boxes of an analytic scene (room, table, clutter) as one mesh in the world."""
    vertices, triangles = [], []
    for box in scene.boxes:
        v, t = box_mesh(box)
        triangles.append(t + 8 * len(vertices))
        vertices.append(v)
    if not vertices:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32)
    return np.concatenate(vertices), np.concatenate(triangles)
