"""A small analytic scene and a vectorised NumPy ray caster for it.

Scenes are made of three primitives, all in the world frame (right-handed, Y up, floor at y = 0,
metres), each with an RGB colour (uint8 triple):

- :class:`Box`: an axis-aligned box, seen from outside (furniture) or from inside (a room: the
  camera sits inside it and sees its walls, floor and ceiling);
- :class:`Sphere`: centre and radius;
- :class:`Capsule`: a segment and a radius (the points within ``radius`` of the segment).

:func:`render` casts one ray per pixel centre of a pinhole camera and returns the depth (the z
coordinate of the nearest hit in the camera frame, OpenCV axes: x right, y down, z forward) and a
simply shaded colour image. Pixel (u, v) of a camera point (x, y, z) is u = fx·x/z + cx,
v = fy·y/z + cy, so the ray of pixel (u, v) is t·((u − cx)/fx, (v − cy)/fy, 1) and its parameter
t *is* the depth of the point it reaches.

Example:
    >>> import numpy as np
    >>> class K:  # any object with these six attributes (e.g. mutualmocap.Intrinsics)
    ...     fx = fy = 262.5; cx, cy = 159.5, 119.5; width, height = 320, 240
    >>> world_from_camera = level_camera(np.array([0.0, 1.6, 0.0]))
    >>> depth_m, rgb = render(room_scene(person_distance_m=2.5), K, world_from_camera)
    >>> 2.3 < float(depth_m[119, 160]) < 2.5   # the person's head, straight ahead
    True

The module does no I/O and imports nothing from the rest of the package.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Union

import numpy as np

from mutualmocap.geometry import camera_pose, rotation_y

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

# Hits nearer than this ray parameter (= camera depth, metres) are ignored.
_NEAR_M = 1e-4
# Direction components smaller than this are replaced by it (keeps the slab test finite).
_TINY = 1e-12
# Direction towards the light for the colour image (world frame; from above, a little behind the
# default camera), and the ambient share of the shading.
_LIGHT = np.array([0.3, 1.0, -0.6]) / np.linalg.norm([0.3, 1.0, -0.6])
_AMBIENT = 0.45


def _vec3(value: Any, name: str) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64).reshape(-1)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: expected 3 finite numbers, got {value!r}")
    return array


def _rgb(value: Any, name: str) -> np.ndarray:
    array = np.asarray(value).reshape(-1)
    if array.shape != (3,) or np.any(array < 0) or np.any(array > 255):
        raise ValueError(f"{name}: expected an RGB triple in [0, 255], got {value!r}")
    return array.astype(np.uint8)


def _positive(value: float, name: str) -> float:
    number = float(value)
    if not (np.isfinite(number) and number > 0.0):
        raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
    return number


# A hit of one primitive on a block of rays: ray parameter t (inf where missed), the unit
# surface normal (three arrays) and the colour, either an (3,) array or one per ray (..., 3).
_Hit = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _sphere_t(
    origin: np.ndarray,
    dx: np.ndarray,
    dy: np.ndarray,
    dz: np.ndarray,
    dd: np.ndarray,
    centre: np.ndarray,
    radius: float,
) -> np.ndarray:
    """Nearest ray parameter t > _NEAR_M where o + t·d meets the sphere, inf if none."""
    ox, oy, oz = origin - centre
    b = dx * ox + dy * oy + dz * oz
    c = ox * ox + oy * oy + oz * oz - radius * radius
    h = b * b - dd * c
    with np.errstate(invalid="ignore"):
        root = np.sqrt(h)
    t_near = (-b - root) / dd
    t_far = (-b + root) / dd
    # From outside both roots are ahead; from inside only the far one is.
    t = np.where(t_near > _NEAR_M, t_near, t_far)
    return np.where((h >= 0.0) & (t > _NEAR_M), t, np.inf)


@dataclass(frozen=True)
class Box:
    """An axis-aligned box [lo, hi] (world, metres) with colour ``rgb`` (uint8 triple).

    ``inside=True`` makes it a room: rays leave it through its faces, so a camera inside sees
    walls, floor (the face y = lo[1]) and ceiling. ``checker_m`` > 0 draws a checkerboard of that
    square size on a room's floor (texture for the colour image only; depth is unaffected).
    """

    lo: np.ndarray
    hi: np.ndarray
    rgb: np.ndarray
    inside: bool = False
    checker_m: float = 0.0

    def __post_init__(self) -> None:
        lo, hi = _vec3(self.lo, "Box.lo"), _vec3(self.hi, "Box.hi")
        if np.any(hi <= lo):
            raise ValueError(f"Box: expected lo < hi on every axis, got lo={lo}, hi={hi}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "rgb", _rgb(self.rgb, "Box.rgb"))

    def bounding_sphere(self) -> tuple[np.ndarray, float] | None:
        """Centre and radius of a sphere holding the box; None for a room (it surrounds us)."""
        if self.inside:
            return None
        return 0.5 * (self.lo + self.hi), 0.5 * float(np.linalg.norm(self.hi - self.lo))

    def intersect(self, origin: np.ndarray, dx: np.ndarray, dy: np.ndarray, dz: np.ndarray) -> _Hit:
        """Slab test for rays o + t·d (d given per ray as three equal-shape arrays)."""
        t_lows, t_highs, directions = [], [], []
        for axis, d in enumerate((dx, dy, dz)):
            d = np.where(np.abs(d) < _TINY, np.copysign(_TINY, d), d)
            inv = 1.0 / d
            t1 = (self.lo[axis] - origin[axis]) * inv
            t2 = (self.hi[axis] - origin[axis]) * inv
            t_lows.append(np.minimum(t1, t2))
            t_highs.append(np.maximum(t1, t2))
            directions.append(d)
        t_low = np.stack(t_lows)
        t_high = np.stack(t_highs)
        t_enter = t_low.max(axis=0)
        t_leave = t_high.min(axis=0)
        if self.inside:
            t = t_leave
            face_axis = t_high.argmin(axis=0)
        else:
            t = t_enter
            face_axis = t_low.argmax(axis=0)
        hit = (t_leave >= t_enter) & (t > _NEAR_M)
        t = np.where(hit, t, np.inf)
        # The face's normal, turned towards the ray's origin: −sign(d) along the face's axis.
        normals = [
            np.where(face_axis == axis, -np.sign(d), 0.0) for axis, d in enumerate(directions)
        ]
        rgb: np.ndarray = self.rgb
        if self.inside and self.checker_m > 0.0:
            on_floor = (face_axis == 1) & (dy < 0.0) & hit
            with np.errstate(invalid="ignore"):
                px = origin[0] + np.where(hit, t, 0.0) * dx
                pz = origin[2] + np.where(hit, t, 0.0) * dz
            parity = (np.floor(px / self.checker_m) + np.floor(pz / self.checker_m)) % 2.0
            dark = on_floor & (parity > 0.5)
            rgb = np.where(dark[..., None], self.rgb * 0.7, self.rgb.astype(np.float64))
        return t, normals[0], normals[1], normals[2], rgb


@dataclass(frozen=True)
class Sphere:
    """A sphere: ``centre`` (3,) world metres, ``radius`` metres > 0, colour ``rgb`` (uint8)."""

    centre: np.ndarray
    radius: float
    rgb: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", _vec3(self.centre, "Sphere.centre"))
        object.__setattr__(self, "radius", _positive(self.radius, "Sphere.radius"))
        object.__setattr__(self, "rgb", _rgb(self.rgb, "Sphere.rgb"))

    def bounding_sphere(self) -> tuple[np.ndarray, float] | None:
        return self.centre, self.radius

    def intersect(self, origin: np.ndarray, dx: np.ndarray, dy: np.ndarray, dz: np.ndarray) -> _Hit:
        dd = dx * dx + dy * dy + dz * dz
        t = _sphere_t(origin, dx, dy, dz, dd, self.centre, self.radius)
        finite = np.where(np.isfinite(t), t, 0.0)
        nx = (origin[0] + finite * dx - self.centre[0]) / self.radius
        ny = (origin[1] + finite * dy - self.centre[1]) / self.radius
        nz = (origin[2] + finite * dz - self.centre[2]) / self.radius
        return t, nx, ny, nz, self.rgb


@dataclass(frozen=True)
class Capsule:
    """Points within ``radius`` (metres) of the segment ``p0``–``p1`` (world metres), ``rgb``."""

    p0: np.ndarray
    p1: np.ndarray
    radius: float
    rgb: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "p0", _vec3(self.p0, "Capsule.p0"))
        object.__setattr__(self, "p1", _vec3(self.p1, "Capsule.p1"))
        object.__setattr__(self, "radius", _positive(self.radius, "Capsule.radius"))
        object.__setattr__(self, "rgb", _rgb(self.rgb, "Capsule.rgb"))

    def bounding_sphere(self) -> tuple[np.ndarray, float] | None:
        half = 0.5 * float(np.linalg.norm(self.p1 - self.p0))
        return 0.5 * (self.p0 + self.p1), half + self.radius

    def intersect(self, origin: np.ndarray, dx: np.ndarray, dy: np.ndarray, dz: np.ndarray) -> _Hit:
        # The capsule is the union of a finite cylinder and two end spheres; the first hit of
        # the union is the smallest of their first hits (the camera is outside all three).
        r = self.radius
        ba = self.p1 - self.p0
        oa = origin - self.p0
        baba = float(ba @ ba)
        baoa = float(ba @ oa)
        oaoa = float(oa @ oa)
        dd = dx * dx + dy * dy + dz * dz
        bard = dx * ba[0] + dy * ba[1] + dz * ba[2]
        rdoa = dx * oa[0] + dy * oa[1] + dz * oa[2]
        # |q|²·|ba|² − (q·ba)² = r²·|ba|² for q = oa + t·d: a quadratic a·t² + 2b·t + c = 0.
        a = baba * dd - bard * bard
        b = baba * rdoa - baoa * bard
        c = baba * oaoa - baoa * baoa - r * r * baba
        h = b * b - a * c
        with np.errstate(invalid="ignore", divide="ignore"):
            t_body = (-b - np.sqrt(h)) / a
        along = baoa + t_body * bard  # (P − p0)·ba at the hit
        body_ok = (h >= 0.0) & (a > 1e-12 * baba * dd) & (t_body > _NEAR_M)
        body_ok &= (along >= 0.0) & (along <= baba)
        t_body = np.where(body_ok, t_body, np.inf)
        t_cap0 = _sphere_t(origin, dx, dy, dz, dd, self.p0, r)
        t_cap1 = _sphere_t(origin, dx, dy, dz, dd, self.p1, r)
        t = np.minimum(t_body, np.minimum(t_cap0, t_cap1))

        finite = np.where(np.isfinite(t), t, 0.0)
        px = origin[0] + finite * dx
        py = origin[1] + finite * dy
        pz = origin[2] + finite * dz
        # Normal: from the nearest point of the segment to the hit point.
        s = ((px - self.p0[0]) * ba[0] + (py - self.p0[1]) * ba[1] + (pz - self.p0[2]) * ba[2])
        s = np.clip(s / baba, 0.0, 1.0) if baba > 0.0 else np.zeros_like(px)
        nx = (px - self.p0[0] - s * ba[0]) / r
        ny = (py - self.p0[1] - s * ba[1]) / r
        nz = (pz - self.p0[2] - s * ba[2]) / r
        return t, nx, ny, nz, self.rgb


Primitive = Union[Box, Sphere, Capsule]


@dataclass
class Scene:
    """Primitives to ray cast, in the world frame (metres). Build with :meth:`add`.

    Example:
        >>> scene = Scene().add(Box([-3, 0, -3], [3, 2.6, 3], (200, 200, 200), inside=True))
        >>> len(scene.boxes), len(scene.primitives)
        (1, 1)
    """

    boxes: list[Box] = field(default_factory=list)
    spheres: list[Sphere] = field(default_factory=list)
    capsules: list[Capsule] = field(default_factory=list)

    def add(self, *items: Primitive | Iterable[Primitive]) -> Scene:
        """Adds primitives (or iterables of them, e.g. :func:`standing_person`); returns self."""
        for item in items:
            if isinstance(item, Box):
                self.boxes.append(item)
            elif isinstance(item, Sphere):
                self.spheres.append(item)
            elif isinstance(item, Capsule):
                self.capsules.append(item)
            elif isinstance(item, Iterable) and not isinstance(item, (str, bytes)):
                self.add(*item)
            else:
                raise TypeError(f"Scene.add: expected Box, Sphere, Capsule or an iterable of "
                                f"them, got {type(item).__name__}")
        return self

    @property
    def primitives(self) -> tuple[Primitive, ...]:
        """All primitives: boxes, then spheres, then capsules."""
        return (*self.boxes, *self.spheres, *self.capsules)


# --------------------------------------------------------------------------------------------
# Camera poses


def level_camera(
    position_in_world: Any,
    pitch_rad: float = 0.0,
    yaw_rad: float = 0.0,
    roll_rad: float = 0.0,
) -> np.ndarray:
    """``world_from_camera`` (4, 4) float64 of an OpenCV camera at ``position_in_world`` (metres).

    Rotation = Rx(pitch) · Ry(yaw) · Rz(roll) · diag(−1, −1, 1): the paper's R = Rx(φ)Ry(θ)Rz(ψ)
    about the world axes, applied after the fixed axis change of a level camera looking along
    world +Z (its x axis is world −X, its y axis world −Y, its z axis world +Z). Positive pitch
    tilts the view down; positive yaw turns it towards world +X.

    Example:
        >>> m = level_camera([0.0, 1.6, 0.0])
        >>> (m @ [0.0, 0.0, 2.0, 1.0]).round(6).tolist()   # 2 m ahead of the camera
        [0.0, 1.6, 2.0, 1.0]
    """
    return camera_pose(_vec3(position_in_world, "position_in_world"), pitch_rad=pitch_rad,
                       yaw_rad=yaw_rad, roll_rad=roll_rad)


# --------------------------------------------------------------------------------------------
# Scenes

_SKIN = (224, 172, 140)
_HAIR = (60, 40, 30)
_SHIRT = (40, 90, 160)
_TROUSERS = (55, 55, 70)
_SHOES = (25, 25, 25)


def standing_person(
    position_in_world: Any, heading_rad: float, height_m: float = 1.75
) -> list[Primitive]:
    """A standing person of ``height_m`` as capsules and spheres (world frame, metres).

    ``position_in_world`` (3,) is the point on the floor between the feet (its y is the floor
    height); ``heading_rad`` turns the body about world +Y: 0 faces world +Z, π faces world −Z
    (towards a camera at the origin looking along +Z). Proportions follow common anthropometric
    fractions of stature; the arms hang about 12° away from the body, the elbows a little bent.
    Parts: head, neck, shoulder girdle, torso (two capsules side by side), pelvis, upper arms,
    forearms, hands, thighs, shins, feet.

    Example:
        >>> parts = standing_person([0.0, 0.0, 2.5], np.pi)
        >>> top = max(p.p1[1] + p.radius for p in parts if isinstance(p, Capsule))
        >>> bool(abs(top - 1.75) < 0.03)
        True
    """
    origin = _vec3(position_in_world, "position_in_world")
    h = _positive(height_m, "height_m")
    yaw = rotation_y(float(heading_rad))

    def world(x: float, y: float, z: float) -> np.ndarray:
        # Local frame: +X is the person's left, +Y up, +Z forward; in units of stature.
        return origin + yaw @ (h * np.array([x, y, z]))

    def capsule(a: tuple[float, float, float], b: tuple[float, float, float],
                radius: float, rgb: tuple[int, int, int]) -> Capsule:
        return Capsule(world(*a), world(*b), radius * h, rgb)

    parts: list[Primitive] = [
        capsule((0.0, 0.895, 0.0), (0.0, 0.940, 0.0), 0.052, _SKIN),  # head
        Sphere(world(0.0, 0.955, -0.010), 0.046 * h, _HAIR),  # back/top of the head (hair)
        capsule((0.0, 0.800, 0.0), (0.0, 0.870, 0.0), 0.030, _SKIN),  # neck
        capsule((-0.105, 0.800, 0.0), (0.105, 0.800, 0.0), 0.040, _SHIRT),  # shoulder girdle
        capsule((-0.045, 0.580, 0.0), (-0.045, 0.770, 0.0), 0.070, _SHIRT),  # torso, right
        capsule((0.045, 0.580, 0.0), (0.045, 0.770, 0.0), 0.070, _SHIRT),  # torso, left
        capsule((-0.055, 0.540, 0.0), (0.055, 0.540, 0.0), 0.068, _TROUSERS),  # pelvis
    ]
    abduction = np.radians(12.0)
    for side in (-1.0, 1.0):  # −1: right, +1: left
        shoulder = np.array([side * 0.130, 0.815, 0.0])
        elbow = shoulder + 0.186 * np.array([side * np.sin(abduction), -np.cos(abduction), 0.0])
        # Forearm: a little further out and bent 15° forward at the elbow.
        fore = np.array([side * np.sin(abduction + 0.05), -np.cos(np.radians(15.0)),
                         np.sin(np.radians(15.0))])
        wrist = elbow + 0.146 * fore / np.linalg.norm(fore)
        hand_end = wrist + 0.075 * fore / np.linalg.norm(fore)
        hip = np.array([side * 0.052, 0.530, 0.0])
        knee = np.array([side * 0.056, 0.285, 0.005])
        ankle = np.array([side * 0.058, 0.045, 0.0])
        parts += [
            capsule(tuple(shoulder), tuple(elbow), 0.025, _SHIRT),  # upper arm
            capsule(tuple(elbow), tuple(wrist), 0.021, _SKIN),  # forearm
            capsule(tuple(wrist), tuple(hand_end), 0.020, _SKIN),  # hand
            capsule(tuple(hip), tuple(knee), 0.037, _TROUSERS),  # thigh
            capsule(tuple(knee), tuple(ankle), 0.028, _TROUSERS),  # shin
            capsule((side * 0.058, 0.024, -0.025), (side * 0.064, 0.024, 0.105), 0.021,
                    _SHOES),  # foot
        ]
    return parts


def room_scene(person_distance_m: float = 2.5, seed: int = 0) -> Scene:
    """A furnished room with one standing person facing a camera at (0, 1.6, 0) looking at +Z.

    The room is the inside of the box x ∈ [−3, 3], y ∈ [0, 2.6], z ∈ [−1, 5] (extended behind the
    person if ``person_distance_m`` > 3.5), with a checkered floor. A table (0.8 × 0.74 × 1.2 m)
    stands between the camera and the person but to the side (x ∈ [0.6, 1.4]) so that it does not
    hide the body; ``seed`` places a few clutter boxes along the side and back walls, away from
    the line of sight to the person. The person (1.75 m) stands at (0, 0, ``person_distance_m``)
    facing the camera.

    Example:
        >>> scene = room_scene(2.5, seed=1)
        >>> scene.boxes[0].inside, len(scene.capsules) > 10
        (True, True)
    """
    distance = _positive(person_distance_m, "person_distance_m")
    rng = np.random.default_rng(seed)
    far_z = max(5.0, distance + 1.5)
    scene = Scene()
    scene.add(Box([-3.0, 0.0, -1.0], [3.0, 2.6, far_z], (205, 200, 190), inside=True,
                  checker_m=0.5))
    table_z = 0.5 * distance
    scene.add(Box([0.6, 0.0, table_z - 0.6], [1.4, 0.74, table_z + 0.6], (140, 100, 60)))
    for index in range(6):
        size = rng.uniform([0.3, 0.3, 0.3], [0.9, 1.8, 0.9])
        colour = rng.integers(60, 230, size=3)
        wall = index % 3  # 0: right wall (−X), 1: left wall (+X), 2: back wall
        if wall < 2:
            x_lo = -3.0 if wall == 0 else 3.0 - size[0]
            z_lo = rng.uniform(-0.8, far_z - size[2])
        else:
            # Along the back wall, outside the band |x| < 1 behind the person.
            x_lo = rng.choice([-1.0, 1.0]) * rng.uniform(1.0, 3.0 - size[0])
            x_lo = x_lo if x_lo > 0 else x_lo - size[0]
            z_lo = far_z - size[2]
        scene.add(Box([x_lo, 0.0, z_lo], [x_lo + size[0], size[1], z_lo + size[2]], colour))
    scene.add(standing_person([0.0, 0.0, distance], np.pi))
    return scene


# --------------------------------------------------------------------------------------------
# Rendering


def _screen_rect(
    centre_in_camera: np.ndarray, radius: float, fx: float, fy: float, cx: float, cy: float,
    width: int, height: int,
) -> tuple[int, int, int, int]:
    """Pixel rectangle (v0, v1, u0, u1), half-open, holding the projection of a sphere.

    The sphere lies inside the box centre ± radius; over a box in front of the camera x/z and
    y/z take their extremes at the box's corners, which bounds the projection. A sphere that
    reaches behind the near plane gets the whole image.
    """
    x, y, z = centre_in_camera
    if z - radius <= 1e-3:
        return 0, height, 0, width
    zs = np.array([z - radius, z + radius])
    us = fx * np.concatenate([(x - radius) / zs, (x + radius) / zs]) + cx
    vs = fy * np.concatenate([(y - radius) / zs, (y + radius) / zs]) + cy
    u0 = int(np.clip(np.floor(us.min()) - 1, 0, width))
    u1 = int(np.clip(np.ceil(us.max()) + 2, 0, width))
    v0 = int(np.clip(np.floor(vs.min()) - 1, 0, height))
    v1 = int(np.clip(np.ceil(vs.max()) + 2, 0, height))
    return v0, v1, u0, u1


def render(scene: Scene, intrinsics: Any, world_from_camera: Any) -> tuple[np.ndarray, np.ndarray]:
    """Ray casts ``scene`` from a pinhole camera; one ray through every pixel centre.

    Args:
        scene: the primitives (world frame, metres).
        intrinsics: any object with ``fx, fy, cx, cy`` (pixels) and ``width, height`` (e.g.
            ``mutualmocap.Intrinsics``). Integer pixel coordinates are pixel centres.
        world_from_camera: (4, 4) rigid transform, p_world = world_from_camera @ p_camera; the
            camera frame has OpenCV axes (x right, y down, z forward).

    Returns:
        ``(depth_m, rgb)``: depth_m (H, W) float32, the camera-frame z (metres) of the nearest
        surface along each pixel's ray, 0 where nothing is hit; rgb (H, W, 3) uint8, the surface
        colours with a simple Lambert shading, black where nothing is hit.

    A 640×480 frame of :func:`room_scene` renders in a few tens of milliseconds.
    """
    fx, fy = float(intrinsics.fx), float(intrinsics.fy)
    cx, cy = float(intrinsics.cx), float(intrinsics.cy)
    width, height = int(intrinsics.width), int(intrinsics.height)
    if width <= 0 or height <= 0 or not (fx > 0 and fy > 0):
        raise ValueError(f"intrinsics: expected fx, fy > 0 and a positive size, got "
                         f"fx={fx}, fy={fy}, width={width}, height={height}")
    pose = np.asarray(world_from_camera, dtype=np.float64)
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise ValueError(f"world_from_camera: expected a finite (4, 4) matrix, got shape "
                         f"{pose.shape}")
    rotation, origin = pose[:3, :3], pose[:3, 3].copy()

    # Ray directions in the world: R · ((u − cx)/fx, (v − cy)/fy, 1), one per pixel.
    x_cam = ((np.arange(width) - cx) / fx)[None, :]
    y_cam = ((np.arange(height) - cy) / fy)[:, None]
    dx = rotation[0, 0] * x_cam + rotation[0, 1] * y_cam + rotation[0, 2]
    dy = rotation[1, 0] * x_cam + rotation[1, 1] * y_cam + rotation[1, 2]
    dz = rotation[2, 0] * x_cam + rotation[2, 1] * y_cam + rotation[2, 2]

    best_t = np.full((height, width), np.inf)
    normal = np.zeros((3, height, width))
    colour = np.zeros((height, width, 3))
    for primitive in scene.primitives:
        bound = primitive.bounding_sphere()
        if bound is None:
            v0, v1, u0, u1 = 0, height, 0, width
        else:
            centre_in_camera = rotation.T @ (bound[0] - origin)
            v0, v1, u0, u1 = _screen_rect(centre_in_camera, bound[1], fx, fy, cx, cy,
                                          width, height)
        if v1 <= v0 or u1 <= u0:
            continue
        block = (slice(v0, v1), slice(u0, u1))
        t, nx, ny, nz, rgb = primitive.intersect(origin, dx[block], dy[block], dz[block])
        closer = t < best_t[block]
        if not closer.any():
            continue
        best_t[block][closer] = t[closer]
        normal[0][block][closer] = nx[closer]
        normal[1][block][closer] = ny[closer]
        normal[2][block][closer] = nz[closer]
        rgb = np.broadcast_to(np.asarray(rgb, dtype=np.float64), t.shape + (3,))
        colour[block][closer] = rgb[closer]

    hit = np.isfinite(best_t)
    depth_m = np.where(hit, best_t, 0.0).astype(np.float32)
    lambert = np.clip(np.tensordot(_LIGHT, normal, axes=1), 0.0, 1.0)
    shade = np.where(hit, _AMBIENT + (1.0 - _AMBIENT) * lambert, 0.0)
    rgb_out = np.clip(np.rint(colour * shade[..., None]), 0, 255).astype(np.uint8)
    return depth_m, rgb_out
