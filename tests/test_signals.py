"""Discrete LTI filters (exact ZOH discretisation) and running Gram matrices."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from unfalsified_opt import InvalidInputError
from unfalsified_opt.signals import DiscreteFilter, RunningGram, discretize


def test_first_order_step_response_is_exact_at_the_samples():
    dt, tau = 0.01, 0.5
    f = DiscreteFilter(([1.0], [tau, 1.0]), dt)
    out = np.array([f.step(1.0)[0] for _ in range(300)])
    k = np.arange(300)
    np.testing.assert_allclose(out, 1.0 - np.exp(-k * dt / tau), atol=1e-12)


def test_channels_are_independent_and_linear():
    f = DiscreteFilter(([1.0, 0.3], [1.0, 0.7, 0.2]), 0.05, channels=2)
    g = DiscreteFilter(([1.0, 0.3], [1.0, 0.7, 0.2]), 0.05)
    rng = np.random.default_rng(4)
    u = rng.normal(size=(200, 2))
    both = np.array([f.step(row) for row in u])
    alone = np.array([g.step(row[0])[0] for row in u])
    np.testing.assert_allclose(both[:, 0], alone, atol=1e-12)


def test_accepts_scipy_systems_and_state_space_matrices():
    sys = scipy.signal.lti([2.0], [1.0, 3.0])
    A, B, C, D = scipy.signal.tf2ss([2.0], [1.0, 3.0])
    for system in (sys, (A, B, C, D), ([2.0], [1.0, 3.0])):
        Ad, Bd, Cd, Dd = discretize(system, 0.1)
        np.testing.assert_allclose(Ad, [[np.exp(-0.3)]], atol=1e-12)
        np.testing.assert_allclose((Cd @ Bd)[0, 0], 2.0 / 3.0 * (1 - np.exp(-0.3)), atol=1e-12)


def test_static_gain_and_bad_systems():
    gain = DiscreteFilter(([0.25], [1.0]), 0.1)
    assert gain.step(8.0)[0] == pytest.approx(2.0)
    with pytest.raises(InvalidInputError, match="improper"):
        DiscreteFilter(([1.0, 0.0, 0.0], [1.0, 1.0]), 0.1)
    with pytest.raises(InvalidInputError, match="dt must be positive"):
        DiscreteFilter(([1.0], [1.0, 1.0]), 0.0)
    with pytest.raises(InvalidInputError, match="cannot make a filter"):
        DiscreteFilter("1/(s+1)", 0.1)


def test_running_gram_is_the_rectangle_rule_integral():
    rng = np.random.default_rng(1)
    v = rng.normal(size=(50, 3))
    gram = RunningGram(3, 0.2)
    for row in v:
        gram.add(row)
    np.testing.assert_allclose(gram.value, 0.2 * v.T @ v, atol=1e-12)
