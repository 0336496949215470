"""DAQP, a dual active-set solver for small dense QPs and LPs (the hot-path backend).

The working-set subproblems have a handful of variables and tens of rows: exactly the shape DAQP
is built for (model-predictive control), and it solves them in microseconds where an
interior-point method spends most of its time setting up. LPs go through DAQP's proximal-point
iterations and come back as exact vertices.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import SolverBackendError
from ..solution import Status
from .base import ConvexProblem, RawResult, ensure_capable

# DAQP exit flags (daqp/include/constants.h).
_STATUS = {
    1: Status.OPTIMAL,
    2: Status.OPTIMAL,  # soft optimal: only soft rows may be violated, and we declare none
    3: Status.OPTIMAL_INACCURATE,  # optimal after cycling, may violate a row slightly
    -1: Status.INFEASIBLE,
    -3: Status.UNBOUNDED,
    -4: Status.ITERATION_LIMIT,
    -7: Status.ITERATION_LIMIT,
}


class DaqpBackend:
    name = "daqp"
    capabilities = frozenset({"lp", "qp"})

    def __init__(self, tolerance: float = 1e-9, iter_limit: int = 10_000):
        import daqp

        self._solve = daqp.solve
        self._settings = {"primal_tol": tolerance, "iter_limit": iter_limit}

    def solve(self, problem: ConvexProblem) -> RawResult:
        ensure_capable(self, problem)
        k = problem.n_variables
        H = np.zeros((k, k)) if problem.P is None else _buffer(problem.P)
        started = time.perf_counter()
        try:
            x, objective, flag, info = self._solve(
                H, _buffer(problem.q), _buffer(problem.A), _buffer(problem.b), **self._settings)
        except Exception as exc:
            raise SolverBackendError(
                f"daqp failed on a {problem.kind} with {problem.n_rows} rows: {exc}. "
                "Try solver='clarabel'."
            ) from exc
        elapsed = time.perf_counter() - started
        status = _STATUS.get(int(flag), Status.SOLVER_ERROR)
        x = np.asarray(x, dtype=float) if status.has_solution else None
        if x is not None and not np.isfinite(x).all():
            status, x = Status.SOLVER_ERROR, None
        return RawResult(
            status=status, x=x, objective=float(objective), iterations=int(info["iterations"]),
            setup_time=float(info["setup_time"]), solve_time=float(info["solve_time"]) or elapsed,
            duals=np.asarray(info["lam"], dtype=float) if x is not None else None,
            vertex=status == Status.OPTIMAL,
        )


def _buffer(a) -> np.ndarray:
    """DAQP takes writable, C-contiguous float64 buffers; copy only when ``a`` is not one."""
    return np.require(a, dtype=float, requirements=["C", "W"])
