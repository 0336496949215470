"""Running integrals of outer products: the sufficient statistics of L2 specifications."""

from __future__ import annotations

import numpy as np


class RunningGram:
    """∫₀ᵗ v vᵀ dτ for a stacked signal vector v, accumulated by the rectangle rule at step dt.

    O(d²) per sample for d = len(v); ``value`` is the current integral (a view; copy to keep).
    """

    def __init__(self, size: int, dt: float):
        self.dt = float(dt)
        self.value = np.zeros((size, size))

    def add(self, v) -> np.ndarray:
        v = np.asarray(v, dtype=float)
        self.value += self.dt * np.outer(v, v)
        return self.value

    def reset(self) -> None:
        self.value[:] = 0.0
