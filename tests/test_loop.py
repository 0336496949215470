"""The falsify-and-select supervisor: per-sample checks, delay, empty-set policies, events."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from unfalsified_opt import EmptySetError, HalfspaceSet, InvalidInputError, QuadraticSet
from unfalsified_opt.loop import EVENT_FIELDS, Supervisor, SupervisorConfig
from unfalsified_opt.select.rules import ChebyshevRule, make_rule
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


# ---------------------------------------------------------------- issue 9, item 8: loop state
@pytest.mark.parametrize("policy", ["relax", "window"])
def test_level_policies_are_refused_for_a_quadratic_set_when_the_supervisor_is_built(policy):
    """A QuadraticSet has no specification level: relax and window used to fail at the first
    empty set with an AttributeError, deep inside a run."""
    Q = QuadraticSet.box([-1.0, -1.0], [1.0, 1.0])
    with pytest.raises(InvalidInputError, match=r"QuadraticSet.*'reset', 'keep', 'raise'"):
        Supervisor(Q, [0.0, 0.0], SupervisorConfig(empty_policy=policy))


@pytest.mark.parametrize("policy", ["reset", "keep", "raise"])
def test_policies_without_a_level_are_accepted_for_a_quadratic_set(policy):
    Q = QuadraticSet.box([-1.0, -1.0], [1.0, 1.0])
    Supervisor(Q, [0.0, 0.0], SupervisorConfig(rule=make_rule("deepest"), empty_policy=policy))


@dataclass(frozen=True)
class FailsFirstRule(CountingRule):
    """Undecided for the first ``failures`` calls (no point, no proof), then Chebyshev."""

    failures: int = 1
    name: str = "fails_first"

    def select(self, S, previous, hint):
        if len(self.calls) < self.failures:
            self.calls.append(S.n_constraints)
            return Solution(Status.UNDECIDED, None, float("nan"), "radius", "test",
                            message="no point found; emptiness not proven")
        return super().select(S, previous, hint)


@pytest.mark.parametrize("growth, expected_calls", [(2.0, [2, 4]), (4.0, [2, 8])])
def test_a_falsified_controller_is_replaced_even_if_later_rows_do_not_violate_it(
        growth, expected_calls):
    """θ = 5 is falsified by |θ| ≤ 1 and the search fails; the 400 later samples
    |θ| ≤ 6 admit θ = 5. It must still be replaced, once the rows have grown by
    ``retry_growth``, and the retry reports the datum that falsified it."""
    rule = FailsFirstRule()
    sup = Supervisor(line_set(), [5.0], SupervisorConfig(rule=rule, retry_growth=growth))
    assert sup.observe_slabs(0.0, [[1.0]], [0.0], 1.0)
    for k in range(1, 401):
        sup.observe_slabs(0.001 * k, [[1.0]], [0.0], 6.0)
    assert rule.calls == expected_calls
    failed, replaced = sup.events
    assert (failed.kind, replaced.kind) == ("selection_failed", "falsified")
    assert replaced.violation == pytest.approx(4.0) and replaced.n_constraints == expected_calls[1]
    assert -1.0 <= sup.candidate[0] <= 1.0
    assert sup.set.contains(sup.candidate)
    assert not sup.observe_slabs(0.5, [[1.0]], [0.0], 6.0)  # replaced: nothing left to retry


@dataclass(frozen=True)
class AlwaysUndecidedRule(CountingRule):
    name: str = "undecided"

    def select(self, S, previous, hint):
        self.calls.append(S.n_constraints)
        return Solution(Status.UNDECIDED, None, float("nan"), "radius", "test")


def test_an_undecided_selection_is_a_failed_selection_never_an_empty_set():
    """empty_policy='raise' would raise if 'undecided' were read as empty. The falsified
    controller stays, and the search is retried as the rows double, not at every sample."""
    rule = AlwaysUndecidedRule()
    sup = Supervisor(line_set(), [5.0], SupervisorConfig(rule=rule, empty_policy="raise"))
    assert sup.observe_slabs(0.0, [[1.0]], [0.0], 1.0)
    for k in range(1, 401):
        assert sup.observe_slabs(0.001 * k, [[1.0]], [0.0], 6.0)  # still falsified
    assert rule.calls == [2, 4, 8, 16, 32, 64, 128, 256, 512]
    assert {e.kind for e in sup.events} == {"selection_failed"}
    assert all(e.status == "undecided" for e in sup.events)
    assert sup.active_theta(1.0).tolist() == [5.0]


@dataclass(frozen=True)
class EmptyAtNominalRule(CountingRule):
    """Claims the set empty at the nominal level; finds nothing (undecided) once relaxed."""

    name: str = "empty_at_nominal"

    def select(self, S, previous, hint):
        self.calls.append(S.level)
        status = Status.INFEASIBLE if S.level == 1.0 else Status.UNDECIDED
        return Solution(status, None, float("nan"), "radius", "test")


@pytest.mark.parametrize("policy", ["relax", "window"])
def test_a_failed_selection_at_the_relaxed_level_restores_the_previous_level(policy):
    """The level was raised before the selection; when the selection then failed, the set
    stayed relaxed while suspended, with nothing scheduled to restore it."""
    rule = EmptyAtNominalRule()
    sup = Supervisor(line_set(), [0.0], SupervisorConfig(rule=rule, empty_policy=policy,
                                                        window=0.5, relax_margin=0.0))
    sup.observe_slabs(0.0, [[1.0], [1.0]], [0.0, 4.0], 1.0)  # least level 2
    assert max(rule.calls) == pytest.approx(2.0, rel=1e-6)  # the relaxed selection was tried
    assert [e.kind for e in sup.events][0] == "empty"
    assert sup.events[-1].kind == "keep"
    assert sup.set.level == 1.0 and sup.events[-1].level == 1.0
    assert not sup.set.contains([1.0])  # |θ − 4| ≤ 1 holds at level 1 again


# ------------------------------------------------------------------ pruning in the loop
def _disc_stream(seed=3, samples=60):
    """Shrinking discs around a fixed point, one per sample (every earlier disc becomes
    redundant), and a nonconvex row now and then."""
    rng = np.random.default_rng(seed)
    centre = np.array([0.3, -0.2])
    for k in range(samples):
        radius = 2.0 * 0.97**k
        offset = centre + 0.05 * radius * rng.normal(size=2)
        A = np.eye(2)[None]
        yield float(k), A, (A[0] @ offset)[None], np.array([offset @ offset - radius**2])


def test_prune_growth_prunes_before_events_and_changes_no_membership_answer():
    pruned = QuadraticSet.box([-3.0, -3.0], [3.0, 3.0])
    kept = QuadraticSet.box([-3.0, -3.0], [3.0, 3.0])
    rule = make_rule("deepest")
    sup = Supervisor(pruned, [2.5, 2.5], SupervisorConfig(rule=rule, empty_policy="keep",
                                                          prune_growth=1.5))
    for t, A, B, C in _disc_stream():
        sup.observe_quadratic(t, A, B, C)
        kept.add_quadratic(A, B, C, t)
    assert kept.n_constraints == 60 + kept.n_prior
    assert pruned.n_constraints < kept.n_constraints  # rows were dropped along the way
    events = [e for e in sup.events if e.kind == "falsified"]
    assert events and all(e.n_constraints <= 60 + pruned.n_prior for e in events)
    assert any(e.n_constraints < int(e.t) + 1 + pruned.n_prior for e in events)
    points = np.random.default_rng(0).uniform(-3.0, 3.0, size=(2000, 2))
    near = pruned.deepest_point().theta + 1e-3 * np.random.default_rng(1).normal(size=(200, 2))
    for theta in np.vstack([points, near]):
        assert pruned.contains(theta) == kept.contains(theta)


@pytest.mark.parametrize("growth", [0.5, 1.0, float("nan"), -2.0])
def test_prune_growth_is_validated(growth):
    with pytest.raises(InvalidInputError, match="prune_growth"):
        SupervisorConfig(rule=make_rule("deepest"), empty_policy="keep", prune_growth=growth)


def test_prune_growth_is_refused_for_a_halfspace_set():
    with pytest.raises(InvalidInputError, match="QuadraticSet"):
        Supervisor(line_set(), [0.0], SupervisorConfig(prune_growth=2.0))
