"""HiGHS (dual simplex) through its own Python API, ``highspy`` (LPs; warm start by added rows).

Why ``highspy`` and not ``scipy.optimize.linprog(method="highs")``, which runs the same solver:
linprog validates and converts its input and builds a fresh model at every call, and it cannot
keep a model between calls. Constraint generation is the textbook case for the opposite: each
round adds a few rows to the previous LP, and a dual simplex re-solve from the previous basis
takes a handful of pivots. This backend keeps the model in ``RawResult.state``; handed back
through :class:`~.base.WarmStart` it adds the new rows, updates the right-hand sides and
re-solves from the retained basis. Anything it cannot map (a dropped row, another objective,
another backend's state) is solved cold. QP stages are left to a QP backend (the selection
rules hand them to Clarabel and report ``highs+clarabel``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..errors import SolverBackendError
from ..solution import Status
from ._quiet import quiet_stdout
from .base import ConvexProblem, RawResult, WarmStart, ensure_capable


@dataclass
class _HighsState:
    """A live HiGHS model and, for each row of the problem it last solved, its model row."""

    highs: object
    model_row: np.ndarray
    q: np.ndarray
    used: bool = False


class HighsBackend:
    name = "highs"

    def __init__(self, tolerance: float = 1e-9, warm_start: bool = True):
        import highspy

        self._highspy = highspy
        self._tolerance = tolerance
        self.capabilities = frozenset({"lp", "warm_start"} if warm_start else {"lp"})
        model = highspy.HighsModelStatus
        self._status = {
            model.kOptimal: Status.OPTIMAL,
            model.kInfeasible: Status.INFEASIBLE,
            model.kUnbounded: Status.UNBOUNDED,
            model.kIterationLimit: Status.ITERATION_LIMIT,
            model.kTimeLimit: Status.ITERATION_LIMIT,
            # kUnboundedOrInfeasible, kSolveError, kUnknown, ...: no definite answer
        }

    def solve(self, problem: ConvexProblem, warm: WarmStart | None = None) -> RawResult:
        ensure_capable(self, problem)
        started = time.perf_counter()
        try:
            state = self._reuse(problem, warm)
            if state is None:
                state = self._build(problem)
            setup = time.perf_counter() - started
            highs = state.highs
            highs.run()
            solve_time = time.perf_counter() - started - setup
            model_status = highs.getModelStatus()
            status = self._status.get(model_status, Status.SOLVER_ERROR)
            x = duals = None
            if status.has_solution:
                solution = highs.getSolution()
                x = np.asarray(solution.col_value, dtype=float)
                row_dual = np.asarray(solution.row_dual, dtype=float)
                duals = -row_dual[state.model_row]  # HiGHS reports ∂f/∂b ≤ 0 on ≤ rows
                if not np.all(np.isfinite(x)):
                    status, x, duals = Status.SOLVER_ERROR, None, None
            info = highs.getInfo()
            objective = float(info.objective_function_value) if x is not None else float("nan")
            iterations = int(info.simplex_iteration_count)
        except SolverBackendError:
            raise
        except Exception as exc:
            raise SolverBackendError(
                f"highs failed on an LP with {problem.n_rows} rows: {exc}. Try solver='clarabel'."
            ) from exc
        return RawResult(status, x, objective, max(iterations, 0), setup, max(solve_time, 0.0),
                         duals, state=state if "warm_start" in self.capabilities else None)

    def _build(self, problem: ConvexProblem) -> _HighsState:
        h = _quiet_highs(self._highspy)
        for option, value in (("output_flag", False), ("presolve", "off"),
                              ("primal_feasibility_tolerance", self._tolerance),
                              ("dual_feasibility_tolerance", self._tolerance)):
            h.setOptionValue(option, value)
        k = problem.n_variables
        inf = self._highspy.kHighsInf
        h.addVars(k, np.full(k, -inf), np.full(k, inf))
        h.changeColsCost(k, np.arange(k, dtype=np.int32), np.asarray(problem.q, dtype=float))
        _add_rows(h, problem.A, problem.b, inf)
        return _HighsState(h, np.arange(problem.n_rows), np.array(problem.q, dtype=float))

    def _reuse(self, problem: ConvexProblem, warm: WarmStart | None) -> _HighsState | None:
        """The previous model with the new rows added and every right-hand side updated, or
        None when the new problem is not the previous one plus rows."""
        if warm is None or "warm_start" not in self.capabilities:
            return None
        state = warm.state
        if not isinstance(state, _HighsState) or state.used:
            return None
        row_map = np.asarray(warm.row_map)
        if (row_map.shape[0] != problem.n_rows or not np.array_equal(state.q, problem.q)):
            return None
        old = row_map >= 0
        if np.unique(row_map[old]).size != state.model_row.shape[0]:
            return None  # a row was dropped (or repeated): not an extension
        state.used = True
        h = state.highs
        inf = self._highspy.kHighsInf
        n_model = int(h.getNumRow())
        new = np.flatnonzero(~old)
        model_row = np.empty(problem.n_rows, dtype=np.int64)
        model_row[old] = state.model_row[row_map[old]]
        model_row[new] = n_model + np.arange(new.size)
        if new.size:
            _add_rows(h, problem.A[new], problem.b[new], inf)
        idx = np.flatnonzero(old)
        if idx.size:
            h.changeRowsBounds(idx.size, model_row[idx].astype(np.int32), np.full(idx.size, -inf),
                               np.asarray(problem.b[idx], dtype=float))
        return _HighsState(h, model_row, state.q)


def _add_rows(h, A: np.ndarray, b: np.ndarray, inf: float) -> None:
    m = A.shape[0]
    nonzero = A != 0
    rows, cols = np.nonzero(nonzero)
    starts = np.zeros(m, dtype=np.int32)
    np.cumsum(np.count_nonzero(nonzero, axis=1)[:-1], out=starts[1:])
    h.addRows(m, np.full(m, -inf), np.asarray(b, dtype=float), rows.size, starts,
              cols.astype(np.int32), np.asarray(A[rows, cols], dtype=float))


def _quiet_highs(highspy):
    """A new HiGHS instance, without the banner its constructor writes to stdout."""
    with quiet_stdout():
        return highspy.Highs()
