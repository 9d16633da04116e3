"""Rendering meshes as a depth camera and its ground truth see them (C++ core: MeshRenderer).

Each pixel gets the depth of the nearest surface (metres along the optical axis, 0 = nothing),
the body-part label of the mesh vertex nearest to it (``mutualmocap.parts``; 0 for anything
that is not a body part) and the id of the object it belongs to (0 = nothing; people 1, 2, …;
:data:`STATIC_SCENE_ID` for the room). Pixel centres, a top-left fill rule on positions snapped
to 1/256 pixel (no cracks between triangles), perspective-correct depth, surfaces clipped at
5 cm from the camera. Both windings are drawn (the z-buffer keeps the visible side).

>>> import numpy as np, mutualmocap as mm
>>> K = mm.Intrinsics.from_fov(64, 48, 60.0)
>>> renderer = MeshRenderer(K)
>>> square = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
>>> renderer.draw(square, [[0, 1, 2], [0, 2, 3]], camera_from_mesh=mm.rigid(np.eye(3), [0, 0, 2]),
...               object_id=1)
>>> frame = renderer.read()
>>> float(frame.depth_m[24, 32]), int(frame.object_ids[24, 32]), int(frame.object_ids[0, 0])
(2.0, 1, 0)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _core
from ..camera import Intrinsics
from ..geometry import validate_rigid

__all__ = ["STATIC_SCENE_ID", "RenderedFrame", "MeshRenderer"]

#: The object id of the static scene (room, furniture); people count up from 1.
STATIC_SCENE_ID = 255


@dataclass(frozen=True)
class RenderedFrame:
    """What one camera sees: ``depth_m`` (H, W) float32 metres (0 = nothing), ``labels`` (H, W)
    uint8 body parts, ``object_ids`` (H, W) uint8."""

    depth_m: np.ndarray
    labels: np.ndarray
    object_ids: np.ndarray


class MeshRenderer:
    """Draws meshes for one camera's intrinsics; reuse it across frames (no allocation per draw
    for meshes no larger than before)."""

    def __init__(self, intrinsics: Intrinsics):
        if not isinstance(intrinsics, Intrinsics):
            raise TypeError(f"intrinsics: expected mutualmocap.Intrinsics, got {type(intrinsics).__name__}")
        self.intrinsics = intrinsics
        k = intrinsics
        self._core = _core.MeshRenderer((k.fx, k.fy, k.cx, k.cy, k.width, k.height))

    def clear(self) -> None:
        """Empties the image (call it at the start of every frame)."""
        self._core.clear()

    def draw(self, vertices, triangles, *, labels=None, camera_from_mesh=None,
             object_id: int = 1, cull_back_faces: bool = False) -> None:
        """Draws a mesh into the image, z-buffered against what is there.

        vertices: (N, 3) metres in the mesh's frame (converted to float32).
        triangles: (M, 3) vertex indices (converted to int32).
        labels: (N,) uint8 body-part label per vertex, or None (0).
        camera_from_mesh: 4×4 rigid, the mesh's frame in the camera (OpenCV axes); None: identity.
        object_id: 0-255 written to the pixels the mesh wins.
        cull_back_faces: the mesh is closed and its triangles wind counter-clockwise seen from
            outside (bodies): skip those facing away, which would be hidden anyway. Not for a
            room seen from inside or an open mesh.
        """
        vertices = _array(vertices, "vertices", np.float32, 2, 3)
        triangles = _array(triangles, "triangles", np.int32, 2, 3)
        if labels is not None:
            labels = _array(labels, "labels", np.uint8, 1, None)
        pose = np.eye(4) if camera_from_mesh is None else validate_rigid(camera_from_mesh, "camera_from_mesh")
        if isinstance(object_id, bool) or not isinstance(object_id, (int, np.integer)):
            raise TypeError(f"object_id: expected an int in [0, 255], got {type(object_id).__name__}")
        self._core.draw(vertices, triangles, labels, np.ascontiguousarray(pose, np.float64), int(object_id),
                        bool(cull_back_faces))

    def read(self) -> RenderedFrame:
        """The image drawn so far, as new arrays."""
        k = self.intrinsics
        frame = RenderedFrame(np.empty((k.height, k.width), np.float32),
                              np.empty((k.height, k.width), np.uint8),
                              np.empty((k.height, k.width), np.uint8))
        self._core.read(frame.depth_m, frame.labels, frame.object_ids)
        return frame


def _array(value, name: str, dtype, ndim: int, columns: int | None) -> np.ndarray:
    try:
        array = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: expected an array, got {type(value).__name__}") from exc
    shape = "(N, 3)" if columns else "(N,)"
    if array.ndim != ndim or (columns is not None and array.shape[1] != columns):
        raise ValueError(f"{name}: expected shape {shape}, got {array.shape}")
    if np.issubdtype(dtype, np.integer):
        if array.size and not np.issubdtype(array.dtype, np.integer):
            raise TypeError(f"{name}: expected integers, got dtype {array.dtype}")
        info = np.iinfo(dtype)
        # an array of the target type cannot be out of its range (the core checks the indices)
        if array.size and array.dtype != dtype and (array.min() < info.min or array.max() > info.max):
            raise ValueError(f"{name}: expected values in [{info.min}, {info.max}], got "
                             f"[{array.min()}, {array.max()}]")
    return np.ascontiguousarray(array, dtype=dtype)
