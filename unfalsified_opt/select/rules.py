"""Selection rules as small immutable strategy objects handed to the supervisor."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..solution import Solution


class SelectionRule(Protocol):
    name: str

    def select(self, S, previous: np.ndarray, hint: np.ndarray | None) -> Solution: ...


@dataclass(frozen=True)
class ChebyshevRule:
    """The centre of the largest inscribed ball (the monograph's eq. 3.120), ties broken
    toward the controller in the loop."""

    solver: str | None = None
    tie_break: bool = True
    strategy: str = "working_set"
    name: str = "chebyshev"

    def select(self, S, previous, hint) -> Solution:
        return S.chebyshev_center(self.solver, previous=previous, working_set=hint,
                                  tie_break=self.tie_break, strategy=self.strategy)


@dataclass(frozen=True)
class ProjectionRule:
    """The point of the set nearest the falsified controller (minimal change)."""

    solver: str | None = None
    margin: float = 1e-7
    name: str = "projection"

    def select(self, S, previous, hint) -> Solution:
        return S.project(previous, self.solver, margin=self.margin)


RULES = {"chebyshev": ChebyshevRule, "projection": ProjectionRule}


def make_rule(name: str, solver: str | None = None) -> SelectionRule:
    from ..errors import InvalidInputError

    if name not in RULES:
        raise InvalidInputError(f"unknown selection rule {name!r}; choose from {sorted(RULES)}")
    return RULES[name](solver=solver)
