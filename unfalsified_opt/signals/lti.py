"""Discrete-time LTI filters from continuous systems by exact (zero-order-hold) discretisation.

Accepts what a user would hand in: ``(num, den)`` polynomials, ``(A, B, C, D)`` matrices, a
``scipy.signal`` LTI system, or
a python-control ``TransferFunction`` / ``StateSpace`` (duck-typed, python-control is not a
dependency). A filter can run several independent channels at once (one input column each).
"""

from __future__ import annotations

import numpy as np
import scipy.signal

from ..errors import InvalidInputError


def _state_space(system):
    """(A, B, C, D) of a continuous SISO system in any of the accepted forms."""
    if isinstance(system, tuple) and len(system) == 4:
        return tuple(np.atleast_2d(np.asarray(m, dtype=float)) for m in system)
    if isinstance(system, tuple) and len(system) == 2:
        num, den = (np.atleast_1d(np.asarray(p, dtype=float)) for p in system)
        if den.size == 0 or den[0] == 0:
            raise InvalidInputError("the denominator must have a non-zero leading coefficient")
        if num.size > den.size:
            raise InvalidInputError("improper transfer function: numerator degree > denominator")
        if den.size == 1:  # a static gain: no state (tf2ss would give one, never reached
            # nor seen, that a filter bank would carry and multiply by zero every sample)
            return (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                    np.array([[num[0] / den[0]]]))
        return scipy.signal.tf2ss(num, den)
    if isinstance(system, scipy.signal.lti):
        ss = system.to_ss()
        return ss.A, ss.B, ss.C, ss.D
    if all(hasattr(system, k) for k in ("A", "B", "C", "D")):  # python-control StateSpace
        return (np.asarray(system.A, float), np.asarray(system.B, float),
                np.asarray(system.C, float), np.asarray(system.D, float))
    if hasattr(system, "num") and hasattr(system, "den"):  # python-control TransferFunction
        num = np.asarray(system.num[0][0], float)
        den = np.asarray(system.den[0][0], float)
        return scipy.signal.tf2ss(num, den)
    raise InvalidInputError(
        f"cannot make a filter from {type(system).__name__}; give (num, den), (A, B, C, D), a "
        "scipy.signal "
        "LTI system, or a python-control TransferFunction/StateSpace")


def discretize(system, dt: float):
    """Exact ZOH discretisation (Ad, Bd, Cd, Dd) of a continuous system (SISO in any accepted
    form; an ``(A, B, C, D)`` tuple may have several inputs and outputs)."""
    if not (np.isfinite(dt) and dt > 0):
        raise InvalidInputError(f"dt must be positive, got {dt}")
    A, B, C, D = _state_space(system)
    if A.size == 0:  # a static gain, with as many inputs and outputs as D has
        D = np.atleast_2d(D)
        return np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0)), D
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B, C, D), dt, method="zoh")
    return Ad, Bd, Cd, Dd


class FilterBank:
    """Several SISO filters F_1..F_K applied to the same ``channels`` inputs, stepped as one
    block-diagonal system (one matrix product per sample): ``step(u)`` returns a (K, channels)
    array, row k the output of F_k. The states start at zero."""

    def __init__(self, systems, dt: float, channels: int = 1):
        parts = [discretize(system, dt) for system in systems]
        if not parts:
            raise InvalidInputError("a filter bank needs at least one filter")
        import scipy.linalg

        self.A = scipy.linalg.block_diag(*[p[0] for p in parts])
        self.B = np.vstack([p[1] for p in parts])
        self.C = scipy.linalg.block_diag(*[p[2] for p in parts])
        self.D = np.vstack([p[3] for p in parts])
        self.dt = float(dt)
        self._x = np.zeros((self.A.shape[0], int(channels)))

    def step(self, u) -> np.ndarray:
        u = np.asarray(u, dtype=float).reshape(1, -1)
        if self._x.shape[0] == 0:  # static gains only
            return self.D * u
        # one input per channel: D u and B u are outer products, one term per entry, which
        # the elementwise product forms with the same bits at less than a matrix product's cost
        y = self.C @ self._x
        y += self.D * u
        x = self.A @ self._x
        x += self.B * u
        self._x = x
        return y

    def reset(self, channels=None) -> None:
        """Zero the state of the ``channels`` given (indices or a mask; None: all)."""
        if channels is None:
            self._x[:] = 0.0
        else:
            self._x[:, channels] = 0.0


class DiscreteFilter(FilterBank):
    """y_k = C x_k + D u_k, x_{k+1} = A x_k + B u_k, for ``channels`` inputs at once: a bank of
    one filter.

    ``step(u)`` takes the input of sample k (a scalar or one value per channel) and returns the
    output of sample k; the state starts at zero.
    """

    def __init__(self, system, dt: float, channels: int = 1):
        super().__init__([system], dt, channels)

    def step(self, u) -> np.ndarray:
        return super().step(u)[0]
