"""QuadraticSet invariants as Hypothesis properties.

Hypothesis draws the structure (how many discs, ellipses and holes, their scale, the units of
θ) and a seed; the numbers come from ``numpy.random.default_rng(seed)``. Every check of a
returned point is done against the (A, B, C) the test generated, not through the set.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from unfalsified_opt import QuadraticSet, Status

COMMON = dict(deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def quadratic_sets(draw, max_rows=6):
    """A box and rows θᵀAθ − 2θᵀB + C ≤ 0: ellipses near a hidden point, optional holes."""
    n = draw(st.integers(1, 3))
    n_convex = draw(st.integers(1, max_rows))
    n_holes = draw(st.integers(0, 2))
    units = draw(st.sampled_from([1.0, 1e-3, 1e3]))
    mixed = draw(st.booleans())  # coordinates of very different size
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    unit = np.full(n, units)
    if mixed:
        unit[0] *= 1e-4
    centre = rng.uniform(-1, 1, n) * unit
    rows = []
    for _ in range(n_convex):
        L = rng.normal(size=(n, n))
        A = (L @ L.T + 0.1 * np.eye(n)) / unit[:, None] / unit[None, :]
        c = centre + rng.uniform(-0.7, 0.7, n) * unit
        radius2 = rng.uniform(0.3, 2.0)
        rows.append((A, A @ c, float(c @ A @ c) - radius2))
    for _ in range(n_holes):
        A = np.diag(1 / unit**2)
        c = centre + rng.uniform(-1, 1, n) * unit
        radius2 = rng.uniform(0.05, 0.5)
        rows.append((-A, -(A @ c), -(float(c @ A @ c) - radius2)))
    lower, upper = centre - 5 * unit, centre + 5 * unit
    return lower, upper, rows, rng


def build(lower, upper, rows):
    S = QuadraticSet.box(lower, upper)
    for k, (A, B, C) in enumerate(rows):
        S.add_quadratic(A, B, C, t=float(k))
    return S


def exact_worst(theta, lower, upper, rows, S):
    """Worst normalised violation computed from the generated data (ρ from describe_row)."""
    worst = max(np.max(lower - theta), np.max(theta - upper), -np.inf)
    worst = max(worst / float(np.min(S.scale)), -np.inf)
    for i, (A, B, C) in enumerate(rows):
        raw = theta @ A @ theta - 2 * theta @ B + C
        worst = max(worst, raw / S.describe_row(i)[2])
    return worst


@settings(max_examples=40, **COMMON)
@given(quadratic_sets())
def test_certified_points_satisfy_every_exact_constraint(drawn):
    lower, upper, rows, rng = drawn
    S = build(lower, upper, rows)
    tol = 1e-8
    previous = rng.uniform(lower, upper)
    for result in (S.deepest_point(previous=previous, tol=tol),
                   S.project(rng.uniform(lower, upper), tol=tol)):
        if result.certified:
            assert result.status.has_solution
            assert exact_worst(result.theta, lower, upper, rows, S) <= tol * (1 + 1e-6)
        else:
            assert not result.ok
    deep = S.deepest_point(previous=previous)
    if deep.status == Status.INFEASIBLE:
        # a proof of emptiness: no sampled point may lie in the set
        samples = rng.uniform(lower, upper, size=(2000, S.n))
        assert not any(S.contains(p, tol=0.0) for p in samples)


@settings(max_examples=40, **COMMON)
@given(quadratic_sets(), st.integers(1, 4))
def test_adding_rows_never_enlarges_the_set(drawn, extra):
    lower, upper, rows, rng = drawn
    S = build(lower, upper, rows[:extra])
    samples = rng.uniform(lower, upper, size=(400, S.n))
    before = np.array([S.contains(p) for p in samples])
    convex_only = all(np.linalg.eigvalsh(A)[0] >= 0 for A, _, _ in rows)
    deep_before = S.deepest_point()
    for A, B, C in rows[extra:]:
        S.add_quadratic(A, B, C)
    after = np.array([S.contains(p) for p in samples])
    assert not np.any(after & ~before)
    if convex_only and deep_before.ok:
        # the deepest slack of a convex problem is a global maximum: more rows cannot raise it
        deep_after = S.deepest_point()
        assert deep_after.status == Status.INFEASIBLE or \
            deep_after.figure <= deep_before.figure * (1 + 1e-6) + 1e-12


@settings(max_examples=8, **COMMON)
@given(quadratic_sets(max_rows=4))
def test_prune_never_changes_membership(drawn):
    lower, upper, rows, rng = drawn
    S = build(lower, upper, rows)
    # add far-away rows that are certainly redundant, so pruning has work to do
    for k in range(3):
        width = upper - lower
        S.add_halfspaces(np.eye(S.n)[k % S.n][None], [upper[k % S.n] + 10 * width[k % S.n]])
    deep = S.deepest_point()
    samples = rng.uniform(lower, upper, size=(600, S.n))
    if deep.ok:
        samples = np.vstack([samples, deep.theta + rng.normal(size=(200, S.n)) * S.scale * 1e-3])
    before = [S.contains(p) for p in samples]
    S.prune()
    assert [S.contains(p) for p in samples] == before
