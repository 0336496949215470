"""Running integrals of outer products: the sufficient statistics of L2 specifications."""

from __future__ import annotations

import numpy as np


class RunningGram:
    """∫₀ᵗ v vᵀ dτ for a stacked signal vector v, accumulated by the rectangle rule at step dt.

    O(d²) per sample for d = len(v); ``value`` is the current integral (a view; copy to keep).
    With ``batch`` = K, K independent integrals of K stacked vectors (``add`` takes (K, d)).
    """

    def __init__(self, size: int, dt: float, batch: int | None = None):
        self.dt = float(dt)
        self.value = np.zeros((size, size) if batch is None else (batch, size, size))

    def add(self, v) -> np.ndarray:
        v = np.asarray(v, dtype=float)
        if v.ndim == 1:
            self.value += self.dt * np.outer(v, v)
        else:
            self.value += self.dt * (v[:, :, None] * v[:, None, :])
        return self.value

    def reset(self) -> None:
        self.value[:] = 0.0
