"""The falsify-and-select loop (the supervisor), called once per sample.

Per sample: the new constraints are appended to the set and the controller that is in the loop
(or waiting to enter it) is checked against the new rows only — O(n × new rows), no solver.
When the data falsify it, the configured selection rule picks a new, certified θ, which enters
the loop after the computation delay. An empty set is a result, handled by a logged policy:

- ``reset``: discard the data except the latest sample and select again;
- ``relax``: raise the specification level to the least unfalsified level γ* (×(1 + margin))
  and select at that level (adaptive truncated-space unfalsified control, Theorem 2.4);
- ``window``: forget the data older than ``window`` seconds, return to the nominal level and
  select again; if the recent data alone empty the set, relax to their least level. A relaxed
  level is temporary: ``window`` seconds later the old data are forgotten and the nominal level
  is restored (re-checking θ against the remaining rows), so one transient, such as the
  actuator catching up at start-up, does not set the level for the rest of the interval
  (forgetting with resets on emptiness, SPEC §2.4; the least level over the recent data,
  Theorem 2.4);
- ``keep``: keep the last controller and suspend falsification until the next data reset;
- ``raise``: raise :class:`EmptySetError`.

``relax`` and ``window`` need a set with a specification level (``least_level`` and
``set_level``: a HalfspaceSet); for a QuadraticSet the supervisor refuses them when it is
built. If the selection at the relaxed level finds no certified point, the level the set had
before the policy acted is restored, so a suspended set is never left relaxed with nothing
scheduled to restore it.

A selection that finds no certified point and does not prove the set empty (status
``undecided``, a solver failure, a nonconvex set searched locally) is logged as
``selection_failed``; it is never read as "empty". The falsified controller stays in the loop
only until a selection succeeds: the supervisor retries at a later sample even when no new row
violates that controller, because the rows that already falsified it are still there. The next
attempt waits until the set holds ``retry_growth`` times as many rows: with more rows the set
only shrinks, so retrying at every sample would repeat the same failing search at every sample.

Pruning (``prune_growth`` > 0, a QuadraticSet): before a selection, once the set holds
``prune_growth`` times the rows it held after the last prune, the rows proven redundant on an
outer box are dropped (``QuadraticSet.prune(method="box")``, SPEC §2.4: no membership answer
changes, now or after any forgetting). The events' ``n_constraints`` then count the kept rows.
A selection can change, though: the deepest point maximises the least normalised slack of the
stored rows, and a redundant row can be the least-slack one (docs/engine.md §4), so it is off
by default.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._validate import theta_vector, tolerance
from .errors import EmptySetError, InvalidInputError
from .select.rules import ChebyshevRule, SelectionRule
from .sets.halfspace import HalfspaceSet
from .sets.quadratic import QuadraticSet
from .solution import Solution, Status

SET_KINDS = {"polytope": HalfspaceSet, "quadratic": QuadraticSet}
"""The set class each packaged rule's ``set_kind`` selects from."""

EMPTY_POLICIES = ("reset", "relax", "window", "keep", "raise")
LEVEL_POLICIES = ("relax", "window")
"""The policies that change the specification level (a set with least_level / set_level)."""


def _has_level(unfalsified_set) -> bool:
    return hasattr(unfalsified_set, "least_level") and hasattr(unfalsified_set, "set_level")

EVENT_FIELDS = ("t", "kind", "n_constraints", "figure", "solver", "status", "solve_time_s",
                "n_solves", "level", "violation", "tag")
"""Columns of events.csv before the θ columns (theta_1 … theta_n)."""


@dataclass(frozen=True)
class SupervisorConfig:
    rule: SelectionRule = field(default_factory=ChebyshevRule)
    empty_policy: str = "relax"
    delay: float = 0.0
    relax_margin: float = 0.1
    relax_selection: str = "rule"
    window: float = 0.05
    falsify_tol: float = 0.0
    retry_growth: float = 2.0
    prune_growth: float = 0.0

    def __post_init__(self):
        if not callable(getattr(self.rule, "select", None)):
            raise InvalidInputError(
                f"rule must be a selection rule (an object with select(S, previous, hint)), "
                f"got {self.rule!r}; build one with unfalsified_opt.select.make_rule")
        if not isinstance(self.empty_policy, str) or self.empty_policy not in EMPTY_POLICIES:
            raise InvalidInputError(
                f"unknown empty_policy {self.empty_policy!r}; choose from {EMPTY_POLICIES}")
        if self.relax_selection not in ("rule", "least_level"):
            raise InvalidInputError(f"relax_selection must be 'rule' or 'least_level', got "
                                    f"{self.relax_selection!r}")
        # a NaN or infinite falsify_tol would switch falsification off without a word
        for name in ("delay", "relax_margin", "falsify_tol", "window", "retry_growth"):
            tolerance(getattr(self, name), name)
        if not self.window > 0:
            raise InvalidInputError(f"window must be a positive number, got {self.window}")
        if not self.retry_growth >= 1:
            raise InvalidInputError(f"retry_growth must be at least 1, got {self.retry_growth}")
        tolerance(self.prune_growth, "prune_growth")
        if not (self.prune_growth == 0 or self.prune_growth > 1):
            raise InvalidInputError(f"prune_growth must be 0 (never prune) or greater than 1, "
                                    f"got {self.prune_growth}")


@dataclass(frozen=True)
class Event:
    """One row of events.csv. ``kind`` is one of falsified, empty, reset, relax, window,
    retighten, keep, data_reset, selection_failed. ``violation`` is the amount (row units) by
    which the falsifying datum was exceeded and ``tag`` the row's tag (e.g. the joint)."""

    t: float
    kind: str
    n_constraints: int
    figure: float
    solver: str
    status: str
    solve_time_s: float
    n_solves: int
    level: float
    violation: float
    tag: int
    theta: np.ndarray

    def as_row(self) -> list:
        return [self.t, self.kind, self.n_constraints, self.figure, self.solver, self.status,
                self.solve_time_s, self.n_solves, self.level, self.violation, self.tag,
                *self.theta.tolist()]


class Supervisor:
    """Holds the unfalsified set, the controller in the loop and the one waiting to enter it."""

    def __init__(self, unfalsified_set: HalfspaceSet, theta0, config: SupervisorConfig):
        if config.empty_policy in LEVEL_POLICIES and not _has_level(unfalsified_set):
            supported = tuple(p for p in EMPTY_POLICIES if p not in LEVEL_POLICIES)
            raise InvalidInputError(
                f"empty_policy {config.empty_policy!r} relaxes the specification level, which a "
                f"{type(unfalsified_set).__name__} does not have; choose one of {supported}")
        kind = getattr(config.rule, "set_kind", None)  # rules of one's own are trusted
        if kind is not None and not isinstance(unfalsified_set, SET_KINDS[kind]):
            raise InvalidInputError(
                f"the {config.rule.name!r} rule selects from a {SET_KINDS[kind].__name__}, not "
                f"a {type(unfalsified_set).__name__}")
        self.set = unfalsified_set
        self.config = config
        self._active = theta_vector(theta0, unfalsified_set.n).copy()
        if unfalsified_set.box_violation(self._active) > 0:
            # the per-sample check covers the data rows only: a θ₀ outside Θ₀ would never be
            # falsified while the data admit it
            raise InvalidInputError(
                f"theta0 {self._active.tolist()} lies outside the prior box Θ₀ "
                f"[{unfalsified_set.lower.tolist()}, {unfalsified_set.upper.tolist()}]")
        self._pending: np.ndarray | None = None
        self._pending_at = np.inf
        self._hint: np.ndarray | None = None
        self._suspended = False
        self._last_sample = None
        self._relaxed_at: float | None = None
        self._retry_at = 0  # after a failed selection: the row count of the next attempt
        self._prune_at = 0  # the row count at which the next selection prunes first
        if config.prune_growth and not isinstance(unfalsified_set, QuadraticSet):
            raise InvalidInputError(
                "prune_growth applies to a QuadraticSet (its cheap box prune); a "
                f"{type(unfalsified_set).__name__} is pruned by calling its prune() directly")
        # (amount, tag) of the datum that falsified the candidate while no selection has
        # replaced it yet; None when the candidate is not known to be falsified
        self._unreplaced: tuple[float, int] | None = None
        self.events: list[Event] = []

    @property
    def candidate(self) -> np.ndarray:
        """The most recently selected θ (in the loop, or waiting for the computation delay)."""
        return self._active if self._pending is None else self._pending

    def active_theta(self, t: float) -> np.ndarray:
        """The θ acting at time t (a pending selection enters once its delay has elapsed)."""
        if self._pending is not None and t >= self._pending_at - 1e-12:
            self._active, self._pending = self._pending, None
        return self._active

    def observe_slabs(self, t: float, A, b, width, tag=None) -> bool:
        """Stream one sample's slabs |Aθ − b| ≤ width; returns True when it falsified.

        The per-sample path: the set's lean append (``add_slabs_lean``: the rows and refusals
        of ``add_slabs`` with checks sized to the few new numbers) and the candidate checked
        against the new rows only."""
        self._require("add_slabs_lean")
        start = self._retighten(t)
        add = self.set.add_slabs_lean
        add(A, b, width, t, tag=tag)
        self._last_sample = (add, (A, b, width), tag)
        return self._check(t, start)

    def observe_halfspaces(self, t: float, G, h, tag=None) -> bool:
        """Stream one sample's half-spaces Gθ ≤ h (``add_halfspaces_lean``, as above)."""
        self._require("add_halfspaces_lean")
        start = self._retighten(t)
        add = self.set.add_halfspaces_lean
        add(G, h, t, tag=tag)
        self._last_sample = (add, (G, h), tag)
        return self._check(t, start)

    def observe_quadratic(self, t: float, A, B, C, tag=None) -> bool:
        """Stream one sample's quadratic constraints θᵀAθ − 2θᵀB + C ≤ 0 (a QuadraticSet)."""
        self._require("add_quadratic_lean")
        start = self.set.n_constraints
        add = self.set.add_quadratic_lean  # add_quadratic's rows and refusals, cheaper checks
        add(A, B, C, t, tag=tag)
        self._last_sample = (add, (A, B, C), tag)
        return self._check(t, start)

    def reset_data(self, t: float) -> None:
        """Scheduled data reset: Θ = Θ₀, nominal level; the controller in the loop stays."""
        self.set.reset()
        self._hint = None
        self._prune_at = 0
        self._suspended = False
        self._relaxed_at = None
        self._retry_at = 0
        self._unreplaced = None  # the rows that falsified it are gone
        self._log(t, "data_reset", figure=float("nan"), theta=self.candidate)

    # ------------------------------------------------------------------ internals
    def _require(self, method: str) -> None:
        if not hasattr(self.set, method):
            raise InvalidInputError(f"a {type(self.set).__name__} has no {method}; stream the "
                                    "constraints this set represents")

    def _retighten(self, t: float) -> int:
        """First row the next check must cover: the new rows, or every data row once a
        temporary relaxation (policy ``window``) has expired and the nominal level is back."""
        if self._relaxed_at is None or t - self._relaxed_at < self.config.window - 1e-12:
            return self.set.n_constraints
        self.set.forget_before(t - self.config.window)
        self.set.set_level(1.0)
        self._relaxed_at = None
        self._hint = None
        self._retry_at = 0
        self._unreplaced = None  # every remaining row is re-checked from n_prior on
        self._log(t, "retighten", figure=1.0, theta=self.candidate)
        return self.set.n_prior

    def _check(self, t: float, start: int) -> bool:
        """True when the candidate is falsified: by the new rows, or still by earlier rows
        that a failed selection could not replace it for."""
        if self._suspended:
            return False
        worst, row = self.set.worst_violation(self.candidate, start)
        if worst > self.config.falsify_tol:
            _, tag, norm = self.set.describe_row(row)
            self._unreplaced = (worst * norm, tag)
        elif self._unreplaced is None:
            return False
        if self.set.n_constraints < self._retry_at:
            return True  # falsified, but the last search found no point: wait for more rows
        self._select(t, "falsified", *self._unreplaced)
        return True

    def _select(self, t, kind, amount=float("nan"), tag=-1) -> None:
        self._maybe_prune()
        sol = self.config.rule.select(self.set, self.candidate, self._hint)
        self._retry_at = 0
        if sol.ok:
            self._accept(t, kind, sol, amount, tag)
        elif sol.status == Status.INFEASIBLE:
            self._log(t, "empty", sol=sol, violation=amount, tag=tag)
            self._unreplaced = None  # the empty-set policy decides what happens next
            self._on_empty(t)
        else:  # undecided, a solver failure: not a proof of emptiness
            self._log(t, "selection_failed", sol=sol, violation=amount, tag=tag)
            self._retry_at = int(np.ceil(self.config.retry_growth * self.set.n_constraints))

    def _maybe_prune(self) -> None:
        growth = self.config.prune_growth
        if not growth or self.set.n_constraints < self._prune_at:
            return
        if self.set.prune(method="box"):
            self._hint = None  # the kept rows moved: the hint's indices mean other rows
        self._prune_at = int(np.ceil(growth * max(self.set.n_constraints, 1)))

    def _accept(self, t, kind, sol: Solution, amount=float("nan"), tag=-1) -> None:
        self._pending = np.array(sol.theta, dtype=float)
        self._pending_at = t + self.config.delay
        self._hint = sol.working_set
        self._unreplaced = None
        self._log(t, kind, sol=sol, violation=amount, tag=tag, theta=self._pending)

    def _on_empty(self, t: float) -> None:
        policy = self.config.empty_policy
        if policy == "raise":
            raise EmptySetError(
                f"unfalsified set empty at t = {t:g} with {self.set.n_constraints} rows; "
                "choose empty_policy 'relax', 'reset' or 'keep' to continue")
        if policy == "keep":
            self._suspended = True
            self._log(t, "keep", figure=float("nan"), theta=self.candidate)
            return
        if policy == "reset":
            self.set.reset()
            self._hint = None
            self._prune_at = 0
            if self._last_sample is not None:  # the sample that emptied the set stays
                add, data, tag = self._last_sample
                add(*data, t=t, tag=tag)
            sol = self.config.rule.select(self.set, self.candidate, None)
            if sol.ok:
                self._accept(t, "reset", sol)
                return
        else:  # relax, or window: forget old data first, then relax if still needed
            level_before = self.set.level
            if policy == "window":
                self.set.forget_before(t - self.config.window)
                self.set.set_level(1.0)
                self._hint = None
                sol = self.config.rule.select(self.set, self.candidate, None)
                if sol.ok:
                    self._accept(t, "window", sol)
                    return
            least = self.set.least_level(self.config.rule.solver, previous=self.candidate)
            if least.ok:
                level = max(least.figure, self.set.level, 1.0) * (1.0 + self.config.relax_margin)
                self.set.set_level(level)
                self._hint = least.working_set
                if self.config.relax_selection == "least_level":
                    sol = least
                else:
                    sol = self.config.rule.select(self.set, self.candidate, self._hint)
                if sol.ok:
                    self._accept(t, "relax", sol)
                    if policy == "window":
                        self._relaxed_at = t
                    return
            # no certified point: a set suspended at a relaxed level, with no restoration
            # scheduled, would stay relaxed after the data that needed it are gone
            self.set.set_level(level_before)
            self._hint = None
        self._suspended = True
        self._log(t, "keep", figure=float("nan"), theta=self.candidate)

    def _log(self, t, kind, *, sol: Solution | None = None, figure=None, violation=float("nan"),
             tag=-1, theta=None) -> None:
        theta = self.candidate if theta is None else theta
        level = getattr(self.set, "level", 1.0)  # sets without relaxable rows are at level 1
        if sol is not None:
            self.events.append(Event(
                float(t), kind, self.set.n_constraints, float(sol.figure), sol.solver,
                str(sol.status), sol.total_time, sol.n_solves, level, float(violation),
                int(tag), np.array(theta, dtype=float)))
        else:
            self.events.append(Event(
                float(t), kind, self.set.n_constraints, float(figure), "", "", 0.0, 0,
                level, float(violation), int(tag), np.array(theta, dtype=float)))
