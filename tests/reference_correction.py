"""NumPy reference of the depth corrector, written from ``docs/correction.md`` alone.

It is the golden model for ``mutualmocap.DepthCorrector``: float64 throughout, no cleverness,
vectorised only where that stays obvious (the vertex step, the points, and the triangles, each
expanded to the pixels of its bounding box). It is deliberately independent of the C++ core;
fix it by reading the specification, never by reading the kernel.

    depth_out, rgb_out = reference_correct(depth_m, K_in, camera_from_base, "mesh", 0.10)

``K_in`` and ``K_out`` are any objects with ``fx, fy, cx, cy, width, height`` (for example
``mutualmocap.Intrinsics``, or :class:`Pinhole` below).

The specification lets the kernel evaluate the projection in float32. Three switches give the
answers that this latitude also allows, for tests that compare pixel by pixel: ``other_way``
(a projected position within float32 error of a 1/256-pixel rounding boundary rounds to the
other side), ``ties_other_way`` (of two depths closer than float32 resolves, the second wins)
and ``rotation_nudge`` (for a pure rotation, each output pixel's input position moved by up to
its float32 error in a given direction, across a square's edge or diagonal if it lies that
close to one).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NEAR_M = 0.01  # vertices closer than this to the Base camera are not projectable
GUARD_PX = 4096  # guard band around the output image, in pixels
SUBPIXEL = 256  # fixed point: 1/256 pixel
BLOCK_COLUMNS = 64  # the z-buffer visits input rows in blocks of this many columns
THRESHOLD_ALLOWANCE_M = 1e-6  # depth differences within th + 1 µm count as within th


@dataclass(frozen=True)
class Pinhole:
    """Plain intrinsics for tests that do not need the package."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int


def _k_matrix(K) -> np.ndarray:
    return np.array([[K.fx, 0.0, K.cx], [0.0, K.fy, K.cy], [0.0, 0.0, 1.0]], dtype=np.float64)


def _k_inverse(K) -> np.ndarray:
    return np.array(
        [[1.0 / K.fx, 0.0, -K.cx / K.fx], [0.0, 1.0 / K.fy, -K.cy / K.fy], [0.0, 0.0, 1.0]],
        dtype=np.float64,
    )


def _k_out_times_k_in_inverse(K_in, K_out) -> np.ndarray:
    """K_out · K_in⁻¹ written out as the specification does (exact I when K_out = K_in)."""
    sx = K_out.fx / K_in.fx
    sy = K_out.fy / K_in.fy
    return np.array(
        [[sx, 0.0, K_out.cx - K_in.cx * sx], [0.0, sy, K_out.cy - K_in.cy * sy], [0.0, 0.0, 1.0]],
        dtype=np.float64,
    )


def depth_to_metres(depth, depth_scale_m: float = 0.001) -> np.ndarray:
    """uint16 depth (units of ``depth_scale_m``) or float depth -> float32 metres, 0 = none."""
    depth = np.asarray(depth)
    if depth.dtype == np.uint16:
        return (depth.astype(np.float64) * depth_scale_m).astype(np.float32)
    return depth.astype(np.float32)


FLOAT32_ULPS = 8  # the kernel's float32 vertex step is within this many ulps of its terms
FLOAT32_TIE = 2.0**-20  # depths closer than this (relative) may compare either way in float32


def _snap(coordinate_px, error_px, other_way):
    """X = round_half_up(256 · coordinate). With ``other_way``, a coordinate that lies within
    ``error_px`` of a rounding boundary is rounded to the other side of that boundary: the
    answer that the kernel's float32 evaluation may legitimately give instead."""
    scaled = SUBPIXEL * coordinate_px + 0.5
    fixed = np.floor(scaled)
    if other_way:
        above = scaled - fixed  # how far above the boundary at `fixed`, in [0, 1)
        margin = SUBPIXEL * error_px
        fixed = np.where(
            above <= margin, fixed - 1, np.where(1 - above <= margin, fixed + 1, fixed)
        )
    return fixed.astype(np.int64)


def project_vertices(depth_m, K_in, camera_from_base, K_out, other_way=False):
    """Step 1. Returns (projectable mask, X, Y int64 fixed point, z' float64), each (H, W).

    ``other_way``: see :func:`_snap`; the error bound is FLOAT32_ULPS float32 roundings of the
    magnitudes that enter u' = (h0 + e0/d) / (h2 + e2/d) (and v' alike).
    """
    depth = np.asarray(depth_m, dtype=np.float64)
    height, width = depth.shape
    base_from_camera = np.linalg.inv(np.asarray(camera_from_base, dtype=np.float64))
    R = base_from_camera[:3, :3]
    t = base_from_camera[:3, 3]

    H = _k_matrix(K_out) @ (R - np.eye(3)) @ _k_inverse(K_in) + _k_out_times_k_in_inverse(
        K_in, K_out
    )
    e = _k_matrix(K_out) @ t

    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    h0 = H[0, 0] * u + H[0, 1] * v + H[0, 2]
    h1 = H[1, 0] * u + H[1, 1] * v + H[1, 2]
    h2 = H[2, 0] * u + H[2, 1] * v + H[2, 2]

    has_depth = depth > 0
    d = np.where(has_depth, depth, 1.0)  # placeholder where there is no depth; masked below
    den = h2 + e[2] / d
    z_base = d * h2 + e[2]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        u_base = (h0 + e[0] / d) / den
        v_base = (h1 + e[1] / d) / den

    projectable = (
        has_depth
        & (z_base >= NEAR_M)
        & (u_base >= -GUARD_PX)
        & (u_base <= K_out.width + GUARD_PX)
        & (v_base >= -GUARD_PX)
        & (v_base <= K_out.height + GUARD_PX)
    )
    u_safe = np.where(projectable, u_base, 0.0)
    v_safe = np.where(projectable, v_base, 0.0)
    den_safe = np.where(projectable, np.abs(den), 1.0)

    def float32_error(row, coordinate):
        numerator = (
            np.abs(H[row, 0] * u) + np.abs(H[row, 1] * v) + abs(H[row, 2]) + np.abs(e[row] / d)
        )
        denominator = np.abs(H[2, 0] * u) + np.abs(H[2, 1] * v) + abs(H[2, 2]) + np.abs(e[2] / d)
        return FLOAT32_ULPS * 2.0**-24 * (numerator + np.abs(coordinate) * denominator) / den_safe

    X = _snap(u_safe, float32_error(0, u_safe), other_way)
    Y = _snap(v_safe, float32_error(1, v_safe), other_way)
    return projectable, X, Y, z_base


def _visit_order(u, v, is_quad, triangle, width):
    """Step 3's visiting order as one integer key per candidate (smaller = visited earlier).

    Within one pass (the triangles' or the points'): input rows top to bottom; in a row, blocks
    of 64 columns left to right; in a block, left to right, T1 before T2.
    """
    blocks_per_row = (width + BLOCK_COLUMNS - 1) // BLOCK_COLUMNS
    block = u // BLOCK_COLUMNS
    key = v * blocks_per_row + block
    key = key * 2 + is_quad
    key = key * width + u
    return key * 2 + triangle


def _points(projectable, X, Y, z_base, colours, K_out):
    """Step 2a: every projectable vertex at its nearest pixel. Returns candidate arrays."""
    v, u = np.nonzero(projectable)
    px = (X[v, u] + SUBPIXEL // 2) // SUBPIXEL  # floor division: floor((X + 128) / 256)
    py = (Y[v, u] + SUBPIXEL // 2) // SUBPIXEL
    inside = (px >= 0) & (px < K_out.width) & (py >= 0) & (py < K_out.height)
    v, u, px, py = v[inside], u[inside], px[inside], py[inside]
    order = _visit_order(u, v, 0, 0, projectable.shape[1])
    return px, py, z_base[v, u], colours[v, u].astype(np.float64), order


def _drawn_triangles(depth, projectable, threshold_m):
    """Step 2b, rules 1-3. For T1 and T2 in turn: (quad u, quad v, triangle index 0 = T1 or
    1 = T2, [u of its corners P0, P1, P2], [v of its corners]) of every drawn triangle."""
    d = np.asarray(depth, dtype=np.float64)
    z1, z2, z3, z4 = d[:-1, :-1], d[:-1, 1:], d[1:, :-1], d[1:, 1:]  # a, b, c, d of each quad
    p1, p2, p3, p4 = (
        projectable[:-1, :-1],
        projectable[:-1, 1:],
        projectable[1:, :-1],
        projectable[1:, 1:],
    )

    def close(za, zb):
        return np.abs(za - zb) <= threshold_m + THRESHOLD_ALLOWANCE_M

    all_four = (z1 > 0) & (z2 > 0) & (z3 > 0) & (z4 > 0)
    paper_test = ~all_four | (close(z1, z4) & close(z2, z3))
    draw_t1 = p1 & p2 & p4 & close(z1, z2) & close(z2, z4) & close(z4, z1) & paper_test
    draw_t2 = p1 & p4 & p3 & close(z1, z4) & close(z4, z3) & close(z3, z1) & paper_test

    corners = []
    for triangle, draw, offsets in (
        (0, draw_t1, ((0, 0), (1, 0), (1, 1))),  # T1 = (a, b, d); offsets are (du, dv)
        (1, draw_t2, ((0, 0), (1, 1), (0, 1))),  # T2 = (a, d, c)
    ):
        qv, qu = np.nonzero(draw)
        us = [qu + du for du, _ in offsets]
        vs = [qv + dv for _, dv in offsets]
        corners.append((qu, qv, np.full(qu.shape, triangle), us, vs))
    return corners


def _covered(E, top_or_left):
    return (E > 0) | ((E == 0) & top_or_left)


def _rasterise(corners, X, Y, z_base, colours, K_out, width_in, chunk=1 << 20):
    """Step 2b: rasterise the drawn triangles. Returns candidate arrays."""
    out = []
    for qu, qv, triangle, us, vs in corners:
        if qu.size == 0:
            continue
        Xs = [X[vs[i], us[i]] for i in range(3)]
        Ys = [Y[vs[i], us[i]] for i in range(3)]
        Zs = [z_base[vs[i], us[i]] for i in range(3)]
        Cs = [colours[vs[i], us[i]].astype(np.float64) for i in range(3)]
        order = _visit_order(qu, qv, 1, triangle, width_in)

        A = (Xs[1] - Xs[0]) * (Ys[2] - Ys[0]) - (Ys[1] - Ys[0]) * (Xs[2] - Xs[0])
        flip = A < 0  # if A < 0, P1 and P2 are swapped
        for arr in (Xs, Ys, Zs):
            arr[1], arr[2] = np.where(flip, arr[2], arr[1]), np.where(flip, arr[1], arr[2])
        Cs[1], Cs[2] = np.where(flip[:, None], Cs[2], Cs[1]), np.where(flip[:, None], Cs[1], Cs[2])
        A = np.abs(A)

        # bounding box of pixel centres, clipped to the output image
        x_lo = np.maximum(-(-np.minimum.reduce(Xs) // SUBPIXEL), 0)  # ceil(min X / 256)
        x_hi = np.minimum(np.maximum.reduce(Xs) // SUBPIXEL, K_out.width - 1)
        y_lo = np.maximum(-(-np.minimum.reduce(Ys) // SUBPIXEL), 0)
        y_hi = np.minimum(np.maximum.reduce(Ys) // SUBPIXEL, K_out.height - 1)
        nx = np.maximum(x_hi - x_lo + 1, 0)
        ny = np.maximum(y_hi - y_lo + 1, 0)
        count = np.where(A > 0, nx * ny, 0)  # A = 0 covers nothing

        # one row per (triangle, pixel of its box), a chunk of triangles at a time
        total = np.cumsum(count)
        start = 0
        while start < count.size:
            stop = np.searchsorted(total, total[start] - count[start] + chunk, side="right")
            stop = max(stop, start + 1)
            sel = np.arange(start, stop)
            start = stop
            sel = sel[count[sel] > 0]
            if sel.size == 0:
                continue
            tri = np.repeat(sel, count[sel])
            first = np.cumsum(count[sel]) - count[sel]
            k = np.arange(tri.size) - np.repeat(first, count[sel])
            px = x_lo[tri] + k % nx[tri]
            py = y_lo[tri] + k // nx[tri]
            sx, sy = SUBPIXEL * px, SUBPIXEL * py

            x0, x1, x2 = (a[tri] for a in Xs)
            y0, y1, y2 = (a[tri] for a in Ys)
            w2 = (x1 - x0) * (sy - y0) - (y1 - y0) * (sx - x0)  # E01
            w0 = (x2 - x1) * (sy - y1) - (y2 - y1) * (sx - x1)  # E12
            w1 = (x0 - x2) * (sy - y2) - (y0 - y2) * (sx - x2)  # E20
            top_left_01 = ((y1 == y0) & (x1 > x0)) | (y1 < y0)
            top_left_12 = ((y2 == y1) & (x2 > x1)) | (y2 < y1)
            top_left_20 = ((y0 == y2) & (x0 > x2)) | (y0 < y2)
            inside = (
                _covered(w2, top_left_01) & _covered(w0, top_left_12) & _covered(w1, top_left_20)
            )

            tri, px, py = tri[inside], px[inside], py[inside]
            w = np.stack([w0[inside], w1[inside], w2[inside]]).astype(np.float64)  # (3, n)
            z = np.stack([a[tri] for a in Zs])  # (3, n)
            c = np.stack([a[tri] for a in Cs])  # (3, n, 3)
            s = w / z
            depth = A[tri] / s.sum(axis=0)
            colour = (s[:, :, None] * c).sum(axis=0) / s.sum(axis=0)[:, None]
            # exactly vertex i where the two other weights are 0
            for i in range(3):
                at_vertex = (w[(i + 1) % 3] == 0) & (w[(i + 2) % 3] == 0)
                depth = np.where(at_vertex, z[i], depth)
                colour = np.where(at_vertex[:, None], c[i], colour)
            out.append((px, py, depth, colour, order[tri]))
    return out


def is_pure_rotation(camera_from_base, K_in, K_out) -> bool:
    """Whether the mesh is drawn by the rule for pure rotations ("Pure rotations" in
    docs/correction.md): base_from_camera's translation, -Rᵀt, is exactly zero, and the frame
    is not the identity onto the same intrinsics."""
    m = np.asarray(camera_from_base, dtype=np.float64)
    R, t = m[:3, :3], m[:3, 3]
    if np.any(-(R.T @ t) != 0.0):
        return False
    same_k = (K_in.fx, K_in.fy, K_in.cx, K_in.cy) == (K_out.fx, K_out.fy, K_out.cx, K_out.cy)
    return not (same_k and np.array_equal(R, np.eye(3)))


def _rotation_triangles(depth, projectable, z_base, colours, threshold_m, K_in, K_out,
                        camera_from_base, nudge):
    """The mesh of a pure rotation, rasterised in the input image: output pixel p sees input
    position s = K_in · R_cb · K_out⁻¹ · p (if that ray is in front of the camera); s lies in
    one half of one grid square (squares half-open, the last row and column closed, the
    diagonal to T1); depth and colour are interpolated there with weights λi / di.
    ``nudge`` (du, dv) moves every s by that many times its float32 error bound."""
    d = np.asarray(depth, dtype=np.float64)
    height, width = d.shape
    R_cb = np.asarray(camera_from_base, dtype=np.float64)[:3, :3]
    G = _k_matrix(K_in) @ R_cb @ _k_inverse(K_out)
    y, x = np.mgrid[0 : K_out.height, 0 : K_out.width].astype(np.float64)
    terms = [G[r, 0] * x + G[r, 1] * y + G[r, 2] for r in range(3)]
    wh = terms[2]
    ahead = wh > 0
    safe = np.where(ahead, wh, 1.0)
    su, sv = terms[0] / safe, terms[1] / safe
    if nudge != (0.0, 0.0):
        size = [np.abs(G[r, 0] * x) + np.abs(G[r, 1] * y) + abs(G[r, 2]) for r in range(3)]
        error_u = FLOAT32_ULPS * 2.0**-24 * (size[0] + np.abs(su) * size[2]) / np.abs(safe)
        error_v = FLOAT32_ULPS * 2.0**-24 * (size[1] + np.abs(sv) * size[2]) / np.abs(safe)
        su = su + nudge[0] * error_u
        sv = sv + nudge[1] * error_v
    in_grid = ahead & (su >= 0) & (su <= width - 1) & (sv >= 0) & (sv <= height - 1)
    py, px = np.nonzero(in_grid)
    su, sv = su[py, px], sv[py, px]
    i = np.minimum(np.floor(su), width - 2).astype(np.int64)
    j = np.minimum(np.floor(sv), height - 2).astype(np.int64)
    fu, fv = su - i, sv - j
    t1 = fu >= fv

    corners = _drawn_triangles(depth, projectable, threshold_m)
    drawn = np.zeros((2, height - 1, width - 1), bool)
    for triangle, (qu, qv, _, _, _) in enumerate(corners):
        drawn[triangle, qv, qu] = True
    keep = np.where(t1, drawn[0, j, i], drawn[1, j, i])
    px, py, i, j, fu, fv, t1 = (a[keep] for a in (px, py, i, j, fu, fv, t1))
    # corners a, v, d with v = b (T1) or c (T2), and their barycentric weights
    vu, vv = np.where(t1, i + 1, i), np.where(t1, j, j + 1)
    weights = np.stack([1 - np.where(t1, fu, fv), np.abs(fu - fv), np.where(t1, fv, fu)])
    us = np.stack([i, vu, i + 1])
    vs = np.stack([j, vv, j + 1])
    s = weights / d[vs, us]  # λi / di
    q = s.sum(axis=0)  # 1 / d(s): 1/depth is affine in the image for a plane
    h2 = R_cb.T[2] @ _k_inverse(K_in) @ np.stack([i + fu, j + fv, np.ones_like(fu)])
    z = h2 / q
    colour = (s[:, :, None] * colours[vs, us].astype(np.float64)).sum(axis=0) / q[:, None]
    order = _visit_order(i, j, 1, np.where(t1, 0, 1), width)
    return [(px, py, z, colour, order)]


def reference_correct(
    depth_m,
    K_in,
    camera_from_base,
    fill: str,
    threshold_m: float,
    K_out=None,
    rgb=None,
    depth_scale_m: float = 0.001,
    other_way: bool = False,
    ties_other_way: bool = False,
    rotation_nudge: tuple[float, float] = (0.0, 0.0),
):
    """Re-render ``depth_m`` from the Base camera, as ``docs/correction.md`` specifies.

    depth_m: (H, W) float depth in metres (0 = none), or uint16 in units of ``depth_scale_m``.
    camera_from_base: 4×4; points move as points_in_base = inv(camera_from_base) @ points_in_camera.
    fill: "splat" (points only) or "mesh" (thresholded triangles; points where no triangle
        covers the pixel or where a point is nearer than the triangles by more than the
        threshold).
    other_way: round every projected coordinate that float32 evaluation could put on the
        other side of a 1/256-pixel rounding boundary to that other side (see :func:`_snap`);
        a pixel where the kernel matches this variant but not the plain one is explained by
        the latitude the specification gives the kernel ("evaluated in float32").
    ties_other_way: where the two nearest candidates of a pixel are within float32 resolution
        of each other (FLOAT32_TIE), keep the second instead: float32 depths may order them
        either way, and their colours can differ.
    rotation_nudge: for a pure rotation (:func:`is_pure_rotation`), move each pixel's input
        position by this many times its float32 error (see :func:`_rotation_triangles`).
    Returns (depth float32 (H_out, W_out), rgb uint8 (H_out, W_out, 3) or None).
    """
    if fill not in ("splat", "mesh"):
        raise ValueError(f"fill must be 'splat' or 'mesh', got {fill!r}")
    K_out = K_in if K_out is None else K_out
    depth = depth_to_metres(depth_m, depth_scale_m)
    if depth.shape != (K_in.height, K_in.width):
        raise ValueError(f"depth shape {depth.shape} != ({K_in.height}, {K_in.width})")
    colours = np.zeros(depth.shape + (3,), np.uint8) if rgb is None else np.asarray(rgb, np.uint8)

    projectable, X, Y, z_base = project_vertices(depth, K_in, camera_from_base, K_out, other_way)
    point_candidates = _points(projectable, X, Y, z_base, colours, K_out)
    pixel, z, colour = _z_buffer([point_candidates], K_out, ties_other_way)
    if fill == "mesh":
        # Triangles first; points only fill the pixels that no triangle covers.
        if is_pure_rotation(camera_from_base, K_in, K_out) and min(depth.shape) >= 2:
            triangle_candidates = _rotation_triangles(
                depth, projectable, z_base, colours, threshold_m, K_in, K_out, camera_from_base,
                rotation_nudge,
            )
        else:
            corners = _drawn_triangles(depth, projectable, threshold_m)
            triangle_candidates = _rasterise(
                corners, X, Y, z_base, colours, K_out, depth.shape[1]
            )
        t_pixel, t_z, t_colour = _z_buffer(triangle_candidates, K_out, ties_other_way)
        # A point takes a pixel a triangle holds only if nearer by more than the threshold.
        held = np.full(K_out.width * K_out.height, np.inf)
        held[t_pixel] = t_z
        point_wins = z < held[pixel] - (threshold_m + THRESHOLD_ALLOWANCE_M)
        triangle_kept = ~np.isin(t_pixel, pixel[point_wins])
        pixel = np.concatenate([t_pixel[triangle_kept], pixel[point_wins]])
        z = np.concatenate([t_z[triangle_kept], z[point_wins]])
        colour = np.concatenate([t_colour[triangle_kept], colour[point_wins]])
    winners = np.arange(pixel.size)

    depth_out = np.zeros((K_out.height, K_out.width), np.float32)
    depth_out.flat[pixel[winners]] = z[winners]
    rgb_out = None
    if rgb is not None:
        rgb_out = np.zeros((K_out.height, K_out.width, 3), np.uint8)
        rounded = np.clip(np.floor(colour[winners] + 0.5), 0, 255).astype(np.uint8)
        rgb_out.reshape(-1, 3)[pixel[winners]] = rounded
    return depth_out, rgb_out


def _z_buffer(candidates, K_out, ties_other_way):
    """Step 3 over one pass of candidates: per pixel the smallest depth and, among equal
    depths, the candidate visited first. Returns (pixel index, z, colour) of the winners."""
    if not candidates:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3))
    px, py, z, colour, order = (np.concatenate(parts) for parts in zip(*candidates))

    # Step 3: strictly-smaller replacement in visiting order keeps, per pixel, the smallest
    # depth and, among equal depths, the candidate visited first.
    pixel = py * K_out.width + px
    ranked = np.lexsort((order, z, pixel))  # by pixel, then depth, then visiting order
    first_of_pixel = np.ones(ranked.size, bool)
    first_of_pixel[1:] = pixel[ranked][1:] != pixel[ranked][:-1]
    winners = ranked[first_of_pixel]
    if ties_other_way:
        second = np.nonzero(first_of_pixel)[0] + 1  # where each pixel's runner-up would be
        has_second = second < ranked.size
        has_second[has_second] = ~first_of_pixel[second[has_second]]
        runner_up = ranked[second[has_second]]
        near = z[runner_up] - z[winners[has_second]] <= FLOAT32_TIE * z[winners[has_second]]
        swapped = winners[has_second]
        swapped[near] = runner_up[near]
        winners[has_second] = swapped

    return pixel[winners], z[winners], colour[winners]
