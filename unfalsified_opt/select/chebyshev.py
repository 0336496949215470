"""Certified Chebyshev centre of a HalfspaceSet (SPEC §2.3, corrected eq. 3.120–3.123).

Stage 1 (LP): max δ s.t. ĝᵢᵀθ + κᵢδ ≤ ĥᵢ for the stored rows and the box, δ free. δ* < 0 proves
the set empty. Stage 2 (QP, tie-break): min ‖θ − θ_prev‖² s.t. every row keeps slack
β·δ*: among the points at least β as deep as the centre, the one closest to the controller in the
loop. With β = 1 − 10⁻³ (the default) this breaks ties between equally good centres so the
controller does not jump; a smaller β gives a "deep projection" between the Chebyshev centre
(β → 1) and the plain projection (β → 0). Both stages run by constraint generation
in shifted, scaled coordinates θ = θ_c + σu (θ_c the previous point, σ the size of the slacks
there), which keeps the small problems well conditioned. The returned radius is recomputed from
all rows at the returned point.
"""

from __future__ import annotations

import time

import numpy as np

from .._validate import theta_vector
from ..errors import InvalidInputError
from ..solution import Solution, Status
from . import _working_set as ws
from ._common import box_rows, lp_backend, qp_backend, resolve_backend, scale_of

TIE_BREAK_DEPTH = 1.0 - 1e-3
"""β: the tie-broken centre keeps at least this fraction of the maximal radius."""


def chebyshev_center(S, *, solver=None, previous=None, working_set=None, tie_break=True,
                     depth_fraction=TIE_BREAK_DEPTH, strategy="working_set",
                     tol=1e-8) -> Solution:
    started = time.perf_counter()
    if strategy not in ("working_set", "full"):
        raise InvalidInputError(f"unknown strategy {strategy!r}; use 'working_set' or 'full'")
    if not 0.0 <= depth_fraction <= 1.0:
        raise InvalidInputError(f"depth_fraction must lie in [0, 1], got {depth_fraction}")
    backend = resolve_backend(solver)
    rows = S._arrays()
    n, m = S.n, rows.G.shape[0]
    lower, upper = S.lower, S.upper
    centre = 0.5 * (lower + upper) if previous is None else theta_vector(previous, n)
    slack_c = rows.h - rows.G @ centre
    if strategy == "full":
        start_ws = np.arange(m)
    else:
        start_ws = ws.initial_working_set(slack_c, working_set)
    sigma = scale_of(slack_c[start_ws], upper - lower)
    box_A, box_b = box_rows(centre, lower, upper, sigma)
    last = {}

    def stage1_violation(x):
        theta = centre + sigma * x[:n]
        last["slack"] = rows.h - rows.G @ theta
        return rows.kappa * (sigma * x[n]) - last["slack"]

    q1 = np.zeros(n + 1)
    q1[n] = -1.0
    out1 = ws.solve(
        lp_backend(backend), q=q1, P=None,
        fixed_A=np.hstack([box_A, np.ones((2 * n, 1))]), fixed_b=box_b,
        rows_A=lambda idx: np.hstack([rows.G[idx], rows.kappa[idx, None]]),
        rows_b=lambda idx: slack_c[idx] / sigma,
        violation=stage1_violation, working_set=start_ws, tol=tol, rhs_scale=1.0 / sigma,
    )
    timing = [out1]
    if out1.status == Status.INFEASIBLE or (out1.x is not None and sigma * out1.x[n] < -tol):
        bound = -np.inf if out1.x is None else float(sigma * out1.x[n])
        return _result(Status.INFEASIBLE, None, bound, timing, out1.working_set, started,
                       message="the set is empty")
    if out1.x is None:
        return _result(out1.status, None, float("nan"), timing, out1.working_set, started,
                       message=f"{ws.answered_by(out1)} returned {out1.status}")
    theta = centre + sigma * out1.x[:n]
    slack = last["slack"]
    delta_star = float(sigma * out1.x[n])
    final_ws = out1.working_set
    status = out1.status

    if tie_break and delta_star > tol:
        qp = qp_backend(backend)
        delta2 = depth_fraction * delta_star
        box2_A, box2_b = box_rows(centre, lower + delta2, upper - delta2, sigma)
        last2 = {}

        def stage2_violation(u):
            last2["theta"] = centre + sigma * u
            last2["slack"] = rows.h - rows.G @ last2["theta"]
            return rows.kappa * delta2 - last2["slack"]

        out2 = ws.solve(
            qp, q=np.zeros(n), P=np.eye(n), fixed_A=box2_A, fixed_b=box2_b,
            rows_A=lambda idx: rows.G[idx],
            rows_b=lambda idx: (slack_c[idx] - rows.kappa[idx] * delta2) / sigma,
            violation=stage2_violation, working_set=final_ws, tol=tol,
            rhs_scale=1.0 / sigma,
        )
        timing.append(out2)
        if out2.x is not None and out2.status.has_solution:
            theta, slack = last2["theta"], last2["slack"]
            final_ws = out2.working_set
            if out2.status != Status.OPTIMAL:
                status = Status.OPTIMAL_INACCURATE

    radius, violation = certified_radius(theta, slack, rows.kappa, lower, upper)
    certified = violation <= tol
    if not certified:
        status = Status.OPTIMAL_INACCURATE
    return _result(status, theta, radius, timing, ws.trim(final_ws, slack), started,
                   certified=certified, max_violation=violation)


def certified_radius(theta, slack, kappa, lower, upper) -> tuple[float, float]:
    """(radius, worst violation) at θ from the slack of every row and the box."""
    box_slack = min(float(np.min(theta - lower)), float(np.min(upper - theta)))
    directional = slack[kappa > 0]
    radius = min(box_slack, float(np.min(directional)) if directional.size else np.inf)
    worst = max(-radius, float(-np.min(slack)) if slack.size else -np.inf, 0.0)
    return radius, worst


def _result(status, theta, figure, outcomes, working_set, started, *, certified=False,
            max_violation=float("nan"), message="") -> Solution:
    return Solution(
        status=status, theta=theta, figure=float(figure), figure_name="radius",
        solver=ws.answered_by(*outcomes),
        setup_time=sum(o.setup_time for o in outcomes),
        solve_time=sum(o.solve_time for o in outcomes),
        iterations=sum(o.iterations for o in outcomes), certified=certified,
        max_violation=max_violation, n_solves=sum(o.n_solves for o in outcomes),
        working_set=working_set, total_time=time.perf_counter() - started, message=message,
    )
