"""Plant integration between samples: fixed-step RK4 on a pure right-hand side.

The right-hand side ``f(t, x, u, params)`` must be free of side effects: it is evaluated at the
RK4 stage points, not only at the samples. Controller and falsification logic run outside it,
once per sample.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

RightHandSide = Callable[[float, np.ndarray, np.ndarray, object], np.ndarray]


def rk4_step(f: RightHandSide, t: float, x: np.ndarray, u: np.ndarray, params, dt: float,
             substeps: int = 1) -> np.ndarray:
    """Advance x from t to t + dt with the input held constant (zero-order hold)."""
    h = dt / substeps
    for i in range(substeps):
        ti = t + i * h
        k1 = f(ti, x, u, params)
        k2 = f(ti + 0.5 * h, x + 0.5 * h * k1, u, params)
        k3 = f(ti + 0.5 * h, x + 0.5 * h * k2, u, params)
        k4 = f(ti + h, x + h * k3, u, params)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x
