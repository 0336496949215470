"""The records set queries return (Solution, Certificate, BoundingBox), their status
vocabulary, and the default tolerance they are judged with. Below the sets and the rules, so
that both import from here and not from each other."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

DEFAULT_TOL = 1e-8
"""Membership and certification tolerance, relative to the set's own scale (docs/engine.md,
"Tolerance model"): HalfspaceSet rows may be exceeded by tol·length_scale (θ units),
QuadraticSet rows by tol in their normalised units."""


class Status(StrEnum):
    """Shared status vocabulary; every backend maps its native codes onto these."""

    OPTIMAL = "optimal"
    OPTIMAL_INACCURATE = "optimal_inaccurate"
    INFEASIBLE = "infeasible"
    UNBOUNDED = "unbounded"
    ITERATION_LIMIT = "iteration_limit"
    SOLVER_ERROR = "solver_error"
    UNDECIDED = "undecided"
    """A set query found no certified point and could not prove the set empty either: an open
    question, never to be read as "empty". Only set queries return it, never a backend."""

    @property
    def has_solution(self) -> bool:
        return self in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE)


@dataclass(frozen=True)
class Solution:
    """Result of a set query or selection rule.

    ``theta`` is never handed out uncertified: ``certified`` is True only when ``theta`` itself
    was checked against every stored row and the box, and ``max_violation`` is the proven upper
    bound that check gave (the computed violation plus its floating-point rounding bound; see
    docs/engine.md, "Tolerance model"). ``status == "infeasible"`` is returned only with a proof
    of emptiness; without one the status is ``undecided``. ``figure`` is the figure of merit
    named by ``figure_name`` (Chebyshev radius, least level, projection distance, ...),
    recomputed from all rows at the returned point wherever that is possible, not copied from
    the solver.
    """

    status: Status
    theta: np.ndarray | None
    figure: float
    figure_name: str
    solver: str
    setup_time: float = 0.0
    solve_time: float = 0.0
    iterations: int = 0
    certified: bool = False
    max_violation: float = float("nan")
    n_solves: int = 0
    working_set: np.ndarray | None = field(default=None, repr=False)
    total_time: float = 0.0
    message: str = ""

    @property
    def ok(self) -> bool:
        """A certified point is available."""
        return self.status.has_solution and self.certified and self.theta is not None


@dataclass(frozen=True)
class Certificate:
    """The check of one point against every stored row and the box (``HalfspaceSet.certify``).

    ``max_violation`` is a proven upper bound (θ units, ≥ 0) on the exact violation of every row as
    the user gave it (divided by its norm) and of the box: the computed violation plus its rounding
    bound. NaN when the point or a row holds NaN. ``slack`` is the computed ĥ − Ĝθ at the point.
    """

    certified: bool
    max_violation: float
    slack: np.ndarray


@dataclass(frozen=True)
class BoundingBox:
    status: str
    lower: np.ndarray | None
    upper: np.ndarray | None
    solve_time: float
    n_solves: int
