"""Outer bounding box of a HalfspaceSet: 2n LPs, each bound proven by LP duality.

For min qᵀu s.t. A u ≤ b over a subset of the rows (plus the box), any y ≥ 0 gives
qᵀu = rᵀu − yᵀAu ≥ min_{u ∈ box} rᵀu − yᵀb with r = q + Aᵀy, for every feasible u of the full
problem. The backend's multipliers, clipped at zero, are such a y: the bound holds however
inaccurate the solver was (a poor y only makes it looser), so ``prune`` can rely on it
(``emptiness.dual_bound``, padded for the rounding of its arithmetic and of the scaled rows).

A backend's "infeasible" is not taken as a proof: the box is then "infeasible" only when
``emptiness.prove_empty`` proves it, else "undecided"; either way there is no box (prune keeps
every row).
"""

from __future__ import annotations

import time

import numpy as np

from .._validate import tolerance
from ..solution import BoundingBox, Status
from . import _working_set as ws
from ._common import box_rows, lp_backend, resolve_backend, scale_of
from .emptiness import dual_bound, prove_empty

_EPS = float(np.finfo(float).eps)


def bounding_box(S, *, solver=None, tol=1e-8, enlarge=0.0) -> BoundingBox:
    started = time.perf_counter()
    tol = tolerance(tol)
    enlarge = tolerance(enlarge, "enlarge")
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
    # The scaled data are rounded images of the stored rows: the box in u is widened by its
    # rounding and each right-hand side charged with its own (dot product, subtraction, division).
    lo_u = (lower - centre) / sigma - 4 * _EPS * (np.abs(lower) + np.abs(centre)) / sigma
    hi_u = (upper - centre) / sigma + 4 * _EPS * (np.abs(upper) + np.abs(centre)) / sigma
    rhs_error = (n + 4) * _EPS * (np.abs(rows.G) @ np.abs(centre) + np.abs(rhs)) / sigma
    box_error = 4 * _EPS * np.concatenate([np.abs(upper), np.abs(lower)]) / sigma + 4 * _EPS * (
        np.concatenate([np.abs(centre), np.abs(centre)]) / sigma)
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
                           violation=violation, working_set=start_ws,
                           tol=tol * S.length_scale,
                           rhs_scale=1.0 / sigma)
            n_solves += out.n_solves
            if out.status == Status.INFEASIBLE:
                proof = prove_empty(S, backend, tol=tol) if enlarge == 0.0 else None
                status = "infeasible" if proof is not None and proof.empty else "undecided"
                if proof is not None and proof.outcome is not None:
                    n_solves += proof.outcome.n_solves
                return BoundingBox(status, None, None, time.perf_counter() - started, n_solves)
            if out.x is None:
                return BoundingBox(str(out.status), None, None, time.perf_counter() - started,
                                   n_solves)
            # min sign·u_j ≥ bound, so θ_j ≥ c_j + σ·bound (sign +1) or ≤ c_j − σ·bound (−1)
            if out.duals is None:  # no multipliers: the box alone still bounds the set
                bound = dual_bound(q, box_A, box_b, None, lo_u, hi_u)
            else:
                b_error = np.concatenate([box_error, rhs_error[out.duals_rows]])
                bound = dual_bound(q, out.A, out.b, out.duals, lo_u, hi_u, b_error=b_error)
            step = sign * sigma * bound
            target[j] = centre[j] + step - sign * 2 * _EPS * (abs(centre[j]) + abs(step))
    return BoundingBox("optimal", np.maximum(result_lo, lower), np.minimum(result_hi, upper),
                       time.perf_counter() - started, n_solves)
