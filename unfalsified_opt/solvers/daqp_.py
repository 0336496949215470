"""DAQP, a dual active-set solver for small dense QPs and LPs (the hot-path backend).

The working-set subproblems have a handful of variables and tens of rows: exactly the shape DAQP
is built for (model-predictive control), and it solves them in microseconds where an
interior-point method spends most of its time setting up. LPs go through DAQP's proximal-point
iterations and come back as exact vertices.
"""

from __future__ import annotations

import math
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
        # this runs twice at every event on problems of a few dozen rows, where each NumPy
        # call costs as much as a tenth of the solve: nothing is done twice or converted
        # when it already is what DAQP takes
        P = problem.P
        if problem.cones:  # every LP and QP is DAQP's; a cone is refused with the usual error
            ensure_capable(self, problem)
        q = _buffer(problem.q)
        H = np.zeros((q.shape[0], q.shape[0])) if P is None else _buffer(P)
        started = time.perf_counter()
        try:
            x, objective, flag, info = self._solve(
                H, q, _buffer(problem.A), _buffer(problem.b), **self._settings)
        except Exception as exc:
            raise SolverBackendError(
                f"daqp failed on a {problem.kind} with {problem.n_rows} rows: {exc}. "
                "Try solver='clarabel'."
            ) from exc
        elapsed = time.perf_counter() - started
        status = _STATUS.get(int(flag), Status.SOLVER_ERROR)
        duals = None
        if status is Status.OPTIMAL or status is Status.OPTIMAL_INACCURATE:
            x = _floats(x)
            # a handful of variables: Python's test per entry is faster than two NumPy calls
            if all(map(math.isfinite, x.tolist())):
                duals = _floats(info["lam"])
            else:
                status, x = Status.SOLVER_ERROR, None
        else:
            x = None
        return RawResult(status=status, x=x, objective=float(objective),
                         iterations=int(info["iterations"]), setup_time=float(info["setup_time"]),
                         solve_time=float(info["solve_time"]) or elapsed, duals=duals,
                         vertex=status is Status.OPTIMAL)


def _buffer(a) -> np.ndarray:
    """DAQP takes writable, C-contiguous float64 buffers; copy only when ``a`` is not one."""
    if type(a) is np.ndarray and a.dtype == np.float64:
        flags = a.flags
        if flags.c_contiguous and flags.writeable:
            return a
    return np.require(a, dtype=float, requirements=["C", "W"])


def _floats(a) -> np.ndarray:
    """``np.asarray(a, dtype=float)`` without the call when ``a`` already is one."""
    return a if type(a) is np.ndarray and a.dtype == np.float64 else np.asarray(a, dtype=float)
