"""Least unfalsified level (Theorem 2.4; SPEC §2.3): min γ ≥ 0 s.t. |aᵀθ − b| ≤ γw, hard rows kept.

When the set is empty at the nominal specification this says by how much the specification
must be relaxed for some controller to survive the data, and which one.
"""

from __future__ import annotations

import time

import numpy as np

from .._validate import theta_vector
from ..solution import Solution, Status
from . import _working_set as ws
from ._common import box_rows, lp_backend, resolve_backend, scale_of

HARD_MARGIN = 1e-7
"""Distance by which the hard rows and the box are tightened in the LP, so that its vertex
solution passes certification despite solver round-off."""


def least_level(S, *, solver=None, previous=None, tol=1e-8) -> Solution:
    started = time.perf_counter()
    backend = resolve_backend(solver)
    rows = S._arrays()
    n = S.n
    lower, upper = S.lower, S.upper
    centre = 0.5 * (lower + upper) if previous is None else theta_vector(previous, n)
    excess_c = rows.G @ centre - rows.c  # γ needed at the centre is excess / w
    start_ws = ws.initial_working_set(-excess_c)
    sigma = scale_of(excess_c[start_ws], upper - lower)
    # γ = γ_s·g with γ_s the level the centre needs, so that every variable is O(1).
    relaxable = rows.w > 0
    gamma_s = max(1.0, float(np.max(excess_c[relaxable] / rows.w[relaxable], initial=0.0)))
    margin = min(HARD_MARGIN, 0.25 * float(np.min(upper - lower)))
    hard_margin = np.where(relaxable, 0.0, margin * rows.kappa)
    box_A, box_b = box_rows(centre, lower + margin, upper - margin, sigma)
    fixed_A = np.vstack([np.hstack([box_A, np.zeros((2 * n, 1))]),
                         np.concatenate([np.zeros(n), [-1.0]])[None, :]])
    fixed_b = np.concatenate([box_b, [0.0]])
    last = {}

    def violation(x):
        last["theta"] = centre + sigma * x[:n]
        last["excess"] = rows.G @ last["theta"] - rows.c
        return last["excess"] - rows.w * (gamma_s * x[n])

    q = np.zeros(n + 1)
    q[n] = 1.0
    out = ws.solve(lp_backend(backend), q=q, P=None, fixed_A=fixed_A, fixed_b=fixed_b,
                   rows_A=lambda idx: np.hstack([rows.G[idx],
                                                 -(gamma_s / sigma) * rows.w[idx, None]]),
                   rows_b=lambda idx: -(excess_c[idx] + hard_margin[idx]) / sigma,
                   violation=violation, working_set=start_ws, tol=tol, rhs_scale=1.0 / sigma)
    common = dict(solver=ws.answered_by(out), setup_time=out.setup_time, solve_time=out.solve_time,
                  iterations=out.iterations, n_solves=out.n_solves)
    if out.x is None:
        message = ("the hard (non-relaxable) rows and the box are inconsistent"
                   if out.status == Status.INFEASIBLE
                   else f"{ws.answered_by(out)} returned {out.status}")
        return Solution(out.status, None, float("nan"), "level", message=message,
                        working_set=out.working_set, total_time=time.perf_counter() - started,
                        **common)
    theta = last["theta"]
    level, worst = level_at(theta, last["excess"], rows.w, S.box_violation(theta))
    certified = worst <= tol
    status = out.status if certified else Status.OPTIMAL_INACCURATE
    tightness = rows.w * level - last["excess"]
    return Solution(status, theta, level, "level", certified=certified, max_violation=worst,
                    working_set=ws.trim(out.working_set, tightness),
                    total_time=time.perf_counter() - started, **common)


def level_at(theta, excess, w, box_violation) -> tuple[float, float]:
    """(smallest γ ≥ 0 at which θ satisfies the relaxable rows, worst hard-row violation)."""
    relaxable = w > 0
    level = float(np.max(excess[relaxable] / w[relaxable], initial=0.0))
    hard = excess[~relaxable]
    worst = max(float(np.max(hard, initial=0.0)), box_violation, 0.0)
    return level, worst
