"""The paper's depth image correction (§3.2): base policies and the depth corrector.

``DepthCorrector`` re-renders a depth frame from a level virtual camera, the *Base*, by point
splatting (``fill="splat"``, the paper's "coordinate transformation") or by meshing the depth
grid with the paper's depth-difference threshold (``fill="mesh"``, "hole filling"). The kernels
are in the C++ core; docs/correction.md specifies them exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _core
from .camera import Intrinsics
from .geometry import validate_rigid

__all__ = ["DepthCorrector", "CorrectedFrame", "base_pose", "BASE_POLICIES", "FILL_MODES"]

FILL_MODES = ("splat", "mesh")
BASE_POLICIES = ("world", "level", "target")


@dataclass(frozen=True)
class CorrectedFrame:
    """One corrected frame.

    depth_m: (H, W) float32 metres seen by the Base camera, 0 = no measurement.
    rgb: (H, W, 3) uint8 colour carried along, or None.
    camera_from_base: the paper's M_CB (Eq. 5) = inv(world_from_camera) @ world_from_base.
    world_from_base: the Base pose, for moving joints back (Eq. 6, ``to_world``).
    """

    depth_m: np.ndarray
    rgb: np.ndarray | None
    camera_from_base: np.ndarray
    world_from_base: np.ndarray


class DepthCorrector:
    """Re-renders depth frames from a Base camera; owns its buffers and worker threads.

    Args:
        intrinsics: the camera's ``Intrinsics``; every depth frame must match its shape.
        fill: ``"mesh"`` (hole filling, the default) or ``"splat"``.
        fill_threshold_m: the paper's th: neighbouring pixels whose depths differ by more are
            not meshed (metres, in (0, 1000]; 0.10 in the paper).
        threads: worker threads (≥ 1). The output is bit-identical for any count.
        out_intrinsics: the Base camera's intrinsics (default: ``intrinsics``).
        depth_scale_m: metres per unit of uint16 depth (0.001 = millimetres; 1/5000 for TUM).

    >>> import mutualmocap as mm, numpy as np
    >>> K = mm.Intrinsics(fx=285.0, fy=285.0, cx=159.5, cy=119.5, width=320, height=240)
    >>> corrector = mm.DepthCorrector(K)
    >>> depth = np.full((240, 320), 2.0, np.float32)
    >>> world_from_camera = mm.camera_pose((0, 1.6, 0), roll_rad=math.radians(20))
    >>> frame = corrector.correct(depth, world_from_camera, mm.base_pose("level", world_from_camera))
    >>> frame.depth_m.shape, frame.depth_m.dtype
    ((240, 320), dtype('float32'))
    """

    def __init__(self, intrinsics: Intrinsics, fill: str = "mesh", fill_threshold_m: float = 0.10,
                 threads: int = 1, out_intrinsics: Intrinsics | None = None,
                 depth_scale_m: float = 0.001) -> None:
        if not isinstance(intrinsics, Intrinsics):
            raise TypeError(f"intrinsics: expected mutualmocap.Intrinsics, got {type(intrinsics).__name__}")
        if out_intrinsics is None:
            out_intrinsics = intrinsics
        elif not isinstance(out_intrinsics, Intrinsics):
            raise TypeError(f"out_intrinsics: expected mutualmocap.Intrinsics or None, got {type(out_intrinsics).__name__}")
        if fill not in FILL_MODES:
            raise ValueError(f"fill: expected one of {FILL_MODES}, got {fill!r}")
        fill_threshold_m = _number(fill_threshold_m, "fill_threshold_m")
        if not (math.isfinite(fill_threshold_m) and 0 < fill_threshold_m <= 1000):
            raise ValueError(f"fill_threshold_m: expected a finite depth difference in (0, 1000] metres, got {fill_threshold_m!r}")
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)):
            raise TypeError(f"threads: expected an integer, got {threads!r}")
        depth_scale_m = _number(depth_scale_m, "depth_scale_m")
        if not (math.isfinite(depth_scale_m) and 0 < depth_scale_m <= 1):
            raise ValueError(f"depth_scale_m: expected metres per depth unit in (0, 1], got {depth_scale_m!r}")
        self.intrinsics = intrinsics
        self.out_intrinsics = out_intrinsics
        self.fill = fill
        self.fill_threshold_m = fill_threshold_m
        self.depth_scale_m = depth_scale_m
        self._core = _core.DepthCorrector(intrinsics.as_tuple(), out_intrinsics.as_tuple(), fill,
                                          fill_threshold_m, int(threads))

    @property
    def threads(self) -> int:
        return self._core.threads

    def __repr__(self) -> str:
        return (f"DepthCorrector(fill={self.fill!r}, fill_threshold_m={self.fill_threshold_m}, "
                f"threads={self.threads}, {self.intrinsics.width}x{self.intrinsics.height} -> "
                f"{self.out_intrinsics.width}x{self.out_intrinsics.height})")

    def correct(self, depth, world_from_camera, world_from_base, rgb=None, out=None,
                rgb_out=None) -> CorrectedFrame:
        """Render ``depth`` (seen from ``world_from_camera``) from the Base at ``world_from_base``.

        Args:
            depth: (H, W) float32 metres or uint16 units of ``depth_scale_m``; 0 = none.
            world_from_camera, world_from_base: rigid (4, 4) poses in the world.
            rgb: optional (H, W, 3) uint8 colour registered to ``depth``, carried along.
            out, rgb_out: optional C-contiguous output arrays ((H', W') float32 and
                (H', W', 3) uint8) to write into instead of allocating new ones.

        Returns:
            A ``CorrectedFrame``; its arrays are ``out``/``rgb_out`` when given.
        """
        world_from_camera = validate_rigid(world_from_camera, "world_from_camera")
        world_from_base = validate_rigid(world_from_base, "world_from_base")
        camera_from_base = _camera_from_base(world_from_camera, world_from_base)
        depth = self._check_depth(depth)
        shape_in = self.intrinsics.shape
        shape_out = self.out_intrinsics.shape
        if rgb is not None:
            rgb = _check_array(rgb, "rgb", np.uint8, shape_in + (3,))
        out = _output(out, "out", np.float32, shape_out)
        if rgb is not None:
            rgb_out = _output(rgb_out, "rgb_out", np.uint8, shape_out + (3,))
        elif rgb_out is not None:
            raise ValueError("rgb_out: given without rgb; pass rgb too, or leave rgb_out out")
        if depth.dtype == np.float32:
            self._core.correct_f32(depth, rgb, camera_from_base, out, rgb_out)
        else:
            self._core.correct_u16(depth, self.depth_scale_m, rgb, camera_from_base, out, rgb_out)
        return CorrectedFrame(out, rgb_out, camera_from_base, world_from_base)

    def _check_depth(self, depth) -> np.ndarray:
        if not isinstance(depth, np.ndarray):
            raise TypeError(f"depth: expected a numpy array (H, W) of float32 metres or uint16 units, got {type(depth).__name__}")
        if depth.dtype not in (np.float32, np.uint16):
            raise TypeError(f"depth: expected dtype float32 (metres) or uint16 (units of depth_scale_m), got {depth.dtype}")
        if depth.shape != self.intrinsics.shape:
            raise ValueError(f"depth: expected shape {self.intrinsics.shape} (height, width) to match the intrinsics, got {depth.shape}")
        if not depth.flags.c_contiguous:
            raise ValueError("depth: expected a C-contiguous array, got a strided view; pass np.ascontiguousarray(depth)")
        return depth


def base_pose(policy: str, world_from_camera, *, world_from_base=None, target_in_world=None,
              distance_range_m: tuple[float, float] = (2.0, 3.0), height_m: float | None = None) -> np.ndarray:
    """The Base pose ``world_from_base`` for a camera pose, by policy (paper §3.2.1, Eq. 3–4).

    The Base is level: its y axis points along gravity (world −Y), so only its heading θ' and
    position (tx', ty, tz') are free, ty being the camera's height (for ``target``, ``height_m``
    instead when given: a headset at eye height 2 m from a partner sees only their head and
    shoulders in a level view, a Base at their chest height sees their upper body).

    - ``"world"``: the fixed ``world_from_base`` given (as the paper's experiment); it is
      checked to be rigid and level.
    - ``"level"``: at the camera, with the camera's heading (its optical axis projected on the
      floor; its up axis when it looks straight down or up), pitch and roll removed.
    - ``"target"``: heading toward ``target_in_world`` (3,), the horizontal distance to it kept
      in ``distance_range_m``, as close to the camera as possible (the paper's future work).

    Returns a (4, 4) float64 rigid matrix.
    """
    world_from_camera = validate_rigid(world_from_camera, "world_from_camera")
    camera_in_world = world_from_camera[:3, 3]
    if policy == "world":
        if world_from_base is None:
            raise ValueError('world_from_base: the "world" policy needs the fixed Base pose, got None')
        fixed = validate_rigid(world_from_base, "world_from_base")
        down = fixed[:3, 1]
        if abs(down[1] + 1.0) > 1e-6:
            raise ValueError(f"world_from_base: expected a level Base (y axis along gravity, world -Y), got y axis {down.tolist()}")
        return fixed
    if policy == "level":
        # in plain floats: it runs on every frame, and NumPy's per-call cost dominates 4x4 work
        m = world_from_camera.tolist()
        heading = (m[0][2], 0.0, m[2][2])  # the optical axis on the floor
        if math.hypot(heading[0], heading[2]) < 1e-6:
            # Looking straight down the image's top points ahead; straight up, its bottom does.
            down = float((m[1][2] > 0) - (m[1][2] < 0))
            heading = (m[0][1] * down, 0.0, m[2][1] * down)
        return _level_base(heading, (m[0][3], m[1][3], m[2][3]))
    if policy == "target":
        if target_in_world is None:
            raise ValueError('target_in_world: the "target" policy needs the tracked partner\'s position, got None')
        target = np.asarray(target_in_world, dtype=np.float64)
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            raise ValueError(f"target_in_world: expected a finite (3,) point in metres, got {target_in_world!r}")
        near, far = (float(x) for x in distance_range_m)
        if not (math.isfinite(near) and math.isfinite(far) and 0 < near <= far):
            raise ValueError(f"distance_range_m: expected (near, far) with 0 < near <= far, got {distance_range_m!r}")
        to_target = np.array([target[0] - camera_in_world[0], 0.0, target[2] - camera_in_world[2]])
        distance = float(np.linalg.norm(to_target))
        if distance < 1e-9:
            forward = world_from_camera[:3, 2]
            to_target = np.array([forward[0], 0.0, forward[2]])
            if np.linalg.norm(to_target) < 1e-9:
                to_target = np.array([0.0, 0.0, 1.0])
        direction = to_target / np.linalg.norm(to_target)
        kept = min(max(distance, near), far)
        height = camera_in_world[1]
        if height_m is not None:
            height = _number(height_m, "height_m")
            if not math.isfinite(height):
                raise ValueError(f"height_m: expected a finite height in metres, got {height_m!r}")
        position = np.array([target[0], height, target[2]]) - kept * direction
        return _level_base(direction, position)
    raise ValueError(f"policy: expected one of {BASE_POLICIES}, got {policy!r}")


def _level_base(heading, position) -> np.ndarray:
    """A level Base looking along the horizontal ``heading`` from ``position``: Ry(θ') @ axes,
    the product written out (``LEVEL_CAMERA_AXES`` = diag(−1, −1, 1) negates Ry's first two
    columns)."""
    heading_rad = math.atan2(heading[0], heading[2])
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    x, y, z = (float(v) for v in position)
    return np.array([[-c, 0.0, s, x], [0.0, -1.0, 0.0, y], [s, 0.0, c, z], [0.0, 0.0, 0.0, 1.0]])


def _camera_from_base(world_from_camera: np.ndarray, world_from_base: np.ndarray) -> np.ndarray:
    """inv(world_from_camera) @ world_from_base, with the translation as Rcᵀ (tb − tc): no
    cancellation when both are far from the world origin, exactly zero for a Base at the camera
    (the level policy), and the identity exactly for equal poses. In plain floats: for 4×4
    matrices on every frame that is faster than NumPy's products, and it leaves the vector
    units alone just before the kernel runs."""
    c = world_from_camera.tolist()
    b = world_from_base.tolist()
    if c == b:
        return np.eye(4)
    rows = []
    for i in range(3):  # row i of Rcᵀ is column i of Rc
        rc = (c[0][i], c[1][i], c[2][i])
        rotation = [rc[0] * b[0][j] + rc[1] * b[1][j] + rc[2] * b[2][j] for j in range(3)]
        translation = (rc[0] * (b[0][3] - c[0][3]) + rc[1] * (b[1][3] - c[1][3])
                       + rc[2] * (b[2][3] - c[2][3]))
        rows.append(rotation + [translation])
    rows.append([0.0, 0.0, 0.0, 1.0])
    return np.array(rows)


def _number(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise TypeError(f"{name}: expected a number, got {value!r}")
    return float(value)


def _check_array(array, name: str, dtype, shape) -> np.ndarray:
    if not isinstance(array, np.ndarray):
        raise TypeError(f"{name}: expected a numpy array of {np.dtype(dtype)} with shape {shape}, got {type(array).__name__}")
    if array.dtype != dtype:
        raise TypeError(f"{name}: expected dtype {np.dtype(dtype)}, got {array.dtype}")
    if array.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {array.shape}")
    if not array.flags.c_contiguous:
        raise ValueError(f"{name}: expected a C-contiguous array, got a strided view")
    return array


def _output(array, name: str, dtype, shape) -> np.ndarray:
    if array is None:
        return np.empty(shape, dtype)
    array = _check_array(array, name, dtype, shape)
    if not array.flags.writeable:
        raise ValueError(f"{name}: expected a writeable array")
    return array
