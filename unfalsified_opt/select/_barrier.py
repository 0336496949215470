"""A small dense log-barrier interior-point method for convex quadratic constraints.

Solves, for a handful of variables z = (δ, [s]) and tens of rows,

    minimise  cᵀz + ½ zᵀHz   s.t.   δᵀPᵢδ + 2qᵢᵀδ + rᵢ + eᵢ s ≤ 0,   lo < δ < hi,

with every Pᵢ ⪰ 0 (the caller passes convex restrictions), by damped Newton steps on
t·objective − Σ log(slacks), t growing geometrically (Boyd & Vandenberghe §11.3). The Newton
system is (n+1)×(n+1); it is solved after a Jacobi (diagonal) scaling so that coordinates of
very different size (θ₁ ∈ [5e-6, 1e4] next to θ₂ ∈ [0, 1e4]) do not ruin its conditioning; the
Newton direction itself is invariant under such scalings. Everything is vectorised NumPy:
for n ≤ 6 this is faster than any solver call (SPEC §5 anchors).

The start must be strictly feasible; the callers construct one (the slack variable s of the
deepest-point problem makes δ = 0 feasible, and the projection starts from a deep point).
At the end of a centring step at parameter t the duality gap of the convex problem is at most
about (number of barrier terms)/t: ``gap`` reports that bound. A centring step that ends
because the decrement fell below the round-off of the barrier value, or because the line search
made no progress, is *not* centred: the bound does not hold there, and the result says
``converged=False`` (the callers then restart from the point reached, with fresh data).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GROWTH = 16.0
MAX_NEWTON = 400
CENTRING_TOL = 1e-7
"""Newton decrement²/2 at which a centring step stops: the gap bound is then within a factor of
about 1 + 1e-3 of (number of terms)/t, and the caller applies a safety factor of 2 or more."""
ROUNDOFF = 1e-13
"""Decrements below this fraction of |barrier value| are below its round-off: stop there."""


@dataclass
class BarrierResult:
    z: np.ndarray
    gap: float
    newton_steps: int
    converged: bool
    """The gap target was reached with every centring step finished by the Newton-decrement
    test (not stopped by the step cap or a failed line search): only then is ``gap`` a bound."""


def _constraint_values(z, P, q, r, e, n):
    d = z[:n]
    g = np.einsum("i,kij,j->k", d, P, d) + 2.0 * (q @ d) + r
    if e is not None:
        g = g + e * z[n]
    return g


def solve(c, H, P, q, r, e, lo, hi, z0, *, gap_tol: float, t0: float,
          gap_rel: float = 0.0) -> BarrierResult:
    """Minimise cᵀz + ½zᵀHz over the rows (P, q, r, e) and the box lo < δ < hi, from z0.

    ``e`` is the coefficient of the last variable s in each row (``None``: no s variable).
    The run stops once the gap bound is at most max(gap_tol, gap_rel·|cᵀz|): a target relative
    to the objective reached, which the caller cannot know before the solve.
    """
    n = lo.shape[0]
    dim = z0.shape[0]
    n_terms = r.shape[0] + 2 * n
    z = z0.copy()
    t = t0
    steps = 0
    twoP = 2.0 * P

    def barrier(zz):
        g = _constraint_values(zz, P, q, r, e, n)
        d = zz[:n]
        up, down = hi - d, d - lo
        if np.any(g >= 0) or np.any(up <= 0) or np.any(down <= 0):
            return np.inf, g, up, down
        obj = c @ zz + (0.5 * zz @ H @ zz if H is not None else 0.0)
        return (t * obj - np.sum(np.log(-g)) - np.sum(np.log(up)) - np.sum(np.log(down)),
                g, up, down)

    value, g, up, down = barrier(z)
    if not np.isfinite(value):
        raise ValueError("barrier start is not strictly feasible")
    clean = True
    while True:
        centred = False
        for _ in range(MAX_NEWTON):
            d = z[:n]
            grad_rows = np.zeros((r.shape[0], dim))
            grad_rows[:, :n] = np.einsum("kij,j->ki", twoP, d) + 2.0 * q
            if e is not None:
                grad_rows[:, n] = e
            inv = -1.0 / g  # positive
            grad = t * (c + (H @ z if H is not None else 0.0)) + grad_rows.T @ inv
            grad[:n] += 1.0 / up - 1.0 / down
            hess = (grad_rows * (inv**2)[:, None]).T @ grad_rows
            hess[:n, :n] += np.einsum("k,kij->ij", inv, twoP)
            hess[np.arange(n), np.arange(n)] += 1.0 / up**2 + 1.0 / down**2
            if H is not None:
                hess += t * H
            scaling = 1.0 / np.sqrt(np.maximum(np.diag(hess), 1e-300))
            try:
                y = np.linalg.solve(hess * scaling[:, None] * scaling[None, :], -grad * scaling)
            except np.linalg.LinAlgError:
                y = np.linalg.lstsq(hess * scaling[:, None] * scaling[None, :],
                                    -grad * scaling, rcond=None)[0]
            step = y * scaling
            decrement = -grad @ step
            steps += 1
            if decrement <= 2.0 * CENTRING_TOL:
                centred = True
                break
            if decrement <= ROUNDOFF * abs(value):
                break  # below the round-off of the barrier value: stuck, not centred
            alpha = 1.0
            for _ in range(80):
                trial = z + alpha * step
                new_value, new_g, new_up, new_down = barrier(trial)
                if new_value <= value - 0.25 * alpha * decrement:
                    break
                alpha *= 0.5
            else:
                break  # no progress possible at this t: round-off floor
            z, value, g, up, down = trial, new_value, new_g, new_up, new_down
        clean = clean and centred
        target = max(gap_tol, gap_rel * abs(float(c @ z)))
        if n_terms / t <= target or steps >= MAX_NEWTON:
            return BarrierResult(z, n_terms / t, steps, clean and n_terms / t <= target)
        t *= GROWTH
        value, g, up, down = barrier(z)
