"""HiGHS through ``scipy.optimize.linprog`` (LPs only)."""

from __future__ import annotations

import time

import numpy as np

from ..errors import SolverBackendError
from ..solution import Status
from .base import ConvexProblem, RawResult

# scipy.optimize.linprog status codes.
_STATUS = {
    0: Status.OPTIMAL,
    1: Status.ITERATION_LIMIT,
    2: Status.INFEASIBLE,
    3: Status.UNBOUNDED,
    4: Status.SOLVER_ERROR,
}


class HighsBackend:
    name = "highs"
    capabilities = frozenset({"lp"})

    def __init__(self, tolerance: float = 1e-9):
        from scipy.optimize import linprog

        self._linprog = linprog
        self._options = {"primal_feasibility_tolerance": tolerance,
                         "dual_feasibility_tolerance": tolerance}

    def solve(self, problem: ConvexProblem) -> RawResult:
        if problem.P is not None:
            raise SolverBackendError(
                "highs (via scipy) solves LPs only; use solver='clarabel' for this QP."
            )
        started = time.perf_counter()
        try:
            res = self._linprog(problem.q, A_ub=problem.A, b_ub=problem.b,
                                bounds=(None, None), method="highs", options=self._options)
        except Exception as exc:
            raise SolverBackendError(
                f"highs failed on an LP with {problem.n_rows} rows: {exc}. Try solver='clarabel'."
            ) from exc
        elapsed = time.perf_counter() - started
        status = _STATUS.get(int(res.status), Status.SOLVER_ERROR)
        x = np.asarray(res.x, dtype=float) if status.has_solution and res.x is not None else None
        if x is None and status.has_solution:
            status = Status.SOLVER_ERROR
        iterations = int(getattr(res, "nit", 0) or 0)
        duals = None
        if x is not None and getattr(res, "ineqlin", None) is not None:
            duals = -np.asarray(res.ineqlin.marginals, dtype=float)  # scipy reports ∂f/∂b ≤ 0
        return RawResult(status, x, float(res.fun) if x is not None else float("nan"),
                         iterations, 0.0, elapsed, duals)
