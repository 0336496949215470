"""Selection rules as small immutable strategy objects handed to the supervisor."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np

from .._validate import tolerance
from ..errors import InvalidInputError
from ..solution import Solution
from ._common import fraction, resolve_backend


class SelectionRule(Protocol):
    name: str

    def select(self, S, previous: np.ndarray, hint: np.ndarray | None) -> Solution: ...


@dataclass(frozen=True)
class ChebyshevRule:
    """The centre of the largest inscribed ball (the monograph's eq. 3.120), ties broken
    toward the controller in the loop."""

    solver: object = None  # a backend name, instance, or None for the default chain
    tie_break: bool = True
    strategy: str = "working_set"
    name: str = "chebyshev"
    set_kind: ClassVar[str] = "polytope"

    def __post_init__(self):
        if not isinstance(self.strategy, str) or self.strategy not in ("working_set", "full"):
            raise InvalidInputError(
                f"unknown strategy {self.strategy!r}; use 'working_set' or 'full'")

    def select(self, S, previous, hint) -> Solution:
        return S.chebyshev_center(self.solver, previous=previous, working_set=hint,
                                  tie_break=self.tie_break, strategy=self.strategy)


@dataclass(frozen=True)
class DeepProjectionRule:
    """The point nearest the falsified controller among those at least ``depth`` (a fraction)
    as deep as the Chebyshev centre: between the centre (depth → 1) and the projection
    (depth → 0). It moves the controller as little as possible while keeping it well inside
    the set, so that the next datum does not falsify it at once."""

    solver: object = None  # a backend name, instance, or None for the default chain
    depth: float = 0.5
    name: str = "deep_projection"
    set_kind: ClassVar[str] = "polytope"

    def __post_init__(self):
        fraction(self.depth, "depth")

    def select(self, S, previous, hint) -> Solution:
        return S.chebyshev_center(self.solver, previous=previous, working_set=hint,
                                  tie_break=True, depth_fraction=self.depth)


@dataclass(frozen=True)
class ProjectionRule:
    """The point of the set nearest the falsified controller (minimal change)."""

    solver: object = None  # a backend name, instance, or None for the default chain
    margin: float = 1e-7
    name: str = "projection"
    set_kind: ClassVar[str] = "polytope"

    def __post_init__(self):
        tolerance(self.margin, "margin")

    def select(self, S, previous, hint) -> Solution:
        return S.project(previous, self.solver, margin=self.margin)


@dataclass(frozen=True)
class DeepestPointRule:
    """The point of a QuadraticSet with the largest minimum normalised slack (SPEC §2.3)."""

    solver: object = None  # a backend name, instance, or None for the default chain
    name: str = "deepest"
    set_kind: ClassVar[str] = "quadratic"

    def select(self, S, previous, hint) -> Solution:
        # the previous event's working set seeds this one's (its tightest rows, trimmed)
        return S.deepest_point(self.solver, previous=previous, working_set=hint)


@dataclass(frozen=True)
class QuadraticProjectionRule:
    """The point of a QuadraticSet nearest the falsified controller (minimal change), with
    every row tightened by ``margin`` (QuadraticSet.project): margin 0 lands on the boundary,
    where the next streamed row falsifies the controller again at once."""

    solver: object = None
    margin: float = 0.0
    name: str = "quadratic_projection"
    set_kind: ClassVar[str] = "quadratic"

    def select(self, S, previous, hint) -> Solution:
        return S.project(previous, self.solver, margin=self.margin)


RULES = {"chebyshev": ChebyshevRule, "deep_projection": DeepProjectionRule,
         "projection": ProjectionRule, "deepest": DeepestPointRule,
         "quadratic_projection": QuadraticProjectionRule}

_QUADRATIC_RULES = ("deepest", "quadratic_projection")
"""Rules on a QuadraticSet, whose solver is its own barrier method named "newton"; the LP/QP
backends do not apply, so their solver argument is passed through unresolved."""


def make_rule(name: str, solver=None, **options) -> SelectionRule:
    """A rule by name; ``options`` are its fields (e.g. ``depth`` for deep_projection).

    For polytope rules the backend is resolved here, once, so that events do not pay for
    building it (and the first event does not pay for importing it)."""
    if name not in RULES:
        raise InvalidInputError(f"unknown selection rule {name!r}; choose from {sorted(RULES)}")
    if name in _QUADRATIC_RULES:
        return RULES[name](solver=solver, **options)
    return RULES[name](solver=resolve_backend(solver), **options)
