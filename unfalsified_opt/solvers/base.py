"""The problem a backend solves and the raw answer it gives back.

Every selection rule reduces to a small dense problem

    minimise  ½ xᵀ P x + qᵀ x   subject to   A x ≤ b

(``P`` absent for an LP). The working-set strategy keeps these problems small (tens of rows),
so dense storage is the right choice; backends convert to their native format.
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

    @property
    def kind(self) -> str:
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


class Backend(Protocol):
    """What a solver adapter provides. One file per backend, one entry in the registry."""

    name: str
    capabilities: frozenset[str]  # subset of {"lp", "qp"}

    def solve(self, problem: ConvexProblem) -> RawResult: ...
