"""Co-location without markers (issue 6; docs/fusion.md): each headset may track in its own
space, and the hub finds each node's ``session_from_local`` from mutual observation.

When node A's camera sees user B, A reports B's head in A's local frame, and B's own headset
reports the same head in B's local frame. Every such pair ties the two frames together. Headsets
know gravity, so each local frame is level (y up) and the unknown is a heading and a
translation (4 degrees of freedom, not 6), which makes the fit better conditioned.

:func:`fit_yaw_translation` solves min Σ |R_y(θ) p_i + t − q_i|² in closed form: with p̃, q̃
the centred points, θ = atan2(Σ (p̃z q̃x − p̃x q̃z), Σ (p̃x q̃x + p̃z q̃z)), t = q̄ − R_y(θ) p̄.
:func:`colocate` fits robustly (RANSAC over two pairs at a time, then least squares on the
inliers) and reports the residual.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import rotation_y

__all__ = ["fit_yaw_translation", "colocate"]


def fit_yaw_translation(points_local, points_session) -> np.ndarray:
    """``session_from_local`` (4, 4): the heading and translation that best map the (N, 3)
    ``points_local`` onto ``points_session`` (least squares, N >= 2 with horizontal spread)."""
    p = np.asarray(points_local, np.float64)
    q = np.asarray(points_session, np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape != q.shape or len(p) < 2:
        raise ValueError(f"points: expected two (N, 3) arrays of the same N >= 2, got {p.shape} and {q.shape}")
    if not (np.isfinite(p).all() and np.isfinite(q).all()):
        raise ValueError("points: expected finite coordinates, got NaN or infinity")
    p_mean, q_mean = p.mean(axis=0), q.mean(axis=0)
    pc, qc = p - p_mean, q - q_mean
    sine = float(np.sum(pc[:, 2] * qc[:, 0] - pc[:, 0] * qc[:, 2]))
    cosine = float(np.sum(pc[:, 0] * qc[:, 0] + pc[:, 2] * qc[:, 2]))
    if math.hypot(sine, cosine) < 1e-9:
        raise ValueError("points: expected some horizontal spread to fix the heading, got none")
    rotation = rotation_y(math.atan2(sine, cosine))
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = q_mean - rotation @ p_mean
    return out


def colocate(points_local, points_session, *, inlier_m: float = 0.10, trials: int = 300,
             seed: int = 0) -> tuple[np.ndarray, dict]:
    """(``session_from_local``, {pairs, kept, rms_m}) from matched head positions, robust to
    wrong pairs (a mis-tracked head, furniture taken for a person): RANSAC over pairs of pairs
    (the fit with the most pairs within ``inlier_m``), then least squares on its inliers,
    twice."""
    p = np.asarray(points_local, np.float64)
    q = np.asarray(points_session, np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape != q.shape or len(p) < 2:
        raise ValueError(f"points: expected two (N, 3) arrays of the same N >= 2, got {p.shape} and {q.shape}")
    rng = np.random.default_rng(seed)

    def inliers(transform):
        return np.linalg.norm(p @ transform[:3, :3].T + transform[:3, 3] - q, axis=1) <= inlier_m

    best, best_count = np.ones(len(p), bool), -1
    for _ in range(trials):
        i, j = rng.choice(len(p), 2, replace=False)
        if np.hypot(*(p[i] - p[j])[[0, 2]]) < 0.3:  # too close to fix the heading
            continue
        try:
            keep = inliers(fit_yaw_translation(p[[i, j]], q[[i, j]]))
        except ValueError:
            continue
        if keep.sum() > best_count:
            best, best_count = keep, int(keep.sum())
    keep = best
    for _ in range(2):
        transform = fit_yaw_translation(p[keep], q[keep])
        inside = inliers(transform)
        if inside.sum() >= 2:
            keep = inside
    transform = fit_yaw_translation(p[keep], q[keep])
    residual = np.linalg.norm(p @ transform[:3, :3].T + transform[:3, 3] - q, axis=1)
    return transform, {"pairs": int(len(p)), "kept": int(keep.sum()),
                       "rms_m": round(float(np.sqrt(np.mean(residual[keep] ** 2))), 4)}
