"""Synthetic data: analytic scenes and a NumPy ray caster; submodules for motion (motion, bvh),
meshes (mesh_renderer, room) and, to come, bodies and sensor noise.

Everything here is pure NumPy and does no I/O; it feeds tests, benchmarks and demos.

Example:
    >>> import numpy as np
    >>> from mutualmocap.synth import room_scene, render, level_camera
    >>> class K:  # any object with fx, fy, cx, cy, width, height works
    ...     fx = fy = 262.5; cx, cy = 159.5, 119.5; width, height = 320, 240
    >>> depth_m, rgb = render(room_scene(), K, level_camera(np.array([0.0, 1.6, 0.0])))
    >>> depth_m.shape, depth_m.dtype, rgb.shape, rgb.dtype
    ((240, 320), dtype('float32'), (240, 320, 3), dtype('uint8'))
"""

from mutualmocap.synth.analytic import (
    Box,
    Capsule,
    Scene,
    Sphere,
    level_camera,
    render,
    room_scene,
    standing_person,
)

__all__ = [
    "Box",
    "Capsule",
    "Scene",
    "Sphere",
    "level_camera",
    "render",
    "room_scene",
    "standing_person",
]
