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
    capabilities = frozenset({"lp", "qp", "socp"})

    def __init__(self, inner_solver: str = "CLARABEL"):
        import cvxpy

        from ..errors import UnknownSolverError

        inner_solver = inner_solver.upper()
        if inner_solver not in cvxpy.installed_solvers():
            raise UnknownSolverError(
                f"cvxpy has no solver {inner_solver!r}; installed in cvxpy: "
                f"{', '.join(cvxpy.installed_solvers())} (use e.g. solver='cvxpy:OSQP')")
        self._cp = cvxpy
        self._inner = inner_solver
        # The direct Clarabel backend's tolerances, so that the two paths agree to 1e-9; other
        # routed solvers run with cvxpy's defaults for them.
        self._options = ({"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9}
                         if inner_solver == "CLARABEL" else {})
        self.name = "cvxpy" if inner_solver == "CLARABEL" else f"cvxpy:{inner_solver}"
        self._status = {
            cvxpy.OPTIMAL: Status.OPTIMAL,
            cvxpy.OPTIMAL_INACCURATE: Status.OPTIMAL_INACCURATE,
            cvxpy.INFEASIBLE: Status.INFEASIBLE,
            cvxpy.INFEASIBLE_INACCURATE: Status.INFEASIBLE,
            cvxpy.UNBOUNDED: Status.UNBOUNDED,
            cvxpy.UNBOUNDED_INACCURATE: Status.UNBOUNDED,
            cvxpy.USER_LIMIT: Status.ITERATION_LIMIT,
            # cvxpy.SOLVER_ERROR and anything new: solver_error (the .get default below)
        }

    def solve(self, problem: ConvexProblem) -> RawResult:
        cp = self._cp
        started = time.perf_counter()
        x = cp.Variable(problem.n_variables)
        objective = problem.q @ x
        if problem.P is not None:
            objective = objective + 0.5 * cp.quad_form(x, cp.psd_wrap(problem.P))
        rows = problem.A @ x <= problem.b
        cones = [cp.SOC(g[0] - F[0] @ x, g[1:] - F[1:] @ x) for F, g in problem.cones]
        prob = cp.Problem(cp.Minimize(objective), [rows, *cones])
        try:
            prob.solve(solver=self._inner, **self._options)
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
