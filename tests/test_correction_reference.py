"""mutualmocap.DepthCorrector against the NumPy reference of docs/correction.md.

Agreement means: exactly the same set of empty (0) pixels, depth within 1 mm where both have
one, and colour within 1 level where both have a pixel. The specification lets the kernel
evaluate the projection in float32, so where that may legitimately round a projected position
to the neighbouring 1/256 pixel, or order two depths closer than float32 resolves, the answer
of that variant of the reference is accepted too, pixel by pixel (``other_way`` and
``ties_other_way`` of ``reference_correct``). Every failure says how many pixels disagree and
where.

The first group of tests checks the reference itself against closed-form answers, so they run
without the compiled package.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # works under any pytest import mode
from reference_correction import Pinhole, is_pure_rotation, reference_correct

try:
    import mutualmocap as mm
except ImportError:  # the reference's own tests still run
    mm = None

needs_core = pytest.mark.skipif(
    mm is None or not hasattr(mm, "DepthCorrector"), reason="mutualmocap is not installed"
)

DEPTH_TOL_M = 1e-3
COLOUR_TOL = 1
THRESHOLD_M = 0.10
FILLS = ("splat", "mesh")


# ----------------------------------------------------------------------------- scenes


def pinhole(width, height, rng=None, focal_scale=0.9):
    """Intrinsics with the principal point near the centre (randomised when rng is given)."""
    fx = focal_scale * width
    fy = fx
    cx, cy = (width - 1) / 2, (height - 1) / 2
    if rng is not None:
        fx *= rng.uniform(0.85, 1.15)
        fy = fx * rng.uniform(0.97, 1.03)
        cx += rng.uniform(-2.0, 2.0)
        cy += rng.uniform(-2.0, 2.0)
    return Pinhole(fx, fy, cx, cy, width, height)


def half_resolution(K):
    """The same camera at half the resolution (pixel centres at integers, as OpenCV)."""
    return Pinhole(
        K.fx / 2,
        K.fy / 2,
        (K.cx + 0.5) / 2 - 0.5,
        (K.cy + 0.5) / 2 - 0.5,
        K.width // 2,
        K.height // 2,
    )


def rotation(axis, angle_rad):
    axis = np.asarray(axis, np.float64)
    axis = axis / np.linalg.norm(axis)
    x, y, z = axis
    cross = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + np.sin(angle_rad) * cross + (1 - np.cos(angle_rad)) * cross @ cross


def rigid(R=None, t=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3] = np.eye(3) if R is None else R
    T[:3, 3] = t
    return T


def random_pose(rng, max_angle_deg=40.0, max_translation_m=0.5):
    R = rotation(rng.normal(size=3), np.radians(rng.uniform(0, max_angle_deg)))
    direction = rng.normal(size=3)
    t = direction / np.linalg.norm(direction) * rng.uniform(0, max_translation_m)
    return rigid(R, t)


def random_depth(rng, width, height):
    """A smooth surface (neighbours under 9 cm apart) with objects in front of and behind it
    (steps of 0.3 to 1.2 m) and holes, redrawn until no two neighbours (diagonals included)
    differ by within 5 mm of the 10 cm threshold, so that no test hangs on a rounding."""
    while True:
        depth = _random_depth_once(rng, width, height)
        d = depth.astype(np.float64)
        pairs = [(d[:, :-1], d[:, 1:]), (d[:-1, :], d[1:, :]), (d[:-1, :-1], d[1:, 1:]),
                 (d[:-1, 1:], d[1:, :-1])]  # fmt: skip
        if not any(
            ((a > 0) & (b > 0) & (np.abs(np.abs(a - b) - THRESHOLD_M) < 0.005)).any()
            for a, b in pairs
        ):
            return depth


def _random_depth_once(rng, width, height):
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    depth = rng.uniform(1.2, 3.0) + rng.uniform(-0.006, 0.006) * u + rng.uniform(-0.006, 0.006) * v
    for _ in range(3):
        wavelength = rng.uniform(30.0, 80.0)
        angle = rng.uniform(0, np.pi)
        phase = rng.uniform(0, 2 * np.pi)
        amplitude = rng.uniform(0.0, 0.08)
        along = u * np.cos(angle) + v * np.sin(angle)
        depth += amplitude * np.sin(2 * np.pi * along / wavelength + phase)
    for _ in range(rng.integers(1, 4)):  # depth edges
        step = rng.uniform(0.3, 1.2) * rng.choice([-1.0, 1.0])
        if rng.random() < 0.5:  # a disc
            cu, cv = rng.uniform(0, width), rng.uniform(0, height)
            radius = rng.uniform(3, width / 2)
            region = (u - cu) ** 2 + (v - cv) ** 2 < radius**2
        else:  # a half plane
            a = rng.uniform(0, 2 * np.pi)
            offset = rng.uniform(-10, 10)
            region = (u - width / 2) * np.cos(a) + (v - height / 2) * np.sin(a) > offset
        depth = np.where(region, np.maximum(depth + step, 0.5), depth)
    depth[rng.random(depth.shape) < rng.uniform(0.0, 0.08)] = 0  # dropouts
    u0, v0 = rng.integers(0, width), rng.integers(0, height)  # a missing patch
    depth[v0 : v0 + rng.integers(1, 8), u0 : u0 + rng.integers(1, 12)] = 0
    return depth.astype(np.float32)


def random_rgb(rng, width, height):
    return rng.integers(0, 256, (height, width, 3), dtype=np.uint8)


def plane_depth(K, normal, offset_m):
    """Depth of the plane {p : normal · p = offset_m} (camera frame) at every pixel, 0 where the
    ray misses it (or meets it behind the camera)."""
    v, u = np.mgrid[0 : K.height, 0 : K.width].astype(np.float64)
    rays = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u)])
    denominator = np.tensordot(np.asarray(normal, np.float64), rays, axes=1)
    with np.errstate(divide="ignore"):
        depth = offset_m / denominator
    return np.where(np.isfinite(depth) & (depth > 0), depth, 0).astype(np.float32)


# ----------------------------------------------------------------------------- comparing


def _where(mask, limit=8):
    rows, cols = np.nonzero(mask)
    listed = ", ".join(f"({r},{c})" for r, c in zip(rows[:limit], cols[:limit]))
    return listed + (", ..." if rows.size > limit else "")


def _differences(depth, rgb, ref_depth, ref_rgb):
    """Per-pixel masks of the ways the core's output differs from one reference output."""
    both = (depth > 0) & (ref_depth > 0)
    error = np.where(both, np.abs(depth - ref_depth), 0.0)
    masks = {
        "empty in the core, not in the reference": (depth == 0) & (ref_depth > 0),
        "filled by the core, empty in the reference": (depth > 0) & (ref_depth == 0),
        f"depth off by more than {DEPTH_TOL_M * 1e3:g} mm": error > DEPTH_TOL_M,
    }
    if ref_rgb is not None:
        colour_error = np.abs(rgb.astype(int) - ref_rgb.astype(int)).max(axis=2)
        masks[f"colour off by more than {COLOUR_TOL}"] = both & (colour_error > COLOUR_TOL)
        masks["empty but not black"] = (depth == 0) & (rgb.max(axis=2) > 0)
    return masks, error


def disagreements(depth, references, rgb=None, label=""):
    """Describe how the core's ``depth``/``rgb`` differ from the reference; '' if they agree.

    ``references`` is a list of (depth, rgb) pairs: the plain reference first, then variants
    the specification equally allows to a float32 kernel (see ``other_way`` and
    ``ties_other_way`` in ``reference_correct``). A pixel agrees if it matches any of them.
    """
    depth = np.asarray(depth, np.float64)
    ref_depth, ref_rgb = references[0]
    if depth.shape != ref_depth.shape:
        return f"{label}: shape {depth.shape} != reference {ref_depth.shape}"
    if ref_rgb is not None and rgb is None:
        return f"{label}: no colour image came back"
    agrees_somewhere = np.zeros(depth.shape, bool)
    for variant_depth, variant_rgb in references:
        masks, _ = _differences(depth, rgb, np.asarray(variant_depth, np.float64), variant_rgb)
        agrees_somewhere |= ~np.logical_or.reduce(list(masks.values()))
    masks, error = _differences(depth, rgb, np.asarray(ref_depth, np.float64), ref_rgb)
    problems = []
    for what, mask in masks.items():
        mask = mask & ~agrees_somewhere
        if mask.any():
            detail = f" (max {error[mask].max() * 1e3:.3f} mm)" if "depth" in what else ""
            problems.append(f"{mask.sum()} pixels {what}{detail} at (row,col) {_where(mask)}")
    if not problems:
        return ""
    return f"{label}: " + "; ".join(problems)


def pure_rotation_pose(rng, max_angle_deg=40.0):
    """camera_from_base of a Base at the camera (the default "level" Base): rotation only."""
    pose = random_pose(rng, max_angle_deg=max_angle_deg)
    pose[:3, 3] = 0.0
    return pose


# ----------------------------------------------------------------------------- the reference alone


@pytest.mark.parametrize("fill", FILLS)
def test_reference_identity_returns_input(fill):
    rng = np.random.default_rng(1)
    K = pinhole(37, 23, rng)
    depth = random_depth(rng, K.width, K.height)
    rgb = random_rgb(rng, K.width, K.height)
    out, out_rgb = reference_correct(depth, K, np.eye(4), fill, THRESHOLD_M, rgb=rgb)
    assert np.array_equal(out, depth)
    assert np.array_equal(out_rgb, np.where((depth > 0)[..., None], rgb, 0))


@pytest.mark.parametrize("fill", FILLS)
def test_reference_translated_plane(fill):
    # a fronto-parallel plane at 2 m seen from a base 4 cm to the right and 0.5 m behind the
    # camera: the plane is at 2.5 m and pixel u lands at cx + 0.8 (u - cx) - 0.8 (rows alike
    # without the shift); cx, cy are chosen so that no pixel lands near a half-pixel.
    K = Pinhole(50.0, 50.0, 31.3, 23.2, 64, 48)
    depth = np.full((48, 64), 2.0, np.float32)
    base_from_camera = rigid(t=(-0.04, 0.0, 0.5))
    out, _ = reference_correct(depth, K, np.linalg.inv(base_from_camera), fill, THRESHOLD_M)
    assert np.all(out[out > 0] == np.float32(2.5))
    v, u = np.mgrid[0:48, 0:64]
    landed_u = np.floor(K.cx + 0.8 * (u - K.cx) - 0.8 + 0.5).astype(int)
    landed_v = np.floor(K.cy + 0.8 * (v - K.cy) + 0.5).astype(int)
    expected = np.zeros((48, 64), bool)
    expected[landed_v, landed_u] = True
    rows, cols = np.nonzero(expected.any(axis=1))[0], np.nonzero(expected.any(axis=0))[0]
    if fill == "splat":
        assert np.array_equal(out > 0, expected)
    else:  # the mesh fills the whole rectangle spanned by the landed points, and nothing more
        box = np.zeros((48, 64), bool)
        box[rows.min() : rows.max() + 1, cols.min() : cols.max() + 1] = True
        assert np.array_equal(out > 0, box)


def test_reference_mesh_of_a_tilted_plane_is_the_plane():
    """Triangles reproduce a plane seen from the Base camera (perspective-correct depth); points,
    which sit up to half a pixel from their pixel centre, can only be nearer."""
    K = Pinhole(45.0, 45.0, 31.5, 23.5, 64, 48)
    normal_in_camera = np.array([0.3, -0.2, 1.0])
    normal_in_camera /= np.linalg.norm(normal_in_camera)
    offset_m = 2.0
    depth = plane_depth(K, normal_in_camera, offset_m)
    base_from_camera = rigid(rotation([0.2, 1.0, 0.1], np.radians(20)), (0.2, -0.05, 0.1))
    out, _ = reference_correct(depth, K, np.linalg.inv(base_from_camera), "mesh", THRESHOLD_M)
    # the same plane in the Base frame: n_b = R n, offset_b = offset + n_b · t
    normal_in_base = base_from_camera[:3, :3] @ normal_in_camera
    offset_in_base = offset_m + normal_in_base @ base_from_camera[:3, 3]
    truth = plane_depth(K, normal_in_base, offset_in_base).astype(np.float64)
    filled = out > 0
    assert filled.sum() > 0.5 * filled.size
    slope = np.abs(np.gradient(truth)[0]) + np.abs(np.gradient(truth)[1])
    error = np.where(filled, out - truth, 0.0)
    # at the footprint's border only points cover a pixel: off by up to half a pixel's slope
    assert (np.abs(error) <= 0.5 * slope + 1e-4).all()
    inside = filled.copy()  # inside, a triangle covers every pixel centre and points are nearer
    inside[1:-1, 1:-1] &= (
        filled[:-2, 1:-1] & filled[2:, 1:-1] & filled[1:-1, :-2] & filled[1:-1, 2:]
    )
    inside[[0, -1], :] = inside[:, [0, -1]] = False
    assert inside.sum() > 0.4 * filled.size
    snapping = slope / 256 + 2e-5  # the corners moved by up to 1/512 pixel in u and in v
    assert (error[inside] <= snapping[inside]).all()
    assert (np.abs(error[inside]) <= snapping[inside]).mean() > 0.4


def intrinsics(K):
    return mm.Intrinsics(fx=K.fx, fy=K.fy, cx=K.cx, cy=K.cy, width=K.width, height=K.height)


def run_core(
    depth,
    K_in,
    camera_from_base,
    fill,
    K_out=None,
    rgb=None,
    threads=1,
    depth_scale_m=0.001,
    threshold_m=THRESHOLD_M,
):
    corrector = mm.DepthCorrector(
        intrinsics(K_in),
        fill=fill,
        fill_threshold_m=threshold_m,
        threads=threads,
        out_intrinsics=None if K_out is None else intrinsics(K_out),
        depth_scale_m=depth_scale_m,
    )
    frame = corrector.correct(depth, np.eye(4), np.asarray(camera_from_base, np.float64), rgb=rgb)
    np.testing.assert_allclose(frame.camera_from_base, camera_from_base, atol=1e-12)
    out = np.asarray(frame.depth_m)
    assert out.dtype == np.float32
    return out, (None if frame.rgb is None else np.asarray(frame.rgb))


def check(depth, K_in, camera_from_base, fill, K_out=None, rgb=None, label="", **core_kwargs):
    """Run the core and the reference on one scene; '' if they agree, else what differs."""
    scale = core_kwargs.get("depth_scale_m", 0.001)
    ref_kwargs = {"K_out": K_out, "rgb": rgb, "depth_scale_m": scale}
    threshold_m = core_kwargs.get("threshold_m", THRESHOLD_M)
    references = [
        reference_correct(depth, K_in, camera_from_base, fill, threshold_m, **ref_kwargs),
        reference_correct(
            depth, K_in, camera_from_base, fill, threshold_m, other_way=True, **ref_kwargs
        ),
        reference_correct(
            depth, K_in, camera_from_base, fill, threshold_m, ties_other_way=True, **ref_kwargs
        ),
    ]
    if fill == "mesh" and is_pure_rotation(camera_from_base, K_in, K_in if K_out is None else K_out):
        # Pixels whose input position lies within float32 error of a square's edge or diagonal
        # may take the triangle on either side.
        for nudge in ROTATION_NUDGES:
            references.append(
                reference_correct(
                    depth, K_in, camera_from_base, fill, threshold_m, rotation_nudge=nudge,
                    **ref_kwargs,
                )
            )
    out, out_rgb = run_core(
        depth, K_in, camera_from_base, fill, K_out=K_out, rgb=rgb, **core_kwargs
    )
    return disagreements(out, references, out_rgb, label=f"{label} fill={fill}")


RANDOM_CASES = [(64, 48, seed) for seed in range(16)] + [(37, 23, seed) for seed in range(16, 32)]
ROTATION_NUDGES = [(2.0, 0.0), (-2.0, 0.0), (0.0, 2.0), (0.0, -2.0), (2.0, -2.0), (-2.0, 2.0)]


@pytest.mark.parametrize("fill", FILLS)
@needs_core
def test_random_scenes_match_reference(fill):
    failures = []
    for width, height, seed in RANDOM_CASES:
        rng = np.random.default_rng(seed)
        K = pinhole(width, height, rng)
        depth = random_depth(rng, width, height)
        pose = random_pose(rng)
        failures.append(check(depth, K, pose, fill, label=f"seed={seed} {width}x{height}"))
    failures = [f for f in failures if f]
    assert not failures, f"{len(failures)} of {len(RANDOM_CASES)} scenes disagree:\n" + "\n".join(
        failures
    )


def analytic_scenes():
    K = Pinhole(45.0, 45.0, 31.5, 23.5, 64, 48)
    tilted = plane_depth(K, np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0]), 2.0)
    v, u = np.mgrid[0:48, 0:64]
    two_planes = np.where((u >= 20) & (u < 44) & (v >= 10) & (v < 38), 1.5, 3.0).astype(np.float32)
    wall = np.full((48, 64), 2.0, np.float32)
    yield (
        "tilted plane, rotated",
        K,
        tilted,
        rigid(rotation([0.2, 1.0, 0.1], np.radians(20)), (0.2, -0.05, 0.1)),
    )
    yield "tilted plane, identity", K, tilted, np.eye(4)
    for t in ((0.3, 0.0, 0.0), (0.0, -0.25, 0.0), (0.2, 0.1, -0.4)):
        # occlusion edges: the step of 1.5 m is never meshed; the disoccluded strip stays empty
        yield f"two planes, base_from_camera t={t}", K, two_planes, np.linalg.inv(rigid(t=t))
    yield (
        "two planes, yawed",
        K,
        two_planes,
        np.linalg.inv(rigid(rotation([0, 1, 0], np.radians(25)))),
    )
    yield "roll 30 deg", K, wall, np.linalg.inv(rigid(rotation([0, 0, 1], np.radians(30))))
    # the base 1.5 m in front of the camera: the near part of this floor is behind it (NEAR_M)
    floor = plane_depth(K, np.array([0.0, 0.8, 0.6]), 1.2)  # 1.2 m at the bottom, 6.6 m at the top
    yield "floor, base 1.5 m ahead", K, floor, np.linalg.inv(rigid(t=(0.0, 0.0, -1.5)))
    # seen at a grazing angle: the wall's right edge is behind the base (NEAR_M), and points
    # just in front of the base land beyond the guard band or thousands of pixels away
    leaning_wall = plane_depth(K, np.array([0.0, 0.2, 1.0]), 2.0)
    grazing = np.linalg.inv(rigid(rotation([0, 1, 0], np.radians(60)), (0.0, 0.0, 0.22)))
    yield "grazing wall", K, leaning_wall, grazing
    # the base 1 cm in front of a slightly slanted wall: the vertices with z' >= NEAR_M make
    # triangles that cover the whole image; those with z' < NEAR_M must not take part
    slanted = (2.0 + 0.001 * (u - 32)).astype(np.float32)
    yield "base on the wall", K, slanted, np.linalg.inv(rigid(t=(0.0, 0.0, -1.99)))


@pytest.mark.parametrize("fill", FILLS)
@needs_core
def test_analytic_scenes_match_reference(fill):
    failures = [
        check(depth, K, pose, fill, label=name) for name, K, depth, pose in analytic_scenes()
    ]
    failures = [f for f in failures if f]
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("fill", FILLS)
@needs_core
def test_guard_band(fill):
    """One quad: corner a just in front of the base lands thousands of pixels to the left, the
    others (2 m further, meshed with a 2.5 m threshold) land in the image, so the quad's
    triangles are long slivers across the image, drawn only while a is inside the guard band."""
    K = Pinhole(45.0, 45.0, 31.5, 23.5, 64, 48)
    camera_from_base = np.linalg.inv(rigid(t=(-1.0, 0.0, -1.99)))
    failures = []
    for depth_a, a_inside in ((2.002, True), (2.0009, False)):  # u'(a) = -3801, -4188
        depth = np.zeros((48, 64), np.float32)
        depth[23:25, 31:33] = 4.0
        depth[23, 31] = depth_a
        ref, _ = reference_correct(depth, K, camera_from_base, fill, 2.5)
        assert ((ref > 0).sum() > 3) == (a_inside and fill == "mesh")  # more than the 3 points
        failures.append(
            check(depth, K, camera_from_base, fill, threshold_m=2.5, label=f"d(a)={depth_a}")
        )
    failures = [f for f in failures if f]
    assert not failures, "\n".join(failures)


@needs_core
def test_threshold_is_inclusive():
    """|dz| <= th meshes: two halves 62.5 mm apart (exact in binary) seen from a yawed base."""
    K = Pinhole(45.0, 45.0, 31.5, 23.5, 64, 48)
    depth = np.where(np.arange(64) < 32, 1.0, 1.0625).astype(np.float32)[None, :].repeat(48, 0)
    camera_from_base = np.linalg.inv(rigid(rotation([0, 1, 0], np.radians(20))))
    at = reference_correct(depth, K, camera_from_base, "mesh", 0.0625)[0]
    below = reference_correct(depth, K, camera_from_base, "mesh", 0.0625 - 2**-12)[0]
    assert (at > 0).sum() > (below > 0).sum()  # the step between the halves is meshed at 0.0625
    failures = [
        check(depth, K, camera_from_base, "mesh", threshold_m=th, label=f"threshold {th}")
        for th in (0.0625, 0.0625 - 2**-12)
    ]
    failures = [f for f in failures if f]
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("fill", FILLS)
@pytest.mark.parametrize("grid", ["half resolution", "every other pixel"])
@needs_core
def test_equal_depths_keep_the_first_candidate(fill, grid):
    """A fronto-parallel plane under the identity pose, into a coarser image, gives exact ties:
    "half resolution" sends four points of equal depth to each pixel (u' = u/2 - 1/4); "every
    other pixel" (u' = u/2) puts the even vertices on pixel centres, where triangles give
    exactly their depth too. Ties keep the first candidate in the visiting order."""
    rng = np.random.default_rng(7)
    K = Pinhole(40.0, 40.0, 31.5, 23.5, 64, 48)
    K_out = (
        half_resolution(K)
        if grid == "half resolution"
        else Pinhole(20.0, 20.0, 15.75, 11.75, 32, 24)
    )
    depth = np.full((48, 64), 2.0, np.float32)
    rgb = random_rgb(rng, 64, 48)
    ref, ref_rgb = reference_correct(depth, K, np.eye(4), fill, THRESHOLD_M, K_out, rgb)
    if grid == "half resolution" and fill == "splat":
        assert np.array_equal(ref_rgb, rgb[::2, ::2])  # the first of each 2x2 block
    out, out_rgb = run_core(depth, K, np.eye(4), fill, K_out=K_out, rgb=rgb)
    assert np.array_equal(out > 0, ref > 0)
    assert np.abs(out - ref).max() <= DEPTH_TOL_M
    if grid == "every other pixel" or fill == "splat":  # else the triangles' depths are not exact
        wrong = (out_rgb != ref_rgb).any(axis=2)
        assert not wrong.any(), (
            f"{wrong.sum()} pixels did not keep the first candidate, at {_where(wrong)}"
        )


@pytest.mark.parametrize("fill", FILLS)
@needs_core
def test_occlusion_edge_is_not_meshed(fill):
    """Base 30 cm to the right of the camera: the foreground box moves left more than the
    background, so a strip on its right stays empty in both modes."""
    K = Pinhole(45.0, 45.0, 31.5, 23.5, 64, 48)
    v, u = np.mgrid[0:48, 0:64]
    box = (u >= 20) & (u < 44) & (v >= 10) & (v < 38)
    depth = np.where(box, 1.5, 3.0).astype(np.float32)
    camera_from_base = np.linalg.inv(rigid(t=(-0.3, 0.0, 0.0)))
    out, _ = run_core(depth, K, camera_from_base, fill)
    # the box (u = 20..43) moves by 45 * 0.3 / 1.5 = 9 pixels to u = 11..34, the background
    # by 4.5 pixels: its first column right of the box, u = 44, lands at 39.5
    assert (out[10:38, 35:39] == 0).all()
    assert np.allclose(out[10:38, 11:35], 1.5, atol=1e-5)
    assert check(depth, K, camera_from_base, fill) == ""


@pytest.mark.parametrize("fill", FILLS)
@needs_core
def test_other_output_intrinsics_match_reference(fill):
    failures = []
    for seed in range(40, 52):
        rng = np.random.default_rng(seed)
        K = pinhole(64, 48, rng)
        depth = random_depth(rng, K.width, K.height)
        pose = random_pose(rng, max_angle_deg=25, max_translation_m=0.3)
        outputs = {
            "half resolution": half_resolution(K),
            "wider and shifted": Pinhole(K.fx * 0.7, K.fy * 0.75, 40.3, 27.9, 81, 57),
            "odd": Pinhole(K.fx * 1.3, K.fy * 1.3, 17.2, 11.8, 37, 23),
        }
        for name, K_out in outputs.items():
            failures.append(check(depth, K, pose, fill, K_out=K_out, label=f"seed={seed} {name}"))
    failures = [f for f in failures if f]
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("fill", FILLS)
@needs_core
def test_rgb_is_carried_along(fill):
    failures = []
    for seed in range(60, 72):
        rng = np.random.default_rng(seed)
        width, height = (64, 48) if seed % 2 else (37, 23)
        K = pinhole(width, height, rng)
        depth = random_depth(rng, width, height)
        rgb = random_rgb(rng, width, height)
        pose = random_pose(rng)
        K_out = half_resolution(K) if seed % 3 == 0 else None
        failures.append(check(depth, K, pose, fill, K_out=K_out, rgb=rgb, label=f"seed={seed}"))
    failures = [f for f in failures if f]
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("fill", FILLS)
@pytest.mark.parametrize("depth_scale_m", [0.001, 1 / 5000])
@needs_core
def test_uint16_depth_matches_reference(fill, depth_scale_m):
    failures = []
    for seed in range(80, 90):
        rng = np.random.default_rng(seed)
        K = pinhole(64, 48, rng)
        depth_m = random_depth(rng, K.width, K.height)
        depth = np.round(depth_m / depth_scale_m).astype(np.uint16)
        pose = random_pose(rng)
        failures.append(
            check(depth, K, pose, fill, depth_scale_m=depth_scale_m, label=f"seed={seed}")
        )
    failures = [f for f in failures if f]
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("fill", FILLS)
@needs_core
def test_thread_count_does_not_change_output(fill):
    failures = []
    for seed in range(100, 104):
        rng = np.random.default_rng(seed)
        K = pinhole(150, 97, rng)  # more than two 64-column blocks, rows not a multiple of 4
        depth = random_depth(rng, K.width, K.height)
        rgb = random_rgb(rng, K.width, K.height)
        pose = random_pose(rng)
        one, one_rgb = run_core(depth, K, pose, fill, rgb=rgb, threads=1)
        four, four_rgb = run_core(depth, K, pose, fill, rgb=rgb, threads=4)
        assert np.array_equal(one, four), f"seed={seed}: {np.sum(one != four)} pixels differ"
        assert np.array_equal(one_rgb, four_rgb), f"seed={seed}: colour differs"
        failures.append(check(depth, K, pose, fill, rgb=rgb, threads=4, label=f"seed={seed}"))
    failures = [f for f in failures if f]
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, -0.5])
@pytest.mark.parametrize("threads", [1, 4])
@needs_core
def test_bad_depth_names_the_first_bad_pixel(bad, threads):
    K = Pinhole(40.0, 40.0, 15.5, 11.5, 32, 24)
    depth = np.ones((24, 32), np.float32)
    depth[13, 7] = bad
    depth[20, 1] = bad
    with pytest.raises(ValueError, match=r"\b13\b\D+\b7\b"):
        run_core(depth, K, np.eye(4), "mesh", threads=threads)


@needs_core
def test_pure_rotations_match_reference():
    """A Base at the camera takes the rotation path (rasterised in the input image): against
    the reference's rule for pure rotations, with other intrinsics, colour and uint16 too."""
    failures = []
    for seed in range(24):
        rng = np.random.default_rng(1000 + seed)
        width, height = (64, 48) if seed % 2 else (37, 23)
        K = pinhole(width, height, rng)
        depth = random_depth(rng, width, height)
        pose = pure_rotation_pose(rng, max_angle_deg=[5.0, 40.0, 120.0][seed % 3])
        label = f"seed={seed} {width}x{height}"
        kwargs = {}
        if seed % 4 == 1:
            kwargs["K_out"] = half_resolution(K)
        if seed % 4 == 2:
            kwargs["rgb"] = random_rgb(rng, width, height)
        if seed % 4 == 3:
            depth = np.round(depth * 1000).astype(np.uint16)
        failures.append(check(depth, K, pose, "mesh", label=label, **kwargs))
    # exact quarter turns put input positions exactly on the grid
    K = Pinhole(40.0, 40.0, 23.5, 23.5, 48, 48)
    depth = random_depth(np.random.default_rng(7), 48, 48)
    for angle in (90.0, 180.0, -90.0):
        failures.append(check(depth, K, rigid(rotation([0, 0, 1], np.radians(angle))), "mesh",
                              label=f"roll {angle}"))
    failures = [f for f in failures if f]
    assert not failures, "\n".join(failures)


@needs_core
def test_pure_rotation_is_close_to_the_general_rule():
    """The rotation path and the general path (snapped rasteriser) draw the same surfaces:
    depth within 0.5 mm wherever both have one, and coverage differs only along edges."""
    rng = np.random.default_rng(3)
    K = pinhole(64, 48, rng)
    depth = random_depth(rng, 64, 48)
    pose = pure_rotation_pose(rng)
    rotation, _ = run_core(depth, K, pose, "mesh")
    nudged = pose.copy()
    nudged[:3, 3] = 1e-12  # not a pure rotation: the general rule
    general, _ = reference_correct(depth, K, nudged, "mesh", THRESHOLD_M)
    both = (rotation > 0) & (general > 0)
    assert both.sum() > 0.5 * both.size
    # triangles agree closely; where one side has a point instead, up to half a pixel's slope
    assert np.median(np.abs(rotation[both] - general[both])) < 1e-5
    assert ((rotation > 0) != (general > 0)).mean() < 0.02
