"""An ordered chain of backends: the next one is tried when a backend gives no definite answer.

Definite answers are a solution (optimal or inaccurate) and a proof of infeasibility or
unboundedness; a solver error or an exhausted iteration budget passes the problem on. The
answering backend's name is recorded in ``RawResult.backend``. A warm start is forwarded only to
the backends that accept one (and each ignores another backend's state).
"""

from __future__ import annotations

import dataclasses

from ..solution import Status
from .base import Backend, ConvexProblem, RawResult, WarmStart, accepts_warm_start

_DEFINITE = (Status.OPTIMAL, Status.OPTIMAL_INACCURATE, Status.INFEASIBLE, Status.UNBOUNDED)


class FallbackChain:
    def __init__(self, backends: list[Backend]):
        if not backends:
            raise ValueError("a fallback chain needs at least one backend")
        self.backends = list(backends)
        self.name = "→".join(b.name for b in self.backends)
        self.capabilities = frozenset.union(*(b.capabilities for b in self.backends))

    def solve(self, problem: ConvexProblem, warm: WarmStart | None = None) -> RawResult:
        capable = [b for b in self.backends if problem.kind in b.capabilities]
        raw = None
        for backend in capable:
            if warm is not None and accepts_warm_start(backend):
                raw = backend.solve(problem, warm=warm)
            else:
                raw = backend.solve(problem)
            raw = dataclasses.replace(raw, backend=backend.name)
            if raw.status in _DEFINITE:
                return raw
        return raw
