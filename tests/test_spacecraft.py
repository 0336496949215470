"""Spacecraft channel model, frequency checks, and the derivation of the quadratic constraints."""

from __future__ import annotations

import numpy as np
import pytest

from unfalsified_opt.config import apply_overrides, load_config
from unfalsified_opt.plants.spacecraft import (
    ChannelModel,
    closed_loop,
    frequency_check,
    frequency_grid,
    is_stable,
)
from unfalsified_opt.scenarios.spacecraft import (
    nominal_model,
    simulate_channel,
    spec_constraints,
    true_model,
    weights,
)
from unfalsified_opt.signals import DiscreteFilter, RunningGram


def test_rigid_pd_loop_is_the_textbook_second_order_system():
    model = ChannelModel(inertia=1000.0)
    cp, cd = 4.0, 200.0
    char, t_er, t_ur = closed_loop(model, np.array([1 / cp, cd / cp]))
    np.testing.assert_allclose(char, [1000.0, cd, cp])  # J s² + C_d s + C_p
    np.testing.assert_allclose(t_er, [1000.0, cd, 0.0])  # (J s² + C_d s)/char
    np.testing.assert_allclose(t_ur, [cp * 1000.0, 0.0, 0.0])
    assert is_stable(model, np.array([1 / cp, cd / cp]))
    assert not is_stable(model, np.array([1 / cp, -cd / cp]))


def test_flexible_mode_has_its_pole_below_its_zero():
    model = ChannelModel(1000.0, 0.1, modal_fraction=0.3, damping=0.005)
    num, den = model.transfer()
    zeros = np.abs(np.roots(num))
    poles = np.sort(np.abs(np.roots(den)))[-2:]
    assert np.all(poles < zeros.min())
    assert zeros.min() == pytest.approx(poles.max() / np.sqrt(0.7), rel=1e-9)


def test_design_nominal_meets_the_spec_on_the_nominal_plant_but_not_on_the_true_one():
    config = load_config("spacecraft")
    W, theta = weights(config), np.array(config["unfalsified"]["nominal_theta"])
    nominal, true = nominal_model(config, "elevation"), true_model(config, "elevation")
    assert frequency_check(nominal, theta, W, frequency_grid(nominal))["meets"]
    on_true = frequency_check(true, theta, W, frequency_grid(true))
    assert not on_true["stable"] and not on_true["meets"]
    # and PD gains that meet the specification on the true plant exist
    good = [frequency_check(true, np.array([a, b]), W, frequency_grid(true, 400))["meets"]
            for a in np.logspace(-3, 0, 12) for b in np.logspace(0, 3, 12)]
    assert any(good)


def test_quadratic_constraints_equal_the_time_domain_norms_they_encode():
    """θᵀAθ − 2θᵀB + C must equal ‖w₁∗(r̃ − y)‖² − ‖r̃‖² (and the u-constraint likewise)
    for the fictitious reference r̃ = θᵀψ + y of any θ, computed independently."""
    config = load_config("spacecraft")
    W, dt = weights(config), 0.1
    rng = np.random.default_rng(11)
    n = 400
    u, ydot, y = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    w1, w2, gram = DiscreteFilter(W.w1(), dt, 2), DiscreteFilter(W.w2(), dt), RunningGram(6, dt)
    for k in range(n):
        xi = w1.step([u[k], ydot[k]])
        gram.add([xi[0], xi[1], u[k], ydot[k], y[k], w2.step([u[k]])[0]])
    A, B, C = spec_constraints(gram.value)
    for theta in (np.array([0.5, 10.0]), np.array([2e-3, 0.0]), np.array([40.0, 3.0])):
        r_tilde = theta[0] * u + theta[1] * ydot + y
        f1, f2 = DiscreteFilter(W.w1(), dt), DiscreteFilter(W.w2(), dt)
        e_w = np.array([f1.step(v)[0] for v in r_tilde - y])
        u_w = np.array([f2.step(v)[0] for v in u])
        norm_r = dt * np.sum(r_tilde**2)
        expected = [dt * np.sum(e_w**2) - norm_r, dt * np.sum(u_w**2) - norm_r]
        got = [theta @ A[i] @ theta - 2 * theta @ B[i] + C[i] for i in range(2)]
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * norm_r)


def test_short_run_streams_two_constraints_per_sample_without_losing_control():
    config = apply_overrides(load_config("spacecraft"), ["simulation.duration=50"])
    result = simulate_channel(config, "azimuth", rng=np.random.default_rng(0))
    assert result.diverged_at is None
    assert result.unfalsified_set.n_constraints == 2 * 500
    assert result.unfalsified_set.contains(result.theta_hat[-1])


def test_a_falsified_controller_is_replaced_by_a_certified_unfalsified_one():
    """Start from an undamped high-gain PD (θ₂ = 0): the data falsify it within seconds and the
    engine selects, from the quadratic set, a controller every constraint stored by then admits."""
    config = apply_overrides(load_config("spacecraft"), [
        "simulation.duration=7", "unfalsified.nominal_theta=[0.0001, 0.0]"])
    result = simulate_channel(config, "azimuth", rng=np.random.default_rng(0))
    selections = [e for e in result.events if e.kind == "falsified"]
    assert selections and all(e.status == "optimal" for e in selections)
    S = result.unfalsified_set
    for event in selections:
        assert np.max(S.values(event.theta)[: event.n_constraints]) <= 0.0
    assert np.max(S.values([1e-4, 0.0])) > 0.0  # the starting controller is falsified
