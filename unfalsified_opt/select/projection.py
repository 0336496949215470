"""Projection of a point onto a HalfspaceSet (QP; the minimal-change, bumpless selection)."""

from __future__ import annotations

import time

import numpy as np

from .._validate import theta_vector
from ..solution import Solution, Status
from . import _working_set as ws
from ._common import box_rows, qp_backend, resolve_backend, scale_of


def project(S, theta, *, solver=None, margin=1e-7, tol=1e-8) -> Solution:
    started = time.perf_counter()
    point = theta_vector(theta, S.n)
    rows = S._arrays()
    lower, upper = S.lower, S.upper
    slack0 = rows.h - rows.G @ point
    if S.box_violation(point) <= 0 and (slack0.size == 0 or np.min(slack0) >= 0):
        return Solution(Status.OPTIMAL, point, 0.0, "distance", "none", certified=True,
                        max_violation=0.0, total_time=time.perf_counter() - started)
    backend = qp_backend(resolve_backend(solver))
    margin = min(margin, 0.25 * float(np.min(upper - lower)))
    start_ws = ws.initial_working_set(slack0)
    # The box violation counts as a slack: with a zero-width box it is the only scale there is.
    sigma = max(scale_of(slack0[start_ws], upper - lower), S.box_violation(point))
    box_A, box_b = box_rows(point, lower + margin, upper - margin, sigma)
    last = {}

    def violation(u):
        last["theta"] = point + sigma * u
        last["slack"] = rows.h - rows.G @ last["theta"]
        return rows.kappa * margin - last["slack"]

    out = ws.solve(backend, q=np.zeros(S.n), P=np.eye(S.n), fixed_A=box_A, fixed_b=box_b,
                   rows_A=lambda idx: rows.G[idx],
                   rows_b=lambda idx: (slack0[idx] - rows.kappa[idx] * margin) / sigma,
                   violation=violation, working_set=start_ws, tol=tol, rhs_scale=1.0 / sigma)
    common = dict(solver=ws.answered_by(out), setup_time=out.setup_time, solve_time=out.solve_time,
                  iterations=out.iterations, n_solves=out.n_solves)
    if out.x is None:
        return Solution(out.status, None, float("nan"), "distance", working_set=out.working_set,
                        total_time=time.perf_counter() - started,
                        message=f"{ws.answered_by(out)} returned {out.status}", **common)
    theta_out = last["theta"]
    row_worst = float(-np.min(last["slack"])) if last["slack"].size else 0.0
    worst = max(S.box_violation(theta_out), row_worst)
    certified = worst <= tol
    status = out.status if certified else Status.OPTIMAL_INACCURATE
    return Solution(status, theta_out, float(np.linalg.norm(theta_out - point)), "distance",
                    certified=certified, max_violation=max(worst, 0.0),
                    working_set=ws.trim(out.working_set, last["slack"]),
                    total_time=time.perf_counter() - started, **common)
