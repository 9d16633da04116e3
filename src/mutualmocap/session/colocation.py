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

from collections import deque

from ..geometry import rotation_y

__all__ = ["fit_yaw_translation", "colocate", "Colocator"]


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


class Colocator:
    """The hub's co-location (``mutualmocap hub --colocate``): every headset tracks in a space of
    its own, and the first headset's space is the session's (the *reference*). Each other
    headset is *placed* (gets its ``session_from_local``) from mutual observation:

    - a placed node sees someone no placed headset accounts for: that head (in the session) is
      paired with every unplaced headset's own head (in its space);
    - an unplaced node sees someone: that head (in its space) is paired with every placed
      headset's head (in the session).

    Wrong pairs (several unplaced headsets, someone without a headset, a mis-track) are what
    :func:`colocate`'s RANSAC rejects. A headset is placed once ``min_pairs`` pairs span
    ``min_span_s`` seconds and the fit keeps half of them within ``max_rms_m``; it is refitted
    over the last ``window_s``, every ``refit_s`` while that window fills and every 5
    ``refit_s`` after, so the estimate keeps improving (and follows a headset whose tracking
    drifts). Until it is
    placed, a headset's own data stays out of the fusion (it would be in the wrong frame). A
    hello (a restarted node: its tracking's origin may have moved) places it again."""

    def __init__(self, *, window_s: float = 30.0, min_pairs: int = 60, min_span_s: float = 5.0,
                 refit_s: float = 1.0, inlier_m: float = 0.10, max_rms_m: float = 0.08, gate_m: float = 0.4):
        self.window_ns, self.min_span_ns, self.refit_ns = int(window_s * 1e9), int(min_span_s * 1e9), int(refit_s * 1e9)
        self.min_pairs, self.inlier_m, self.max_rms_m, self.gate_m = min_pairs, inlier_m, max_rms_m, gate_m
        self.reference: str | None = None
        self.session_from_local: dict[str, np.ndarray] = {}
        self.fits: dict[str, dict] = {}          # node -> the last accepted fit {pairs, kept, rms_m, t_ns}
        self._pairs: dict[str, deque] = {}       # node -> (t_ns, local (3,), session (3,))
        self._last_fit_ns: dict[str, int] = {}

    def restart(self, node: str) -> None:
        """A node said hello again: unless it is the reference, it is placed afresh."""
        if node != self.reference:
            self.session_from_local.pop(node, None)
            self.fits.pop(node, None)
            self._pairs.pop(node, None)

    def placed(self, node: str) -> bool:
        return node in self.session_from_local

    def observe(self, t_ns: int, heads: dict[str, np.ndarray], seen: dict[str, list[np.ndarray]]) -> list[str]:
        """One moment: ``heads`` {headset node: its own head, in its own space}; ``seen`` {node:
        heads its camera saw just now, in its own space}. Returns the nodes placed or refitted."""
        if self.reference is None and heads:
            self.reference = min(heads)  # the first headset seen; ties by name, deterministically
            self.session_from_local[self.reference] = np.eye(4)
        anchors = {n: self._apply(n, h) for n, h in heads.items() if self.placed(n)}  # heads in the session
        for node in heads:
            if node == self.reference:
                continue
            pairs = self._pairs.setdefault(node, deque())
            others = {n: h for n, h in anchors.items() if n != node}
            for observer, observed in seen.items():
                for head in observed:
                    if observer == node:  # it sees someone: one of the other headsets' users, perhaps
                        pairs.extend((t_ns, head, h) for h in others.values())
                    elif self.placed(observer):  # someone sees a user no other placed headset accounts for
                        in_session = self._apply(observer, head)
                        if not any(np.linalg.norm(in_session - h) < self.gate_m for h in others.values()):
                            pairs.append((t_ns, heads[node], in_session))
        changed = []
        for node, pairs in self._pairs.items():
            while pairs and t_ns - pairs[0][0] > self.window_ns:
                pairs.popleft()
            # every refit_s while the window fills, then every 5 refit_s
            filling = not self.placed(node) or (pairs and t_ns - pairs[0][0] < self.window_ns - self.refit_ns)
            every = self.refit_ns if filling else 5 * self.refit_ns
            if (node not in heads or len(pairs) < self.min_pairs or t_ns - pairs[0][0] < self.min_span_ns
                    or t_ns - self._last_fit_ns.get(node, -every) < every):
                continue
            self._last_fit_ns[node] = t_ns
            # at most 400 pairs, evenly over the window: the fit runs inside the hub's tick
            chosen = np.linspace(0, len(pairs) - 1, min(len(pairs), 400)).astype(int)
            local = np.array([pairs[i][1] for i in chosen])
            session = np.array([pairs[i][2] for i in chosen])
            try:
                transform, fit = colocate(local, session, inlier_m=self.inlier_m, trials=200)
            except ValueError:
                continue
            if fit["kept"] >= 0.5 * fit["pairs"] and fit["rms_m"] <= self.max_rms_m:
                self.session_from_local[node] = transform
                self.fits[node] = {**fit, "t_ns": int(t_ns)}
                changed.append(node)
        return changed

    def _apply(self, node: str, point) -> np.ndarray:
        transform = self.session_from_local[node]
        return transform[:3, :3] @ np.asarray(point, np.float64) + transform[:3, 3]
