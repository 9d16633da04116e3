"""The One Euro filter (Casiez, Roussel and Vogel, CHI 2012): a low-pass filter whose cutoff
rises with speed, so that a still joint stops jittering and a fast one does not lag.

For each sample: the derivative dx = (x - x_prev) / dt is low-passed at ``derivative_cutoff_hz``;
the cutoff is fc = min_cutoff_hz + beta * |dx_hat|; x_hat = x_hat_prev + alpha (x - x_hat_prev)
with alpha = 1 / (1 + tau / dt), tau = 1 / (2 pi fc). Vectorised over any array shape.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["OneEuroFilter"]


def _alpha(cutoff_hz, dt: float):
    tau = 1.0 / (2.0 * math.pi * np.asarray(cutoff_hz))
    return 1.0 / (1.0 + tau / dt)


class OneEuroFilter:
    """Filters arrays of a fixed shape sampled at increasing times (seconds)."""

    def __init__(self, min_cutoff_hz: float = 1.5, beta: float = 0.8, derivative_cutoff_hz: float = 1.0):
        for name, value in (("min_cutoff_hz", min_cutoff_hz), ("derivative_cutoff_hz", derivative_cutoff_hz)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: expected a positive frequency in Hz, got {value!r}")
        if not (math.isfinite(beta) and beta >= 0):
            raise ValueError(f"beta: expected a speed coefficient >= 0, got {beta!r}")
        self.min_cutoff_hz = min_cutoff_hz
        self.beta = beta
        self.derivative_cutoff_hz = derivative_cutoff_hz
        self._x = None
        self._dx = None
        self._t = None

    def reset(self) -> None:
        self._x = self._dx = self._t = None

    def __call__(self, x, t_s: float) -> np.ndarray:
        """The filtered value of sample ``x`` at time ``t_s``. Where x is NaN (no measurement)
        the previous estimate is kept; a time that does not increase restarts the filter."""
        x = np.asarray(x, np.float64)
        if self._x is None or self._t is None or not t_s > self._t or self._x.shape != x.shape:
            self._x = x.copy()
            self._dx = np.zeros_like(x)
            self._t = t_s
            return self._x.copy()
        dt = t_s - self._t
        self._t = t_s
        seen = np.isfinite(x)
        prev = np.where(np.isfinite(self._x), self._x, x)
        raw_dx = np.where(seen, (x - prev) / dt, 0.0)
        self._dx = self._dx + _alpha(self.derivative_cutoff_hz, dt) * (raw_dx - self._dx)
        cutoff = self.min_cutoff_hz + self.beta * np.abs(self._dx)
        filtered = prev + _alpha(cutoff, dt) * (x - prev)
        self._x = np.where(seen, filtered, self._x)
        return self._x.copy()
