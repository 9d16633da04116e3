"""Gravity from the floor (issue 7; docs/sources.md): a plain depth camera, with no IMU and no
tracked pose, still gets a level Base when it sees the floor.

The floor is found by RANSAC on the camera's points: planes through three random points, kept
when their normal is within ``max_tilt_deg`` of the camera's own "up" (−y in OpenCV axes: the
image's top) and the camera is above them. The plane with the most support wins, unless a
parallel plane at least 0.2 m lower has a quarter of its support: then that one, the floor
under a table top. The winner is refined by a least-squares fit to its inliers
weighted by the sensor's noise at each point's depth (the normal is the smallest principal
axis of the weighted scatter), three times.
Gravity in the camera is the plane's downward normal; the camera's height is its distance to
the plane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..camera import Intrinsics
from ..geometry import camera_pose, rigid, rotation_between

__all__ = ["Floor", "find_floor", "world_from_camera_on_floor"]


@dataclass(frozen=True)
class Floor:
    """gravity_in_camera (3,): unit vector, down; height_m: the camera's height above the
    floor; inliers: points on it (of the sampled ones); share: inliers / points sampled."""

    gravity_in_camera: np.ndarray
    height_m: float
    inliers: int
    share: float


def find_floor(depth_m: np.ndarray, intrinsics: Intrinsics, *, max_tilt_deg: float = 50.0, stride: int = 3,
               band_m: float = 0.03, min_share: float = 0.1, min_height_m: float = 0.3, iterations: int = 300,
               seed: int = 0) -> Floor | None:
    """The floor in a depth image (H, W) float32 metres, or None when no plane qualifies.

    max_tilt_deg: how far the camera may be pitched or rolled (the floor's normal from the
    image's up). stride: every stride-th pixel in x and y is used. band_m: a point within this
    of the plane supports it (the Xtion's noise at 4 m is about 2 cm). min_share: the share of
    the points the floor must hold. min_height_m: the camera is at least this far above it."""
    K = intrinsics
    depth = np.asarray(depth_m, dtype=np.float32)
    if depth.shape != K.shape:
        raise ValueError(f"depth_m: expected shape {K.shape} to match the intrinsics, got {depth.shape}")
    if not 0 < max_tilt_deg < 90:
        raise ValueError(f"max_tilt_deg: expected (0, 90) degrees, got {max_tilt_deg}")
    v, u = np.mgrid[0:K.height:stride, 0:K.width:stride]
    z = depth[v, u].astype(np.float64)
    valid = (z > 0.3) & (z < 8.0)
    if np.count_nonzero(valid) < 100:
        return None
    grid = np.stack([(u - K.cx) * z / K.fx, (v - K.cy) * z / K.fy, z], axis=-1)
    points = grid[valid]
    rng = np.random.default_rng(seed)
    # half the triplets anywhere, half within a few pixels of each other: a floor that fills
    # only a few per cent of the image is still sampled, since nearby points share a surface
    global_picks = points[rng.integers(len(points), size=(iterations // 2, 3))]
    rows, cols = np.nonzero(valid)
    seeds = rng.integers(len(rows), size=iterations - iterations // 2)
    reach = max(2, 24 // stride)
    around = []
    for _ in range(2):
        r = np.clip(rows[seeds] + rng.integers(-reach, reach + 1, len(seeds)), 0, valid.shape[0] - 1)
        c = np.clip(cols[seeds] + rng.integers(-reach, reach + 1, len(seeds)), 0, valid.shape[1] - 1)
        around.append((r, c))
    local_ok = valid[around[0]] & valid[around[1]]
    local_picks = np.stack([grid[rows[seeds], cols[seeds]], grid[around[0]], grid[around[1]]], axis=1)[local_ok]
    picks = np.concatenate([global_picks, local_picks])
    a, b, c = picks[:, 0], picks[:, 1], picks[:, 2]
    normals = np.cross(b - a, c - a)
    lengths = np.linalg.norm(normals, axis=1)
    ok = lengths > 1e-6
    normals, a = normals[ok] / lengths[ok, None], a[ok]
    # orient every normal up (towards the camera's side): then the camera's height is d > 0
    offsets = -np.sum(normals * a, axis=1)          # n·p + d = 0 on the plane
    flip = offsets < 0
    normals[flip], offsets[flip] = -normals[flip], -offsets[flip]
    up_in_camera = np.array([0.0, -1.0, 0.0])
    upright = normals @ up_in_camera > math.cos(math.radians(max_tilt_deg))
    planes = [(n, d) for n, d, keep_it in zip(normals, offsets, upright) if keep_it and d > min_height_m]
    if not planes:
        return None
    support = np.array([np.count_nonzero(np.abs(points @ n + d) < band_m) for n, d in planes])
    enough = support >= max(min_share * len(points), 50)
    if not enough.any():
        return None
    best = int(np.argmax(support))
    # a table top or a seat may hold more points than the floor: a parallel plane at least
    # 0.2 m lower with a quarter of the support is the floor under it
    n_best, d_best = planes[best]
    lower = [i for i, (n, d) in enumerate(planes)
             if enough[i] and n @ n_best > math.cos(math.radians(5.0)) and d > d_best + 0.2
             and support[i] >= 0.25 * support[best]]
    if lower:
        best = max(lower, key=lambda i: support[i])
    n, d = planes[best]
    # refinement: a weighted least-squares plane over the points within each one's noise. A
    # structured-light sensor's depth noise grows as z² (docs/synthetic-world.md), so far
    # points get a wider band and less weight; three rounds let the plane settle
    z = points[:, 2]
    tolerance = band_m / 3 + 0.003 * z * z
    weight = 1.0 / tolerance ** 2
    centre = None
    for _ in range(3):
        near = np.abs(points @ n + d) < tolerance
        if np.count_nonzero(near) < 3:
            return None
        w = weight[near]
        centre = (points[near] * w[:, None]).sum(axis=0) / w.sum()
        spread = points[near] - centre
        _, axes = np.linalg.eigh((spread * w[:, None]).T @ spread)
        n = axes[:, 0] if axes[:, 0] @ up_in_camera > 0 else -axes[:, 0]
        d = -float(n @ centre)
    if d <= min_height_m or n @ up_in_camera <= math.cos(math.radians(max_tilt_deg)):
        return None
    count = int(np.count_nonzero(np.abs(points @ n + d) < tolerance))
    if count < min_share * len(points):
        return None
    return Floor(gravity_in_camera=-n, height_m=d, inliers=count, share=count / len(points))


def world_from_camera_on_floor(floor: Floor) -> np.ndarray:
    """A camera pose from the floor alone: gravity along the world's −Y and the camera at its
    height above the floor (y = 0), at x = z = 0, heading +Z. The rotation is the smallest that
    levels the camera (the floor says nothing of the heading, and a level Base needs none)."""
    # level_from_camera takes the camera's measured down onto a level camera's (+y, OpenCV)
    level_from_camera = rotation_between(floor.gravity_in_camera, np.array([0.0, 1.0, 0.0]))
    world_from_level = camera_pose((0.0, floor.height_m, 0.0))
    return world_from_level @ rigid(level_from_camera, np.zeros(3))
