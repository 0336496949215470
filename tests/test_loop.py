"""The falsify-and-select supervisor: per-sample checks, delay, empty-set policies, events."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from unfalsified_opt import EmptySetError, HalfspaceSet, InvalidInputError
from unfalsified_opt.loop import EVENT_FIELDS, Supervisor, SupervisorConfig
from unfalsified_opt.select.rules import ChebyshevRule
from unfalsified_opt.solution import Solution, Status


@dataclass(frozen=True)
class CountingRule:
    """Chebyshev selection that records how often it was asked (solver calls happen only here)."""

    calls: list = field(default_factory=list)
    solver: str | None = None
    name: str = "counting"

    def select(self, S, previous, hint):
        self.calls.append(S.n_constraints)
        return ChebyshevRule().select(S, previous, hint)


def line_set():
    return HalfspaceSet.box([-10.0], [10.0])


def test_unfalsified_controller_is_kept_without_any_solver_call():
    rule = CountingRule()
    sup = Supervisor(line_set(), [0.5], SupervisorConfig(rule=rule))
    for k in range(50):
        assert not sup.observe_slabs(0.001 * k, [[1.0]], [0.0], 1.0)
    assert rule.calls == []
    assert sup.events == []
    assert sup.active_theta(1.0).tolist() == [0.5]


def test_falsification_selects_a_certified_point_after_the_delay():
    rule = CountingRule()
    sup = Supervisor(line_set(), [5.0], SupervisorConfig(rule=rule, delay=0.002))
    assert sup.observe_slabs(0.0, [[1.0]], [0.0], 1.0)  # |θ| ≤ 1 falsifies θ = 5
    assert rule.calls == [2]
    (event,) = sup.events
    assert event.kind == "falsified"
    assert event.violation == pytest.approx(4.0)  # |5 − 0| − 1, in the row's units
    assert sup.set.contains(event.theta)
    assert event.figure > 0.99  # the centre of [−1, 1]
    # the old controller stays in the loop during the computation delay
    assert sup.active_theta(0.001).tolist() == [5.0]
    assert sup.active_theta(0.002).tolist() == pytest.approx(event.theta.tolist())


def test_pending_controller_is_checked_against_data_arriving_during_the_delay():
    rule = CountingRule()
    sup = Supervisor(line_set(), [5.0], SupervisorConfig(rule=rule, delay=1.0))
    sup.observe_slabs(0.0, [[1.0]], [0.0], 1.0)
    first = sup.candidate.copy()
    sup.observe_slabs(0.1, [[1.0]], [0.9], 0.05)  # only [0.85, 0.95] survives
    assert len(rule.calls) == 2
    assert sup.set.contains(sup.candidate)
    assert not np.allclose(sup.candidate, first)


@dataclass(frozen=True)
class NoPointRule(CountingRule):
    """A search that finds no point and proves nothing (a nonconvex set searched locally)."""

    name: str = "no_point"

    def select(self, S, previous, hint):
        self.calls.append(S.n_constraints)
        return Solution(Status.OPTIMAL_INACCURATE, None, float("nan"), "radius", "test",
                        message="no point found; emptiness not proven")


@pytest.mark.parametrize("growth, expected",
                         [(2.0, [2, 4, 8, 16, 32]), (1.0, list(range(2, 41, 2)))])
def test_a_failed_search_is_retried_when_the_rows_have_grown(growth, expected):
    """Each falsifying sample adds 2 rows; after a failure the next search waits until the
    set holds ``retry_growth`` times as many rows (1: at every falsifying sample)."""
    rule = NoPointRule()
    sup = Supervisor(line_set(), [5.0], SupervisorConfig(rule=rule, retry_growth=growth))
    for k in range(20):
        assert sup.observe_slabs(0.01 * k, [[1.0]], [0.0], 1.0)  # θ = 5 stays falsified
    assert rule.calls == [m for m in expected if m <= 40]
    assert [e.kind for e in sup.events] == ["selection_failed"] * len(rule.calls)
    assert sup.active_theta(1.0).tolist() == [5.0]  # no point: the controller stays
    sup.reset_data(1.0)
    sup.observe_slabs(1.0, [[1.0]], [0.0], 1.0)
    assert rule.calls[-1] == 2  # a data reset ends the wait


def test_retry_growth_is_validated():
    for bad in (0.5, float("nan"), float("inf")):
        with pytest.raises(InvalidInputError, match="retry_growth"):
            SupervisorConfig(retry_growth=bad)


def inconsistent(policy, **kwargs):
    sup = Supervisor(line_set(), [0.0], SupervisorConfig(empty_policy=policy, **kwargs))
    sup.observe_slabs(0.0, [[1.0]], [0.0], 1.0)  # θ = 0 is fine
    sup.observe_slabs(1.0, [[1.0]], [4.0], 1.0)  # |θ − 4| ≤ 1 and |θ| ≤ 1: empty
    return sup


def test_empty_policy_raise():
    with pytest.raises(EmptySetError, match="empty"):
        inconsistent("raise")


def test_empty_policy_relax_goes_to_the_least_level_with_margin():
    sup = inconsistent("relax", relax_margin=0.5)
    kinds = [e.kind for e in sup.events]
    assert kinds == ["empty", "relax"]
    # least level of |θ| ≤ γ, |θ − 4| ≤ γ is γ* = 2; the set is relaxed to 1.5 γ* = 3
    assert sup.set.level == pytest.approx(3.0, rel=1e-6)
    assert sup.set.contains(sup.candidate)
    assert 1.0 - 1e-6 <= sup.candidate[0] <= 3.0 + 1e-6


def test_empty_policy_reset_keeps_only_the_latest_sample():
    sup = inconsistent("reset")
    assert [e.kind for e in sup.events] == ["empty", "reset"]
    assert sup.set.n_constraints == 2
    assert 3.0 <= sup.candidate[0] <= 5.0


def test_empty_policy_window_forgets_old_data_then_restores_the_level():
    sup = inconsistent("window", window=0.5)
    assert [e.kind for e in sup.events] == ["empty", "window"]
    assert sup.set.level == 1.0
    assert 3.0 <= sup.candidate[0] <= 5.0


def test_window_policy_relaxation_is_temporary():
    sup = Supervisor(line_set(), [0.0], SupervisorConfig(empty_policy="window", window=0.5,
                                                        relax_margin=0.0))
    sup.observe_slabs(0.0, [[1.0], [1.0]], [0.0, 4.0], 1.0)  # one inconsistent sample
    assert [e.kind for e in sup.events] == ["empty", "relax"]
    assert sup.set.level == pytest.approx(2.0, rel=1e-6)
    sup.observe_slabs(0.6, [[1.0]], [2.0], 0.5)  # the relaxation has expired
    kinds = [e.kind for e in sup.events]
    assert "retighten" in kinds
    assert sup.set.level == 1.0
    assert sup.set.n_constraints == 2  # the sample at t = 0 is forgotten
    assert sup.set.contains(sup.candidate)


def test_empty_policy_keep_suspends_falsification_until_the_next_reset():
    rule = CountingRule()
    sup = Supervisor(line_set(), [0.0], SupervisorConfig(rule=rule, empty_policy="keep"))
    sup.observe_slabs(0.0, [[1.0]], [0.0], 1.0)
    sup.observe_slabs(1.0, [[1.0]], [4.0], 1.0)
    assert [e.kind for e in sup.events] == ["empty", "keep"]
    calls = len(rule.calls)
    sup.observe_slabs(2.0, [[1.0]], [-7.0], 0.1)
    assert len(rule.calls) == calls
    sup.reset_data(3.0)
    assert sup.observe_slabs(3.0, [[1.0]], [8.0], 0.5)
    assert len(rule.calls) == calls + 1


def test_event_rows_match_the_documented_columns():
    sup = inconsistent("relax")
    for event in sup.events:
        row = event.as_row()
        assert len(row) == len(EVENT_FIELDS) + 1
        assert row[0] == event.t and row[1] == event.kind


@pytest.mark.parametrize("kwargs", [dict(empty_policy="maybe"), dict(delay=-1.0),
                                    dict(relax_margin=float("nan")), dict(window=0.0),
                                    dict(relax_selection="best")])
def test_bad_configuration_is_rejected(kwargs):
    with pytest.raises(InvalidInputError):
        SupervisorConfig(**kwargs)


def test_theta0_of_the_wrong_length_is_rejected():
    with pytest.raises(InvalidInputError, match="length 1"):
        Supervisor(line_set(), [0.0, 1.0], SupervisorConfig())


def test_reset_policy_keeps_the_latest_half_space_sample_too():
    sup = Supervisor(line_set(), [0.0], SupervisorConfig(empty_policy="reset"))
    sup.observe_halfspaces(0.0, [[1.0]], [1.0])  # θ ≤ 1
    sup.observe_halfspaces(1.0, [[-1.0]], [-3.0])  # θ ≥ 3: empty together
    assert [e.kind for e in sup.events] == ["empty", "reset"]
    assert sup.set.n_constraints == 1
    assert sup.candidate[0] >= 3.0
