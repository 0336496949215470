"""OSQP (ADMM, first-order) for the QP stages; warm start by x and y.

OSQP is the common choice in model-predictive control for large sparse QPs. ADMM alone reaches
about its tolerance (here 1e-7), so solution polishing (a KKT solve on the guessed active set)
is switched on: when it succeeds the answer is exact to round-off, as with an active-set method.

It is registered for QPs only. Posed as a QP with P = 0, the working-set LPs were measured to
hit the iteration limit (10⁴ ADMM steps) or to stop 1e-3 relative off the optimal radius: their
optima are degenerate vertices, and the trust-region rows (right-hand sides ~1e3) make the
relative tolerance coarse. The selection rules therefore hand the LP stages of a QP-only backend
to the default chain (``select/_common.lp_backend``), as they hand QPs of an LP-only backend to
Clarabel. ``OsqpBackend(lp=True)`` keeps the LP capability for experiments.

The registry name ``"osqp"`` is OSQP followed by Clarabel (:func:`with_clarabel_fallback`):
on ill-conditioned subproblems (a wedge of half-angle 1e-4 far outside the trust region, the
thin feasible region of the tie-break stage) ADMM ends at the iteration limit or with an
inexact infeasibility certificate, and the engine must still answer. ``Solution.solver`` shows
which backend answered (``osqp`` or ``osqp+clarabel``). The bare ``OsqpBackend()`` is what the
conformance kit checks; its known differences are recorded there.
A warm start hands OSQP the previous primal point and the previous multipliers mapped to the
new rows (0 for new rows); the new problem is set up afresh (its rows changed), which OSQP
allows. Inaccurate infeasibility certificates are not taken as proofs (see ``_STATUS``).
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import SolverBackendError
from ..solution import Status
from ._quiet import quiet_stdout
from .base import ConvexProblem, RawResult, WarmStart, ensure_capable
from .clarabel_ import _zero_csc, dense_to_csc


class OsqpBackend:
    name = "osqp"

    def __init__(self, tolerance: float = 1e-7, max_iter: int = 10_000, warm_start: bool = True,
                 lp: bool = False):
        import osqp

        self._osqp = osqp
        self.capabilities = frozenset({"qp"} | ({"warm_start"} if warm_start else set())
                                      | ({"lp"} if lp else set()))
        self._settings = dict(verbose=False, eps_abs=tolerance, eps_rel=tolerance,
                              eps_prim_inf=1e-9, eps_dual_inf=1e-9, max_iter=max_iter,
                              polishing=True, warm_starting=warm_start)
        codes = osqp.SolverStatus
        self._status = {
            codes.OSQP_SOLVED: Status.OPTIMAL,
            codes.OSQP_SOLVED_INACCURATE: Status.OPTIMAL_INACCURATE,
            codes.OSQP_PRIMAL_INFEASIBLE: Status.INFEASIBLE,
            codes.OSQP_DUAL_INFEASIBLE: Status.UNBOUNDED,
            codes.OSQP_MAX_ITER_REACHED: Status.ITERATION_LIMIT,
            codes.OSQP_TIME_LIMIT_REACHED: Status.ITERATION_LIMIT,
            # *_INFEASIBLE_INACCURATE: an empty set is acted on (relaxation), so an inexact
            # certificate must not count as a proof; the fallback chain passes it on.
        }

    def solve(self, problem: ConvexProblem, warm: WarmStart | None = None) -> RawResult:
        ensure_capable(self, problem)
        started = time.perf_counter()
        k, m = problem.n_variables, problem.n_rows
        P = _zero_csc(k) if problem.P is None else dense_to_csc(np.triu(problem.P))
        try:
            solver = self._osqp.OSQP()
            solver.setup(P, np.asarray(problem.q, dtype=float), dense_to_csc(problem.A),
                         np.full(m, -np.inf), np.asarray(problem.b, dtype=float),
                         **self._settings)
            if warm is not None and "warm_start" in self.capabilities \
                    and warm.x.shape == (k,):
                solver.warm_start(x=warm.x, y=warm.mapped_duals(m))
            setup = time.perf_counter() - started
            with quiet_stdout():  # "Polishing not needed" is printed whatever verbose says
                res = solver.solve(raise_error=False)
        except Exception as exc:
            raise SolverBackendError(
                f"osqp failed on a {problem.kind} with {m} rows: {exc}. Try solver='clarabel'."
            ) from exc
        elapsed = time.perf_counter() - started - setup
        info = res.info
        status = self._status.get(info.status_val, Status.SOLVER_ERROR)
        x = np.asarray(res.x, dtype=float) if status.has_solution else None
        if x is not None and not np.all(np.isfinite(x)):
            status, x = Status.SOLVER_ERROR, None
        return RawResult(
            status=status, x=x, objective=float(info.obj_val) if x is not None else float("nan"),
            iterations=int(info.iter), setup_time=setup,
            solve_time=max(float(info.solve_time + info.polish_time), 0.0) or elapsed,
            duals=np.asarray(res.y, dtype=float) if x is not None else None,
            vertex=x is not None and int(info.status_polish) == 1,
        )


def with_clarabel_fallback():
    """The ``"osqp"`` registry entry: OSQP, and Clarabel when OSQP has no definite answer."""
    from .clarabel_ import ClarabelBackend
    from .fallback import FallbackChain

    return FallbackChain([OsqpBackend(), ClarabelBackend()])
