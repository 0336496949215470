"""Malformed input found by the adversarial review after the issue-9 fixes: each case was
accepted silently, corrupted data, or raised a raw exception (TypeError, AttributeError,
ValueError from NumPy) instead of InvalidInputError, often after the set had already changed."""

from __future__ import annotations

import numpy as np
import pytest

from unfalsified_opt import HalfspaceSet, InvalidInputError, QuadraticSet
from unfalsified_opt.cli import main
from unfalsified_opt.loop import Supervisor, SupervisorConfig
from unfalsified_opt.select.rules import make_rule


def box2():
    return HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])


@pytest.mark.parametrize("field, value", [
    ("falsify_tol", float("nan")),  # switched falsification off: a θ 4.9 outside stayed
    ("falsify_tol", float("inf")),
    ("falsify_tol", "0"),
    ("delay", "1"),
    ("window", "x"),
    ("relax_margin", None),
    ("retry_growth", float("nan")),
])
def test_supervisor_options_are_checked_when_built(field, value):
    with pytest.raises(InvalidInputError, match=field):
        SupervisorConfig(**{field: value})


@pytest.mark.parametrize("rule", [None, "chebyshev"])
def test_a_rule_must_be_a_rule(rule):
    with pytest.raises(InvalidInputError, match="selection rule"):
        SupervisorConfig(rule=rule)


def test_a_rule_for_the_other_kind_of_set_is_refused_before_any_row_is_stored():
    S = box2()
    with pytest.raises(InvalidInputError, match="'deepest' rule selects from a QuadraticSet"):
        Supervisor(S, [5.0, 5.0], SupervisorConfig(rule=make_rule("deepest")))
    Q = QuadraticSet.box([-1.0, -1.0], [1.0, 1.0])
    with pytest.raises(InvalidInputError, match="selects from a HalfspaceSet"):
        Supervisor(Q, [0.0, 0.0], SupervisorConfig(rule=make_rule("chebyshev"),
                                                   empty_policy="keep"))


def test_streaming_the_wrong_kind_of_constraint_changes_nothing():
    Q = QuadraticSet.box([-1.0, -1.0], [1.0, 1.0])
    sup = Supervisor(Q, [0.0, 0.0], SupervisorConfig(rule=make_rule("deepest"),
                                                     empty_policy="keep"))
    with pytest.raises(InvalidInputError, match="no add_slabs"):
        sup.observe_slabs(0.0, [[1.0, 0.0]], [0.0], [0.1])
    S = box2()
    sup = Supervisor(S, [5.0, 5.0], SupervisorConfig())
    with pytest.raises(InvalidInputError, match="no add_quadratic"):
        sup.observe_quadratic(0.0, np.eye(2), [0.0, 0.0], -1.0)
    assert Q.n_constraints == 0 and S.n_constraints == 0


def test_a_nan_initial_controller_is_refused_before_any_row_is_stored():
    S = box2()
    with pytest.raises(InvalidInputError, match="NaN"):
        Supervisor(S, [float("nan"), 5.0], SupervisorConfig())
    assert S.n_constraints == 0


def test_an_initial_controller_outside_the_prior_box_is_refused():
    with pytest.raises(InvalidInputError, match="outside the prior box"):
        Supervisor(box2(), [1e6, 5.0], SupervisorConfig())  # never falsified while rows admit it


def test_a_quadratic_scale_larger_than_the_box_is_refused():
    with pytest.raises(InvalidInputError, match="scale must not exceed the box width"):
        QuadraticSet.box([-1.0], [1.0], scale=[1e10])  # certified θ = 50 against θ² ≤ 0.25


@pytest.mark.parametrize("tag", [2**70, [2**70], 10**400])
def test_tags_int64_cannot_hold_are_refused(tag):
    S = box2()
    with pytest.raises(InvalidInputError, match="tag"):
        S.add_halfspaces([[1.0, 0.0]], [0.5], tag=tag)  # was stored as −2⁶³
    Q = QuadraticSet.box([-1.0, -1.0], [1.0, 1.0])
    with pytest.raises(InvalidInputError, match="tag"):
        Q.add_quadratic(np.eye(2), [0.0, 0.0], -0.25, tag=tag)  # was a raw TypeError
    assert S.n_constraints == 0 and Q.n_constraints == 0


@pytest.mark.parametrize("make", [
    lambda: HalfspaceSet.box([-1.0, -1.0], [1.0, 1.0]),
    lambda: QuadraticSet.box([-1.0, -1.0], [1.0, 1.0]),
])
def test_a_uint64_tag_beyond_int64_in_a_file_is_refused(make, tmp_path):
    S = make()
    S.add_halfspaces([[1.0, 0.0]], [0.5], tag=3)
    path = tmp_path / "set.npz"
    S.save(path)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["tag"] = np.array([2**63 + 5], dtype=np.uint64)  # loaded as −2⁶³ + 5 before
    np.savez(path, **arrays)
    with pytest.raises(InvalidInputError, match="tag"):
        type(S).load(path)


@pytest.mark.parametrize("make", [
    lambda: HalfspaceSet.box([-1.0, -1.0], [1.0, 1.0]),
    lambda: QuadraticSet.box([-1.0, -1.0], [1.0, 1.0]),
])
@pytest.mark.parametrize("theta, match", [
    (np.array([0.9 + 3j, 0.0]), "real"),  # the imaginary part was dropped silently
    (["a", "b"], "numeric"),
    ([0.0, 0.0, 0.0], "length 2"),
])
def test_the_per_sample_checks_refuse_a_malformed_point(make, theta, match):
    S = make()
    S.add_halfspaces([[1.0, 0.0]], [0.5])
    for check in (S.worst_violation, S.box_violation):
        with pytest.raises(InvalidInputError, match=match):
            check(theta)


def test_the_rounding_bound_refuses_a_point_of_another_dimension():
    with pytest.raises(InvalidInputError, match="length 2"):
        box2().rounding_bound([0.0, 0.0, 1e6])


@pytest.mark.parametrize("cls", [HalfspaceSet, QuadraticSet])
@pytest.mark.parametrize("capacity", ["x", 0, -5, 2.5])
def test_capacity_must_be_a_positive_integer(cls, capacity):
    with pytest.raises(InvalidInputError, match="capacity"):
        cls.box([-1.0], [1.0], capacity=capacity)


@pytest.mark.parametrize("scenario, override", [
    ("robot-arm", "simulation.dt=1e-300"),  # a raw ValueError from np.arange
    ("robot-arm", "simulation.duration=1e300"),
    ("robot-arm", "simulation.rk4_substeps=100000000000000000000"),  # passed, then hung
    ("spacecraft", "simulation.dt=1e-300"),
])
def test_runs_too_long_to_simulate_are_a_one_line_error(scenario, override, tmp_path, capsys):
    code = main(["run", scenario, "--out", str(tmp_path / "out"), "--no-plot", "--quiet",
                 "--set", override])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err == [err[0]] and err[0].startswith("unfalsified-opt: error:")
    assert "integration steps exceeds" in err[0]
    assert not (tmp_path / "out").exists()
