"""Clarabel called directly on CSC arrays (the default backend)."""

from __future__ import annotations

import functools
import time

import numpy as np
import scipy.sparse as sp

from ..errors import SolverBackendError
from ..solution import Status
from .base import ConvexProblem, RawResult

_STATUS = {
    "Solved": Status.OPTIMAL,
    "AlmostSolved": Status.OPTIMAL_INACCURATE,
    "PrimalInfeasible": Status.INFEASIBLE,
    "AlmostPrimalInfeasible": Status.INFEASIBLE,
    "DualInfeasible": Status.UNBOUNDED,
    "AlmostDualInfeasible": Status.UNBOUNDED,
    "MaxIterations": Status.ITERATION_LIMIT,
    "MaxTime": Status.ITERATION_LIMIT,
}


class ClarabelBackend:
    name = "clarabel"
    capabilities = frozenset({"lp", "qp", "socp"})

    def __init__(self, tolerance: float = 1e-9, max_iter: int = 200):
        import clarabel

        self._clarabel = clarabel
        self._settings = clarabel.DefaultSettings()
        self._settings.verbose = False
        self._settings.max_iter = max_iter
        self._settings.tol_gap_abs = tolerance
        self._settings.tol_gap_rel = tolerance
        self._settings.tol_feas = tolerance
        self._settings.presolve_enable = False

    def solve(self, problem: ConvexProblem) -> RawResult:
        started = time.perf_counter()
        k = problem.n_variables
        P = _zero_csc(k) if problem.P is None else dense_to_csc(np.triu(problem.P))
        A_rows, b_rows = [problem.A], [problem.b]
        cones = [self._clarabel.NonnegativeConeT(problem.n_rows)]
        for F, g in problem.cones:
            A_rows.append(np.atleast_2d(F))
            b_rows.append(np.atleast_1d(g))
            cones.append(self._clarabel.SecondOrderConeT(len(b_rows[-1])))
        A = dense_to_csc(np.vstack(A_rows) if problem.cones else problem.A)
        b = np.concatenate(b_rows) if problem.cones else problem.b
        try:
            solver = self._clarabel.DefaultSolver(P, problem.q, A, b, cones, self._settings)
            setup = time.perf_counter() - started
            raw = solver.solve()
        except Exception as exc:  # a Rust panic surfaces as a generic exception
            raise SolverBackendError(
                f"clarabel failed on a {problem.kind} with {problem.n_rows} rows: {exc}. "
                "Try solver='highs' (LPs) or solver='cvxpy'."
            ) from exc
        status = _STATUS.get(str(raw.status), Status.SOLVER_ERROR)
        x = np.asarray(raw.x, dtype=float) if status.has_solution else None
        if x is not None and not np.all(np.isfinite(x)):
            status, x = Status.SOLVER_ERROR, None
        return RawResult(
            status=status,
            x=x,
            objective=float(raw.obj_val),
            iterations=int(raw.iterations),
            setup_time=setup,
            solve_time=float(raw.solve_time),
            duals=np.asarray(raw.z, dtype=float)[: problem.n_rows] if x is not None else None,
        )


@functools.lru_cache(maxsize=64)
def _zero_csc(k: int) -> sp.csc_matrix:
    """The empty P of an LP; read-only, so it is shared between calls."""
    return sp.csc_matrix((k, k))


def dense_to_csc(M: np.ndarray) -> sp.csc_matrix:
    """CSC of a small dense matrix, built directly (scipy's generic conversion costs more than
    the solve of a working-set problem)."""
    nonzero = M.T != 0
    cols, rows = np.nonzero(nonzero)
    indptr = np.zeros(M.shape[1] + 1, dtype=np.int64)
    np.cumsum(np.bincount(cols, minlength=M.shape[1]), out=indptr[1:])
    return sp.csc_matrix((M.T[nonzero], rows, indptr), shape=M.shape)
