"""Projection with a margin on a QuadraticSet, the filter bank, and batched running Grams."""

from __future__ import annotations

import numpy as np
import pytest

from unfalsified_opt.errors import InvalidInputError
from unfalsified_opt.select.rules import make_rule
from unfalsified_opt.sets.quadratic import QuadraticSet
from unfalsified_opt.signals import DiscreteFilter, FilterBank, RunningGram


def _disc(centre, radius):
    S = QuadraticSet.box([-10.0, -10.0], [10.0, 10.0])
    c = np.asarray(centre, float)
    S.add_quadratic(np.eye(2), c, c @ c - radius**2)  # |θ − c|² ≤ R²
    return S


def test_projection_with_margin_lands_strictly_inside_by_that_margin():
    S = _disc([1.0, 0.0], 2.0)
    plain = S.project([5.0, 0.0])
    assert plain.certified and plain.theta == pytest.approx([3.0, 0.0], abs=1e-6)
    m = 1e-2
    deep = S.project([5.0, 0.0], margin=m)
    assert deep.certified and S.contains(deep.theta)
    x = deep.theta / S.scale  # rows are normalised in the scaled coordinates θ/d
    assert S.values(deep.theta)[0] <= -m * (1.0 + x @ x) + 1e-9  # the tightened row holds
    assert deep.theta[0] < 3.0 - 1e-3  # strictly inside, nearer the centre than the boundary
    assert abs(deep.theta[1]) < 1e-6  # still on the line to the centre (convex row)


def test_margin_too_large_falls_back_to_the_plain_projection_and_bad_margins_raise():
    S = _disc([1.0, 0.0], 0.1)
    sol = S.project([5.0, 0.0], margin=0.9)  # no point is that deep in a tiny disc
    assert sol.certified and S.contains(sol.theta)
    assert "plain projection" in sol.message
    for bad in (-1e-3, float("nan"), float("inf")):
        with pytest.raises(InvalidInputError):
            S.project([5.0, 0.0], margin=bad)


def test_quadratic_projection_rule_passes_its_margin():
    S = _disc([0.0, 0.0], 1.0)
    rule = make_rule("quadratic_projection", margin=1e-3)
    sol = rule.select(S, np.array([3.0, 0.0]), None)
    assert sol.certified and np.linalg.norm(sol.theta) < 1.0 - 1e-3


def test_filter_bank_equals_its_filters_run_one_by_one():
    systems = [(np.array([1.0]), np.array([1.0])), (np.array([0.5, 0.0]), [1.0, 0.5, 0.25]),
               (np.array([2.0]), np.array([1.0, 3.0]))]
    rng = np.random.default_rng(2)
    u = rng.normal(size=(200, 2))
    bank = FilterBank(systems, 0.1, channels=2)
    singles = [DiscreteFilter(s, 0.1, channels=2) for s in systems]
    for k in range(200):
        out = bank.step(u[k])
        for i, f in enumerate(singles):
            np.testing.assert_allclose(out[i], f.step(u[k]), rtol=1e-12, atol=1e-14)
    with pytest.raises(InvalidInputError):
        FilterBank([], 0.1)


def test_batched_running_gram_is_independent_grams():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(50, 3, 4))
    batched = RunningGram(4, 0.2, batch=3)
    singles = [RunningGram(4, 0.2) for _ in range(3)]
    for k in range(50):
        batched.add(v[k])
        for i in range(3):
            singles[i].add(v[k, i])
    for i in range(3):
        np.testing.assert_allclose(batched.value[i], singles[i].value, rtol=1e-12)
