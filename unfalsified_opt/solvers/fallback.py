"""An ordered chain of backends: the next one is tried when a backend gives no definite answer.

Definite answers are an optimal solution and a proof of infeasibility or unboundedness; a solver
error or an exhausted iteration budget passes the problem on. An inaccurate solution
(``optimal_inaccurate``, e.g. DAQP after cycling on a degenerate LP) is kept, and the next
backends are asked for an optimal one; if none gives it, the inaccurate solution is returned
(the benchmark found DAQP's inaccurate radii up to 1.4e-5 relative off on robot-arm events).
The answering backend's name is recorded in ``RawResult.backend``. A warm start is forwarded
only to the backends that accept one (and each ignores another backend's state).
"""

from __future__ import annotations

import dataclasses

from ..errors import UnknownSolverError
from ..solution import Status
from .base import Backend, ConvexProblem, RawResult, WarmStart, accepts_warm_start

_DEFINITE = (Status.OPTIMAL, Status.INFEASIBLE, Status.UNBOUNDED)


class FallbackChain:
    def __init__(self, backends: list[Backend]):
        if not backends:
            from . import available_solvers

            raise UnknownSolverError(
                "a fallback chain needs at least one backend; available: "
                f"{', '.join(available_solvers()) or 'none (pip install daqp clarabel)'}")
        self.backends = list(backends)
        self.name = "→".join(b.name for b in self.backends)
        self.capabilities = frozenset.union(*(b.capabilities for b in self.backends))
        self._first = {kind: next((b for b in self.backends if kind in b.capabilities), None)
                       for kind in ("lp", "qp", "socp")}

    def first_for(self, kind: str) -> Backend | None:
        """The first member that solves problems of this kind (what ``solve`` asks first)."""
        first = self._first.get(kind, False)
        if first is False:  # a kind outside the table: look it up
            first = next((b for b in self.backends if kind in b.capabilities), None)
        return first

    def solve(self, problem: ConvexProblem, warm: WarmStart | None = None) -> RawResult:
        capable = [b for b in self.backends if problem.kind in b.capabilities]
        raw = inaccurate = None
        for backend in capable:
            if warm is not None and accepts_warm_start(backend):
                raw = backend.solve(problem, warm=warm)
            else:
                raw = backend.solve(problem)
            raw = dataclasses.replace(raw, backend=backend.name)
            if raw.status == Status.OPTIMAL:
                return raw
            if raw.status in _DEFINITE:
                return raw if inaccurate is None else inaccurate
            if raw.status == Status.OPTIMAL_INACCURATE and inaccurate is None:
                inaccurate = raw
        return raw if inaccurate is None else inaccurate
