"""Plain numba peers of the depth corrector, for ``bench_correction.py``.

Two one-thread kernels, written the way a competent engineer would write them in an afternoon:

- :func:`splat`: every pixel with depth is unprojected, moved to the Base camera and drawn at its
  nearest pixel through a z-buffer (the paper's "coordinate transformation only").
- :func:`mesh`: the same points, plus the two triangles per 2×2 quad (split along the a–d
  diagonal) that pass the depth-difference threshold test of docs/correction.md; each triangle
  is rasterised over its clipped bounding box with edge functions (pixel centre inside or on an
  edge) and perspective-correct depth 1/z interpolation.

Both use float64 arithmetic and the same conventions as the core: intrinsics ``(fx, fy, cx, cy)``
in pixels with integer coordinates at pixel centres, ``base_from_camera`` a (4, 4) float64 rigid
transform, depth float32 metres with 0 = none, output float32 metres with 0 = nothing drawn.
They are a speed and sanity reference, not a bit-exact golden model (that is
``tests/reference_correction.py``): they do not snap to the 1/256 pixel grid nor apply the
top-left rule, so pixels on shared edges are tested twice and sub-pixel positions differ a little.

Example:
    >>> import numpy as np
    >>> depth = np.full((4, 6), 2.0, np.float32)
    >>> k = np.array([5.0, 5.0, 2.5, 1.5])
    >>> out = np.empty_like(depth)
    >>> mesh(depth, k, k, np.eye(4), 0.1, out, *mesh_scratch(depth.shape))
    >>> bool(np.all(out == 2.0))
    True
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

NEAR_M = 0.01
GUARD_BAND_PX = 4096.0


@njit(cache=False)
def splat(depth, k_in, k_out, base_from_camera, out):  # pragma: no cover - numba
    """Point splatting with a z-buffer.

    depth (H, W) f32 metres; k_in, k_out (4,) f64; base_from_camera (4, 4) f64; out (Ho, Wo) f32.
    """
    height, width = depth.shape
    out_h, out_w = out.shape
    fx, fy, cx, cy = k_in[0], k_in[1], k_in[2], k_in[3]
    fxo, fyo, cxo, cyo = k_out[0], k_out[1], k_out[2], k_out[3]
    m = base_from_camera
    inv_fx = 1.0 / fx
    inv_fy = 1.0 / fy
    out[:, :] = 0.0
    for v in range(height):
        yn = (v - cy) * inv_fy
        for u in range(width):
            d = depth[v, u]
            if d <= 0.0:
                continue
            x = (u - cx) * inv_fx * d
            y = yn * d
            zb = m[2, 0] * x + m[2, 1] * y + m[2, 2] * d + m[2, 3]
            if zb < NEAR_M:
                continue
            inv_z = 1.0 / zb
            xb = m[0, 0] * x + m[0, 1] * y + m[0, 2] * d + m[0, 3]
            yb = m[1, 0] * x + m[1, 1] * y + m[1, 2] * d + m[1, 3]
            ub = fxo * xb * inv_z + cxo + 0.5
            vb = fyo * yb * inv_z + cyo + 0.5
            if ub < 0.0 or vb < 0.0 or ub >= out_w or vb >= out_h:
                continue
            iu = int(ub)
            iv = int(vb)
            cur = out[iv, iu]
            if cur == 0.0 or zb < cur:
                out[iv, iu] = zb


def mesh_scratch(shape):
    """Per-vertex scratch arrays for :func:`mesh` (allocated once, reused every frame)."""
    height, width = shape
    return (
        np.empty((height, width), np.float64),  # u in the base image
        np.empty((height, width), np.float64),  # v in the base image
        np.empty((height, width), np.float64),  # 1 / depth in the base camera
        np.empty((height, width), np.bool_),  # projectable
    )


@njit(cache=False)
def _triangle(out, x0, y0, iz0, x1, y1, iz1, x2, y2, iz2):  # pragma: no cover - numba
    # (x, y): vertex position in the output image, pixels; iz: 1 / its depth.
    area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)
    if area == 0.0:
        return
    if area < 0.0:
        x1, y1, iz1, x2, y2, iz2 = x2, y2, iz2, x1, y1, iz1
        area = -area
    out_h, out_w = out.shape
    u_min = max(int(math.ceil(min(x0, x1, x2))), 0)
    u_max = min(int(math.floor(max(x0, x1, x2))), out_w - 1)
    v_min = max(int(math.ceil(min(y0, y1, y2))), 0)
    v_max = min(int(math.floor(max(y0, y1, y2))), out_h - 1)
    if u_min > u_max or v_min > v_max:
        return
    # Edge functions w_i(p), linear in p: w0 = E12, w1 = E20, w2 = E01; w0 + w1 + w2 = area.
    # Each row starts from its exact value and steps by the u coefficient.
    a0 = -(y2 - y1)
    a1 = -(y0 - y2)
    a2 = -(y1 - y0)
    for v in range(v_min, v_max + 1):
        w0 = (x2 - x1) * (v - y1) - (y2 - y1) * (u_min - x1)
        w1 = (x0 - x2) * (v - y2) - (y0 - y2) * (u_min - x2)
        w2 = (x1 - x0) * (v - y0) - (y1 - y0) * (u_min - x0)
        for u in range(u_min, u_max + 1):
            if w0 >= 0.0 and w1 >= 0.0 and w2 >= 0.0:
                z = area / (w0 * iz0 + w1 * iz1 + w2 * iz2)
                cur = out[v, u]
                if cur == 0.0 or z < cur:
                    out[v, u] = z
            w0 += a0
            w1 += a1
            w2 += a2


@njit(cache=False)
def mesh(depth, k_in, k_out, base_from_camera, threshold_m, out, ub, vb, izb,
         ok):  # pragma: no cover - numba
    """Mesh hole filling: points plus thresholded quad triangles, z-buffered.

    depth (H, W) f32 metres; k_in, k_out (4,) f64; base_from_camera (4, 4) f64; threshold_m
    metres; out (Ho, Wo) f32; ub, vb, izb, ok: scratch from :func:`mesh_scratch`.
    """
    height, width = depth.shape
    out_h, out_w = out.shape
    fx, fy, cx, cy = k_in[0], k_in[1], k_in[2], k_in[3]
    fxo, fyo, cxo, cyo = k_out[0], k_out[1], k_out[2], k_out[3]
    m = base_from_camera
    inv_fx = 1.0 / fx
    inv_fy = 1.0 / fy
    out[:, :] = 0.0
    # Vertices, and the points.
    for v in range(height):
        yn = (v - cy) * inv_fy
        for u in range(width):
            d = depth[v, u]
            ok[v, u] = False
            if d <= 0.0:
                continue
            x = (u - cx) * inv_fx * d
            y = yn * d
            z = m[2, 0] * x + m[2, 1] * y + m[2, 2] * d + m[2, 3]
            if z < NEAR_M:
                continue
            inv_z = 1.0 / z
            xb = m[0, 0] * x + m[0, 1] * y + m[0, 2] * d + m[0, 3]
            yb = m[1, 0] * x + m[1, 1] * y + m[1, 2] * d + m[1, 3]
            pu = fxo * xb * inv_z + cxo
            pv = fyo * yb * inv_z + cyo
            if pu < -GUARD_BAND_PX or pv < -GUARD_BAND_PX:
                continue
            if pu > out_w + GUARD_BAND_PX or pv > out_h + GUARD_BAND_PX:
                continue
            ub[v, u] = pu
            vb[v, u] = pv
            izb[v, u] = inv_z
            ok[v, u] = True
            if -0.5 <= pu < out_w - 0.5 and -0.5 <= pv < out_h - 0.5:
                iu = int(pu + 0.5)
                iv = int(pv + 0.5)
                cur = out[iv, iu]
                if cur == 0.0 or z < cur:
                    out[iv, iu] = z
    # Triangles: quad corners a (u, v), b (u+1, v), c (u, v+1), d (u+1, v+1); T1 = abd, T2 = adc.
    th = threshold_m
    for v in range(height - 1):
        for u in range(width - 1):
            oa, ob, oc, od = ok[v, u], ok[v, u + 1], ok[v + 1, u], ok[v + 1, u + 1]
            if not (oa and od and (ob or oc)):
                continue
            za, zbb, zc, zd = depth[v, u], depth[v, u + 1], depth[v + 1, u], depth[v + 1, u + 1]
            if abs(za - zd) > th:
                continue
            # The paper's test, when all four corners have depth (projectable or not).
            if zbb > 0.0 and zc > 0.0 and abs(zbb - zc) > th:
                continue
            if ob and abs(za - zbb) <= th and abs(zbb - zd) <= th:
                _triangle(out, ub[v, u], vb[v, u], izb[v, u], ub[v, u + 1], vb[v, u + 1],
                          izb[v, u + 1], ub[v + 1, u + 1], vb[v + 1, u + 1], izb[v + 1, u + 1])
            if oc and abs(zd - zc) <= th and abs(za - zc) <= th:
                _triangle(out, ub[v, u], vb[v, u], izb[v, u], ub[v + 1, u + 1],
                          vb[v + 1, u + 1], izb[v + 1, u + 1], ub[v + 1, u], vb[v + 1, u],
                          izb[v + 1, u])


@njit(cache=False, nogil=True)
def spin(iterations):  # pragma: no cover - numba
    """A GIL-free arithmetic loop, to measure how well two threads run at once on this machine."""
    total = 0.0
    for i in range(iterations):
        total += (i * 0.5) % 3.1
    return total
