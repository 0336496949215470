"""Least unfalsified level (Theorem 2.4; SPEC §2.3): min γ ≥ 0 s.t. |aᵀθ − b| ≤ γw, hard rows kept.

When the set is empty at the nominal specification this says by how much the specification
must be relaxed for some controller to survive the data, and which one.
"""

from __future__ import annotations

import time

import numpy as np

from .._validate import theta_vector, tolerance
from ..solution import DEFAULT_TOL, Solution, Status
from . import _working_set as ws
from ._common import box_rows, lp_backend, resolve_backend, scale_of
from .emptiness import prove_empty

HARD_MARGIN = 1e-7
"""Least distance by which the hard rows and the box are tightened in the LP, so that its vertex
solution passes certification despite solver round-off. Per row it is at least twice the set's
rounding bound at the box's largest |θ|; when the tightened LP has no solution, emptiness of the
hard rows and the box is decided by a proof on the untightened ones, and the LP is solved again
with the margin cut to half the depth of the phase-I point (never more than the set is thick)."""

_EPS = float(np.finfo(float).eps)


def least_level(S, *, solver=None, previous=None, tol=DEFAULT_TOL) -> Solution:
    started = time.perf_counter()
    tol = tolerance(tol)
    centre = None if previous is None else theta_vector(previous, S.n)
    backend = resolve_backend(solver)
    rows = S._arrays()
    lower, upper = S.lower, S.upper
    hard = rows.w <= 0
    reach = np.maximum(np.abs(lower), np.abs(upper))
    cap = 0.25 * float(np.min(upper - lower))
    row_margin = np.minimum(np.maximum(HARD_MARGIN, 2.0 * S.rounding_bound(reach)), cap)
    box_margin = min(max(HARD_MARGIN, 4.0 * _EPS * float(np.max(reach))), cap)
    outcomes = []
    out, theta = _tightened_lp(S, backend, centre, row_margin, box_margin, tol)
    outcomes.append(out)
    if theta is None:
        proof = prove_empty(S, backend, hard, tol=tol)
        if proof.outcome is not None:
            outcomes.append(proof.outcome)
        if proof.empty:
            return _failure(Status.INFEASIBLE, -proof.bound, outcomes, out, started,
                            "the hard (non-relaxable) rows and the box are inconsistent: every "
                            f"point violates one by at least {proof.bound:.3g} (LP-dual proof)")
        if not proof.depth >= -tol * S.length_scale:
            return _failure(Status.UNDECIDED, float("nan"), outcomes, out, started,
                            f"{ws.answered_by(out)} returned {out.status} and the hard rows "
                            "could not be proven inconsistent either: undecided")
        half_depth = 0.5 * max(proof.depth, 0.0)
        out, theta = _tightened_lp(S, backend, centre, np.minimum(row_margin, half_depth),
                                   min(box_margin, half_depth), tol)
        outcomes.append(out)
        if theta is None:
            return _failure(ws.unproven(out.status), float("nan"), outcomes, out, started,
                            f"{ws.answered_by(out)} returned {out.status}; the hard rows are "
                            f"consistent (phase-I depth {proof.depth:.3g})")
    excess = rows.G @ theta - rows.c
    rounding = S.rounding_bound(theta)
    level, worst = level_at(theta, excess, rounding, rows.w, lower, upper)
    certified = bool(worst <= tol * S.length_scale)
    optimal = certified and out.status == Status.OPTIMAL
    tightness = rows.w * level - excess
    return Solution(Status.OPTIMAL if optimal else Status.OPTIMAL_INACCURATE, theta, level,
                    "level", certified=certified, max_violation=worst,
                    working_set=ws.trim(out.working_set, tightness),
                    total_time=time.perf_counter() - started, **ws.timing(*outcomes))


def _tightened_lp(S, backend, previous, row_margin, box_margin, tol):
    """min γ over the relaxable rows at level γ, the hard rows and the box tightened by the
    margins: (outcome, θ or None)."""
    rows = S._arrays()
    n = S.n
    lower, upper = S.lower, S.upper
    centre = 0.5 * (lower + upper) if previous is None else previous
    excess_c = rows.G @ centre - rows.c  # γ needed at the centre is excess / w
    start_ws = ws.initial_working_set(-excess_c)
    sigma = scale_of(excess_c[start_ws], upper - lower)
    # γ = γ_s·g with γ_s the level the centre needs, so that every variable is O(1).
    relaxable = rows.w > 0
    gamma_s = max(1.0, float(np.max(excess_c[relaxable] / rows.w[relaxable], initial=0.0)))
    hard_margin = np.where(relaxable, 0.0, row_margin * rows.kappa)
    box_A, box_b = box_rows(centre, lower + box_margin, upper - box_margin, sigma)
    fixed_A = np.vstack([np.hstack([box_A, np.zeros((2 * n, 1))]),
                         np.concatenate([np.zeros(n), [-1.0]])[None, :]])
    fixed_b = np.concatenate([box_b, [0.0]])

    def violation(x):
        excess = rows.G @ (centre + sigma * x[:n]) - rows.c + hard_margin
        return excess - rows.w * (gamma_s * x[n])

    q = np.zeros(n + 1)
    q[n] = 1.0
    out = ws.solve(lp_backend(backend), q=q, P=None, fixed_A=fixed_A, fixed_b=fixed_b,
                   rows_A=lambda idx: np.hstack([rows.G[idx],
                                                 -(gamma_s / sigma) * rows.w[idx, None]]),
                   rows_b=lambda idx: -(excess_c[idx] + hard_margin[idx]) / sigma,
                   violation=violation, working_set=start_ws, tol=tol * S.length_scale,
                   rhs_scale=1.0 / sigma)
    return out, (None if out.x is None else centre + sigma * out.x[:n])


def level_at(theta, excess, rounding, w, lower, upper) -> tuple[float, float]:
    """(smallest γ ≥ 0 at which θ satisfies every relaxable row even after rounding, proven
    upper bound on the worst violation of a hard row or the box), NaN-propagating."""
    relaxable = w > 0
    level = float(np.max((excess[relaxable] + rounding[relaxable]) / w[relaxable], initial=0.0))
    box_round = _EPS * np.abs(theta)
    box = np.concatenate([lower - theta + box_round, theta - upper + box_round])
    worst = float(np.max(np.concatenate([excess[~relaxable] + rounding[~relaxable], box, [0.0]])))
    if np.isnan(excess).any():
        level = float("nan")
    return level, worst


def _failure(status, figure, outcomes, out, started, message) -> Solution:
    return Solution(status, None, figure, "level", message=message, working_set=out.working_set,
                    total_time=time.perf_counter() - started, **ws.timing(*outcomes))
