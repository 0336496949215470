"""QuadraticSet invariants as Hypothesis properties.

Hypothesis draws the structure (how many discs, ellipses and holes, their scale, the units of
θ, where the box lies) and a seed; the numbers come from ``numpy.random.default_rng(seed)``.
The hard cases are drawn, not ``assume``d away: rows scaled by 10**U(−150, 150), boxes up to
1e10 from the origin and 1e-6 wide (relative), one-point sets (a ball touching a half-space or
another ball, exact in binary) and empty sets. Every returned point is checked by the
independent oracle (``unfalsified_opt.testing.oracle.RawQuadratic``) against the (A, B, C) the
test generated, in exact rational arithmetic, with ρ recomputed from the raw row in the set's
coordinates x = (θ − o)/d; an "infeasible" answer must survive the oracle's search for an exact
point.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from unfalsified_opt import InvalidInputError, QuadraticSet, SolverBackendError, Status
from unfalsified_opt.testing import fuzz
from unfalsified_opt.testing.oracle import RawQuadratic

TOL = 1e-8
COMMON = dict(deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def quadratic_sets(draw, max_rows=6, far=None):
    """A box and rows θᵀAθ − 2θᵀB + C ≤ 0: ellipses near a hidden point, optional holes; or a
    one-point set; or an empty one."""
    n = draw(st.integers(1, 3))
    shape = draw(st.sampled_from(["ellipses", "ellipses", "ellipses", "point", "empty"]))
    n_convex = draw(st.integers(1, max_rows))
    n_holes = draw(st.integers(0, 2))
    units = draw(st.sampled_from([1.0, 1e-3, 1e3]))
    mixed = draw(st.booleans())  # coordinates of very different size
    if far is None:  # a box far from the origin, narrow
        far = draw(st.sampled_from([False, False, True]))
    exponent = draw(st.sampled_from([0.0, 0.0, 150.0]))  # each row × 10**U(−e, e)
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    unit = np.full(n, units)
    if mixed:
        unit[0] *= 1e-4
    offset = rng.choice([-1.0, 1.0], n) * 10 ** rng.uniform(3, 10, n) if far else np.zeros(n)
    if far:  # the box is 10·unit wide; keep it between 1e-6 and 1e-1 of its distance
        unit = np.abs(offset) * 10 ** rng.uniform(-6, -1, n) / 10
    rows = []
    if shape == "point":
        # the unit ball (in units) with θ₁ ≥ 1, or touching a second ball at e₁: exact in binary
        s = 2.0 ** int(rng.integers(-10, 11))
        e1 = np.eye(n)[0]
        rows.append((np.eye(n), np.zeros(n), -s * s))
        rows.append((np.zeros((n, n)), 0.5 * e1, s) if rng.random() < 0.5
                    else (np.eye(n), 2 * s * e1, 3 * s * s))
        centre, lower, upper = s * e1, np.full(n, -2 * s), np.full(n, 3 * s)
    else:
        centre = offset + rng.uniform(-1, 1, n) * unit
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
        if shape == "empty":  # a ball disjoint from the first row's ball... or from the box
            A = np.diag(1 / unit**2)
            c = centre + 12 * unit
            rows.append((A, A @ c, float(c @ A @ c) - 1.0))
        lower, upper = centre - 5 * unit, centre + 5 * unit
    scale = 10 ** rng.uniform(-exponent, exponent, len(rows))
    rows = [(A * f, np.asarray(B) * f, C * f) for (A, B, C), f in zip(rows, scale, strict=True)]
    return lower, upper, rows, rng


def build(lower, upper, rows):
    S = QuadraticSet.box(lower, upper)
    for k, (A, B, C) in enumerate(rows):
        S.add_quadratic(A, B, C, t=float(k))
    return S


def check_answer(result, oracle: RawQuadratic):
    if result.status == Status.INFEASIBLE:
        assert result.theta is None
        assert oracle.exact_point(np.random.default_rng(1)) is None, \
            "infeasible, but the oracle found an exact point"
    if result.certified:
        assert result.status.has_solution
        bad, why = oracle.worst_excess(result.theta, TOL)
        assert not bad, (why, result.theta.tolist(), result.figure_name, result.max_violation)
    else:
        assert not result.ok


def probes(lower, upper, rng, extra=(), k=300):
    span = upper - lower
    pts = rng.uniform(lower - 0.1 * span, upper + 0.1 * span, size=(k, lower.shape[0]))
    return np.vstack([pts] + [np.reshape(p, (1, -1)) for p in extra if p is not None])


def certified_points_satisfy_every_exact_constraint(drawn):
    lower, upper, rows, rng = drawn
    S, oracle = build(lower, upper, rows), RawQuadratic(lower, upper, rows)
    previous = rng.uniform(lower, upper)
    deep = S.deepest_point(previous=previous, tol=TOL)
    event(f"deepest: {deep.status}")
    for result in (deep, S.project(rng.uniform(lower, upper), tol=TOL),
                   S.deepest_point(tol=TOL)):
        check_answer(result, oracle)
    try:
        empty = S.is_empty(tol=TOL)
    except SolverBackendError:
        empty = None
    if empty:
        assert oracle.exact_point(np.random.default_rng(2)) is None


@settings(max_examples=40, **COMMON)
@given(quadratic_sets(far=False))
def test_certified_points_satisfy_every_exact_constraint(drawn):
    certified_points_satisfy_every_exact_constraint(drawn)


@settings(max_examples=25, **COMMON)
@given(quadratic_sets(far=True))
def test_certified_points_satisfy_every_exact_constraint_far_from_the_origin(drawn):
    """Shifting a row to centred coordinates must keep its constant oᵀAo − 2oᵀB + C exact
    enough: in floats it lost eps·|C|, and project() certified a θ 1.3e-5·ρ outside its row
    (box ±34 around (−5.7e5, 3.6e5, 1.1e5), one ellipsoid; issue 9 item 5)."""
    certified_points_satisfy_every_exact_constraint(drawn)


@settings(max_examples=40, **COMMON)
@given(quadratic_sets())
def test_contains_agrees_with_the_raw_rows(drawn):
    """contains(θ, tol) up to the documented rounding bound: the oracle's exact "in"/"out"
    verdicts on the rows as given (in the set's centred coordinates) must be obeyed."""
    lower, upper, rows, rng = drawn
    S, oracle = build(lower, upper, rows), RawQuadratic(lower, upper, rows)
    for p in probes(lower, upper, rng, k=100):
        for tol in (0.0, TOL):
            verdict = oracle.membership(p, tol)
            if verdict != "near":
                assert S.contains(p, tol) == (verdict == "in"), (p, tol, verdict)


@settings(max_examples=40, **COMMON)
@given(quadratic_sets(), st.integers(1, 4))
def test_adding_rows_never_enlarges_the_set(drawn, extra):
    lower, upper, rows, rng = drawn
    S = build(lower, upper, rows[:extra])
    samples = probes(lower, upper, rng)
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
        assert deep_after.status != Status.OPTIMAL or not deep_after.ok or \
            deep_after.figure <= deep_before.figure * (1 + 1e-6) + 1e-12


@settings(max_examples=8, **COMMON)
@given(quadratic_sets(max_rows=4), st.sampled_from([None, 0.5, 1.5, 3.0]))
def test_prune_never_changes_membership(drawn, forget):
    """prune() alone and prune() then forget_before(t): the same answers as never pruning."""
    lower, upper, rows, rng = drawn
    S, original = build(lower, upper, rows), build(lower, upper, rows)
    # far-away rows stamped late, certainly redundant, so that pruning has work to do
    width = upper - lower
    for k in range(3):
        j = k % S.n
        for T in (S, original):
            T.add_halfspaces(np.eye(S.n)[j][None], [upper[j] + 10 * width[j]], t=float(k))
    deep = original.deepest_point()
    samples = probes(lower, upper, rng, k=400)
    if deep.ok:
        samples = np.vstack([samples, deep.theta + rng.normal(size=(100, S.n)) * width * 1e-3])
    S.prune()
    if forget is not None:
        S.forget_before(forget)
        original.forget_before(forget)
    for p in samples:
        for tol in (0.0, TOL):
            assert S.contains(p, tol) == original.contains(p, tol), (p, tol, forget)


@settings(max_examples=15, **COMMON)
@given(quadratic_sets(max_rows=3))
def test_save_load_round_trip_and_corrupt_files(drawn):
    lower, upper, rows, rng = drawn
    S = build(lower, upper, rows)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "set.npz"
        S.save(path)
        loaded = QuadraticSet.load(path)
        for p in probes(lower, upper, rng, k=100):
            assert loaded.contains(p) == S.contains(p)
            assert loaded.values(p).tobytes() == S.values(p).tobytes()
        accepted = []
        for name, content in fuzz.corruptions(path):
            bad = Path(tmp) / "bad.npz"
            bad.write_bytes(content)
            try:
                QuadraticSet.load(bad)
            except InvalidInputError:
                continue
            accepted.append(name)
    assert not accepted, f"accepted corrupt files: {accepted}"
