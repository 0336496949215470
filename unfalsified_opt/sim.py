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


FloatRightHandSide = Callable[[float, list, object, object], tuple]


def rk4_step_floats(f: FloatRightHandSide, t: float, x, u, params, dt: float,
                    substeps: int = 1) -> list[float]:
    """``rk4_step`` for a state held as a short sequence of Python floats, ``f`` returning one.

    For a plant of a few states stepped every sample, NumPy's fixed cost per operation on a
    6-element array (about 1 µs, a dozen of them per step) outweighs the arithmetic; plain
    floats avoid it. The stage points and the order of every sum are those of ``rk4_step``, so
    on the same right-hand side the two give the same bits.
    """
    h = dt / substeps
    half = 0.5 * h
    sixth = h / 6.0
    for i in range(substeps):
        ti = t + i * h
        k1 = f(ti, x, u, params)
        k2 = f(ti + half, [a + half * b for a, b in zip(x, k1, strict=True)], u, params)
        k3 = f(ti + half, [a + half * b for a, b in zip(x, k2, strict=True)], u, params)
        k4 = f(ti + h, [a + h * b for a, b in zip(x, k3, strict=True)], u, params)
        x = [a + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
             for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)]
    return x
