"""Outer bounding box of a HalfspaceSet: 2n LPs, each bound proven by LP duality.

For min qᵀu s.t. A u ≤ b over a subset of the rows (plus the box), any y ≥ 0 gives
qᵀu = rᵀu − yᵀAu ≥ min_{u ∈ box} rᵀu − yᵀb with r = q + Aᵀy, for every feasible u of the full
problem. The backend's multipliers, clipped at zero, are such a y: the bound holds however
inaccurate the solver was (a poor y only makes it looser), so ``prune`` can rely on it.
"""

from __future__ import annotations

import time

import numpy as np

from ..sets.halfspace import BoundingBox
from ..solution import Status
from . import _working_set as ws
from ._common import box_rows, lp_backend, resolve_backend, scale_of

PAD = 1e-12
"""Relative padding for the floating-point rounding of the bound's own arithmetic."""


def dual_bound(q, A, b, duals, lo, hi) -> float:
    """A proven lower bound on min qᵀu over {A u ≤ b, lo ≤ u ≤ hi} from multipliers y."""
    y = np.zeros(A.shape[0]) if duals is None else np.maximum(duals, 0.0)
    r = q + A.T @ y
    bound = float(np.sum(np.minimum(r * lo, r * hi)) - b @ y)
    return bound - PAD * (1.0 + abs(bound) + float(np.abs(b) @ y))


def bounding_box(S, *, solver=None, tol=1e-8, enlarge=0.0) -> BoundingBox:
    started = time.perf_counter()
    backend = lp_backend(resolve_backend(solver))
    rows = S._arrays()
    n = S.n
    lower, upper = S.lower - enlarge, S.upper + enlarge
    rhs = rows.h + enlarge * rows.kappa
    centre = 0.5 * (lower + upper)
    slack_c = rhs - rows.G @ centre
    start_ws = ws.initial_working_set(slack_c)
    sigma = scale_of(slack_c[start_ws], upper - lower)
    box_A, box_b = box_rows(centre, lower, upper, sigma)
    lo_u, hi_u = (lower - centre) / sigma, (upper - centre) / sigma
    result_lo, result_hi = np.empty(n), np.empty(n)
    n_solves = 0
    for j in range(n):
        for sign, target in ((1.0, result_lo), (-1.0, result_hi)):
            q = np.zeros(n)
            q[j] = sign

            def violation(u):
                return rows.G @ (centre + sigma * u) - rhs

            out = ws.solve(backend, q=q, P=None, fixed_A=box_A, fixed_b=box_b,
                           rows_A=lambda idx: rows.G[idx],
                           rows_b=lambda idx: slack_c[idx] / sigma,
                           violation=violation, working_set=start_ws, tol=tol,
                           rhs_scale=1.0 / sigma)
            n_solves += out.n_solves
            if out.status == Status.INFEASIBLE:
                return BoundingBox("infeasible", None, None, time.perf_counter() - started,
                                   n_solves)
            if out.x is None:
                return BoundingBox(str(out.status), None, None, time.perf_counter() - started,
                                   n_solves)
            # min sign·u_j ≥ bound, so θ_j ≥ c_j + σ·bound (sign +1) or ≤ c_j − σ·bound (−1)
            bound = dual_bound(q, out.A, out.b, out.duals, lo_u, hi_u)
            target[j] = centre[j] + sign * sigma * bound
    return BoundingBox("optimal", np.maximum(result_lo, lower), np.minimum(result_hi, upper),
                       time.perf_counter() - started, n_solves)
