"""Robot-arm model (SPEC §3.1 with errata), the inertia prior, and the scenario's outcome."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from unfalsified_opt.config import apply_overrides, load_config
from unfalsified_opt.plants.two_link_arm import (
    ArmParameters,
    coriolis,
    forward_dynamics,
    inertia,
    inertia_positive_definite,
    regressor,
    slotine_li_regressor,
)
from unfalsified_opt.scenarios.robot_arm import (
    SELECTION_KINDS,
    ArmCase,
    case_metrics,
    inertia_prior_rows,
    simulate_case,
)
from unfalsified_opt.sets.halfspace import DEFAULT_TOL


def test_physical_parameters_give_the_specified_theta():
    light = ArmParameters().theta()
    heavy = ArmParameters(me=20.0, Ie=2.5).theta()
    assert light == pytest.approx([3.34, 0.97, 1.0392, 0.6], abs=1e-4)
    assert heavy == pytest.approx([30.07, 9.7, 10.3923, 6.0], abs=1e-4)


def test_regressors_reproduce_the_dynamics():
    rng = np.random.default_rng(7)
    theta = ArmParameters().theta()
    for _ in range(20):
        q, qd, a, v = rng.normal(size=(4, 2))
        H, C = inertia(theta, q), coriolis(theta, q, qd)
        np.testing.assert_allclose(regressor(q, qd, a) @ theta, H @ a + C @ qd, atol=1e-12)
        np.testing.assert_allclose(slotine_li_regressor(q, qd, v, a) @ theta, H @ a + C @ v,
                                   atol=1e-12)
        torque = rng.normal(size=2)
        qdd = np.array(forward_dynamics(theta, q, qd, torque))
        np.testing.assert_allclose(H @ qdd + C @ qd, torque, atol=1e-12)


def test_coriolis_matrix_makes_hdot_minus_2c_skew():
    """The passivity property Slotine–Li relies on: Ḣ − 2C is skew-symmetric."""
    rng = np.random.default_rng(3)
    theta = ArmParameters().theta()
    for _ in range(10):
        q, qd = rng.normal(size=(2, 2))
        eps = 1e-6
        Hdot = (inertia(theta, q + eps * qd) - inertia(theta, q - eps * qd)) / (2 * eps)
        N = Hdot - 2 * coriolis(theta, q, qd)
        np.testing.assert_allclose(N, -N.T, atol=1e-6)


def test_true_parameters_satisfy_the_inertia_prior():
    G, h = inertia_prior_rows()
    for theta in (ArmParameters().theta(), ArmParameters(me=20.0, Ie=2.5).theta()):
        assert np.all(G @ theta <= h)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-50, 50), min_size=4, max_size=4))
def test_inertia_prior_is_an_inner_approximation_of_positive_definiteness(values):
    theta = np.array(values)
    G, h = inertia_prior_rows()
    if np.all(G @ theta <= h):
        assert inertia_positive_definite(theta)
        for q2 in np.linspace(0, 2 * math.pi, 13):
            assert np.all(np.linalg.eigvalsh(inertia(theta, [0.0, q2])) > 0)


def short_config(duration=0.6):
    return apply_overrides(load_config("robot-arm"), [f"simulation.duration={duration}"])


@pytest.fixture(scope="module")
def ideal_runs():
    config = short_config(1.0)  # one light and one heavy interval
    return config, {c: simulate_case(config, ArmCase(c, math.inf))
                    for c in ("unfalsified", "slotine_li")}


def test_unfalsified_tracks_more_precisely_than_slotine_li_with_no_more_torque(ideal_runs):
    config, runs = ideal_runs
    uf, sl = (case_metrics(runs[c], config) for c in ("unfalsified", "slotine_li"))
    assert uf["bounded"] and sl["bounded"]
    assert all(a < b for a, b in zip(uf["rms_error_rad"], sl["rms_error_rad"], strict=True))
    assert all(a <= b for a, b in zip(uf["rms_torque_nm"], sl["rms_torque_nm"], strict=True))


def test_unfalsified_estimate_is_a_crisp_square_wave(ideal_runs):
    _, runs = ideal_runs
    r = runs["unfalsified"]
    rel = np.abs(r.theta_hat - r.theta_true) / np.abs(r.theta_true)
    # within 5 % of the light payload by the end of the first interval, of the heavy one
    # within 50 ms of the switch at 0.5 s
    assert np.max(rel[450:500]) < 0.05
    assert np.max(rel[550:600]) < 0.05
    events = [e for e in r.events if e.kind == "falsified"]
    assert 1 <= sum(e.t < 0.5 for e in events) <= 60


def test_every_selected_controller_satisfied_the_data_it_was_chosen_from(ideal_runs):
    _, runs = ideal_runs
    for event in runs["unfalsified"].events:
        if event.kind == "falsified":
            assert event.status == "optimal" and event.figure > 0


def test_slotine_li_diverges_with_the_5_hz_actuator_and_unfalsified_does_not():
    config = short_config(0.6)
    sl = simulate_case(config, ArmCase("slotine_li", 5.0))
    uf = simulate_case(config, ArmCase("unfalsified", 5.0))
    assert sl.diverged_at is not None and sl.diverged_at < 0.6
    assert uf.diverged_at is None
    assert case_metrics(uf, config)["rms_error_rad"][0] < 0.2


def test_literal_algorithm_loses_tracking_with_actuator_lag():
    """The monograph's algorithm as printed (no prior, plain Chebyshev, relax on emptiness):
    with the 20 Hz actuator the first datum empties the set, the relaxed level is so high
    that θ̂ ≈ 0 survives, and the arm is left uncontrolled (docs/robot-arm.md)."""
    config = apply_overrides(short_config(1.0), [
        "unfalsified.prior=none", "unfalsified.selection=chebyshev",
        "unfalsified.empty_policy=relax", "unfalsified.relax_margin=0.1"])
    literal = case_metrics(simulate_case(config, ArmCase("unfalsified", 20.0)), config)
    default = short_config(1.0)
    remedied = case_metrics(simulate_case(default, ArmCase("unfalsified", 20.0)), default)
    assert not literal["bounded"] or max(literal["rms_error_rad"]) > 0.3
    assert remedied["bounded"] and max(remedied["rms_error_rad"]) < 0.15


def exact_worst_violation(S, theta) -> Fraction:
    """max over the stored rows and the box of the violation at θ, in exact rational
    arithmetic on the stored floats (ĝᵀθ − (ĉ + level·ŵ), lower − θ, θ − upper): it shares
    no floating-point evaluation with the set."""
    rows = S.rows()
    x = [Fraction(float(v)) for v in theta]
    level = Fraction(float(S.level))
    worst = max(max(Fraction(float(lo)) - xi, xi - Fraction(float(hi)))
                for xi, lo, hi in zip(x, S.lower, S.upper, strict=True))
    for g, c, w in zip(rows.G.tolist(), rows.c.tolist(), rows.w.tolist(), strict=True):
        value = sum(Fraction(gj) * xj for gj, xj in zip(g, x, strict=True))
        worst = max(worst, value - Fraction(c) - level * Fraction(w))
    return worst


class ExactlyCheckedRule:
    """Wraps the scenario's rule: after every selection that hands out a point, θ is checked
    against every row the set stores at that moment, at its current level, and the box."""

    def __init__(self, rule):
        self.inner, self.name, self.solver = rule, rule.name, rule.solver
        self.checked = []  # (rows, θ, exact worst violation, θ-units allowance)

    def select(self, S, previous, hint):
        sol = self.inner.select(S, previous, hint)
        if sol.ok:
            allowance = DEFAULT_TOL * 0.5 * float(np.max(S.upper - S.lower))
            self.checked.append((S.n_constraints, np.array(sol.theta, dtype=float),
                                 exact_worst_violation(S, sol.theta), allowance))
        return sol


@pytest.mark.parametrize("bandwidth", [math.inf, 20.0])
def test_every_selected_theta_satisfies_every_stored_row_exactly(bandwidth):
    """Not only the reported status: at every event the θ handed to the loop is checked
    against the set's rows by exact rational arithmetic (the 20 Hz run also selects at
    relaxed levels after empty sets)."""
    config = short_config(0.3)
    wrapped = []
    result = simulate_case(config, ArmCase("unfalsified", bandwidth),
                           wrap_rule=lambda rule: wrapped.append(ExactlyCheckedRule(rule))
                           or wrapped[-1])
    (rule,) = wrapped
    selections = [e for e in result.events if e.kind in SELECTION_KINDS]
    assert len(selections) >= 3 and len(rule.checked) == len(selections)
    for event, (rows, theta, worst, allowance) in zip(selections, rule.checked, strict=True):
        assert event.n_constraints == rows and np.array_equal(event.theta, theta)
        assert worst <= Fraction(allowance), (event.t, event.kind, float(worst))
    if bandwidth == 20.0:
        assert any(e.kind == "relax" for e in selections)


def test_the_exact_oracle_sees_a_violation_a_rounding_error_wide():
    from unfalsified_opt import HalfspaceSet

    S = HalfspaceSet.box([-1.0, -1.0], [1.0, 1.0])
    S.add_slabs([[1.0, 2.0]], [0.1], 0.3)  # |θ₁ + 2θ₂ − 0.1| ≤ 0.3, stored normalised
    g = S.rows().G[0]
    edge = np.array([0.4, 0.0])  # on the boundary θ₁ + 2θ₂ = 0.4
    assert abs(exact_worst_violation(S, edge)) < 1e-15
    assert exact_worst_violation(S, edge + 1e-12 * g) > 0
    assert exact_worst_violation(S, [-1.0 - 1e-15, 0.5]) > 0  # inside the slab, outside the box
    S.set_level(2.0)
    assert exact_worst_violation(S, edge + 1e-12 * g) < 0
