"""cvxpy as the reference path: the problem is rebuilt and canonicalised at every call.

This is deliberately the naive way (what a user would write first); the benchmarks measure the
engine's default path against it.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import SolverBackendError
from ..solution import Status
from .base import ConvexProblem, RawResult


class CvxpyBackend:
    name = "cvxpy"
    capabilities = frozenset({"lp", "qp"})

    def __init__(self, inner_solver: str = "CLARABEL"):
        import cvxpy

        self._cp = cvxpy
        self._inner = inner_solver
        self._status = {
            cvxpy.OPTIMAL: Status.OPTIMAL,
            cvxpy.OPTIMAL_INACCURATE: Status.OPTIMAL_INACCURATE,
            cvxpy.INFEASIBLE: Status.INFEASIBLE,
            cvxpy.INFEASIBLE_INACCURATE: Status.INFEASIBLE,
            cvxpy.UNBOUNDED: Status.UNBOUNDED,
            cvxpy.UNBOUNDED_INACCURATE: Status.UNBOUNDED,
            cvxpy.USER_LIMIT: Status.ITERATION_LIMIT,
        }

    def solve(self, problem: ConvexProblem) -> RawResult:
        cp = self._cp
        started = time.perf_counter()
        x = cp.Variable(problem.n_variables)
        objective = problem.q @ x
        if problem.P is not None:
            objective = objective + 0.5 * cp.quad_form(x, cp.psd_wrap(problem.P))
        rows = problem.A @ x <= problem.b
        prob = cp.Problem(cp.Minimize(objective), [rows])
        try:
            prob.solve(solver=self._inner)
        except cp.error.SolverError as exc:
            raise SolverBackendError(
                f"cvxpy with {self._inner} failed on a {problem.kind} with {problem.n_rows} rows: "
                f"{exc}. Try solver='clarabel'."
            ) from exc
        elapsed = time.perf_counter() - started
        status = self._status.get(prob.status, Status.SOLVER_ERROR)
        value = None if x.value is None else np.asarray(x.value, dtype=float)
        if value is None and status.has_solution:
            status = Status.SOLVER_ERROR
        stats = prob.solver_stats
        iterations = int(stats.num_iters or 0) if stats is not None else 0
        solve_time = float(stats.solve_time or 0.0) if stats is not None else 0.0
        duals = None
        if value is not None and rows.dual_value is not None:
            duals = np.asarray(rows.dual_value, dtype=float).reshape(-1)
        return RawResult(status, value if status.has_solution else None,
                         float(prob.value) if value is not None else float("nan"),
                         iterations, max(elapsed - solve_time, 0.0), solve_time, duals)
