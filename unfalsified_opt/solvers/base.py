"""The problem a backend solves and the raw answer it gives back.

Every selection rule reduces to a small dense problem

    minimise  ½ xᵀ P x + qᵀ x   subject to   A x ≤ b

(``P`` absent for an LP). The working-set strategy keeps these problems small (tens of rows),
so dense storage is the right choice; backends convert to their native format.

The protocol (``Backend``): a ``name``, ``capabilities`` (a subset of ``{"lp", "qp",
"warm_start"}``) and ``solve(problem)``. Backends with ``"warm_start"`` also accept
``solve(problem, warm=WarmStart(...))``: the previous answer of a related problem (the previous
round of constraint generation, which has the same variables and a superset of the rows). Every
backend maps its native status codes onto :class:`~unfalsified_opt.solution.Status` with a
table in its own file; a code missing from the table becomes ``solver_error``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..solution import Status


@dataclass(frozen=True)
class ConvexProblem:
    q: np.ndarray
    A: np.ndarray
    b: np.ndarray
    P: np.ndarray | None = None
    cones: tuple = ()
    """Second-order cones, each a pair (F, g) requiring s = g − F x to satisfy
    s₀ ≥ ‖s₁:‖ (what an ellipse or a disc constraint becomes). Only backends with the
    ``"soc"`` capability accept them."""

    @property
    def kind(self) -> str:
        if self.cones:
            return "socp"
        return "lp" if self.P is None else "qp"

    @property
    def n_variables(self) -> int:
        return self.q.shape[0]

    @property
    def n_rows(self) -> int:
        return self.A.shape[0]


@dataclass(frozen=True)
class RawResult:
    status: Status
    x: np.ndarray | None
    objective: float
    iterations: int
    setup_time: float
    solve_time: float
    duals: np.ndarray | None = None
    """Multipliers y ≥ 0 of the rows A x ≤ b (q + Px + Aᵀy = 0 at the optimum), if reported."""
    backend: str = ""
    """Which backend answered (set by a fallback chain)."""
    vertex: bool = False
    """True for active-set answers, which satisfy their active rows exactly (no polishing)."""
    state: object = None
    """Backend-owned handle for a warm start (e.g. a HiGHS model to add rows to), or None.
    It is handed back through :class:`WarmStart` and may be consumed (mutated) by that call."""


@dataclass(frozen=True)
class WarmStart:
    """The previous answer, handed to a backend with the ``"warm_start"`` capability.

    ``row_map[i]`` is the index in the previous problem of row i of the new one, or −1 for a
    row that is new. ``duals`` are the previous problem's multipliers (in its row order).
    A backend that cannot use some part (a foreign ``state``, a dropped row, a changed
    objective) falls back to what it can use, down to a cold start: a warm start changes the
    work done, never the answer beyond the solver's tolerance (the conformance kit checks it).
    """

    x: np.ndarray
    row_map: np.ndarray
    duals: np.ndarray | None = None
    state: object = None

    def mapped_duals(self, n_rows: int) -> np.ndarray | None:
        """The previous multipliers in the new row order (0 for new rows), if any."""
        if self.duals is None or self.row_map.shape[0] != n_rows:
            return None
        y = np.zeros(n_rows)
        old = self.row_map >= 0
        y[old] = self.duals[self.row_map[old]]
        return y


class Backend(Protocol):
    """What a solver adapter provides. One file per backend, one entry in the registry."""

    name: str
    capabilities: frozenset[str]  # subset of {"lp", "qp", "socp", "warm_start"}

    def solve(self, problem: ConvexProblem) -> RawResult: ...


def accepts_warm_start(backend) -> bool:
    return "warm_start" in backend.capabilities


def ensure_capable(backend, problem: ConvexProblem) -> None:
    """Refuse a problem class the backend does not solve, rather than ignore part of it."""
    if problem.kind not in backend.capabilities:
        from ..errors import SolverBackendError

        raise SolverBackendError(
            f"{backend.name} does not solve {problem.kind} problems "
            f"(it solves {', '.join(sorted(backend.capabilities - {'warm_start'}))}); "
            "try solver='clarabel'")
