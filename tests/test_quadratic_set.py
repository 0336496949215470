"""QuadraticSet: known answers, classification, bad input, persistence, pruning, mixed scales.

The deepest-point answers are hand-computable: for mirror-symmetric pairs of rows with equal
normalisation the max-min point lies on the mirror, and on it the slack is one explicit
function. Normalised values use ρ = ‖D Q D‖_F with the scale d given (see sets/quadratic.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from unfalsified_opt import InvalidInputError, QuadraticSet, Status, UnknownSolverError


def disc(centre, radius):
    """(A, B, C) of ‖θ − centre‖² ≤ radius²."""
    c = np.asarray(centre, dtype=float)
    return np.eye(c.size), c, float(c @ c - radius**2)


def outside_disc(centre, radius):
    A, B, C = disc(centre, radius)
    return -A, -B, -C


def unit_set(half=10.0):
    return QuadraticSet.box([-half, -half], [half, half], scale=[1.0, 1.0])


def rows_snapshot(S):
    r = S.rows()
    return (S.n_constraints, S.n_prior, r.Q.copy(), r.rho.copy(), r.kind.copy(), r.t.copy(),
            r.tag.copy())


def assert_same_rows(S, snapshot):
    now = rows_snapshot(S)
    assert now[:2] == snapshot[:2]
    for a, b in zip(now[2:], snapshot[2:], strict=True):
        np.testing.assert_array_equal(a, b)


# ---------------------------------------------------------------------- storage and exact queries
def test_values_are_the_normalised_homogeneous_form():
    S = unit_set()
    S.add_quadratic(*disc([1.0, 2.0], 3.0), t=0.5, tag=7)
    theta = np.array([0.3, -0.4])
    raw = float(np.sum((theta - [1.0, 2.0]) ** 2) - 9.0)
    t, tag, rho = S.describe_row(0)
    assert (t, tag) == (0.5, 7)
    # Q = [[I, −c], [−cᵀ, ‖c‖² − r²]]: ‖Q‖_F² = 2 + 2‖c‖² + (‖c‖² − r²)²
    assert rho == pytest.approx(np.sqrt(2 + 2 * 5 + (5 - 9) ** 2))
    assert S.values(theta)[0] * rho == pytest.approx(raw, rel=1e-13)
    assert S.worst_violation(theta) == (pytest.approx(raw / rho), 0)
    assert S.worst_violation(theta, start=1) == (-np.inf, -1)


def test_stacked_rows_and_returned_slices():
    S = unit_set()
    A = np.stack([np.eye(2), 2 * np.eye(2)])
    first = S.add_quadratic(A, [[0, 0], [1, 0]], [-1.0, 0.0], t=[1.0, 2.0], tag=3)
    second = S.add_halfspaces([[1.0, 0.0]], [0.5], t=3.0)
    assert (first, second) == (slice(0, 2), slice(2, 3))
    assert S.n_constraints == 3
    np.testing.assert_array_equal(S.kinds(), ["convex", "convex", "linear"])
    # θ = (1, 0): disc r=1 on its boundary; 2‖θ‖² − 2θ₁ = 0; θ₁ ≤ 0.5 violated by 0.5
    v = S.values([1.0, 0.0])
    assert v[0] == pytest.approx(0.0, abs=1e-15)
    assert v[1] == pytest.approx(0.0, abs=1e-15)
    assert v[2] * S.describe_row(2)[2] == pytest.approx(0.5)
    records = S.violations([1.0, 0.0], tol=1e-12)
    assert [r.row for r in records] == [2]
    assert records[0].amount == pytest.approx(0.5) and records[0].t == 3.0


def test_growth_keeps_every_row():
    S = QuadraticSet.box([-1, -1], [1, 1], capacity=16)
    rng = np.random.default_rng(0)
    centres = rng.uniform(-0.1, 0.1, size=(100, 2))
    for k, c in enumerate(centres):
        S.add_quadratic(*disc(c, 0.5), t=float(k))
    assert S.n_constraints == 100
    theta = np.array([0.2, -0.3])
    expected = np.sum((theta - centres) ** 2, axis=1) - 0.25
    rho = np.array([S.describe_row(i)[2] for i in range(100)])
    np.testing.assert_allclose(S.values(theta) * rho, expected, rtol=1e-12, atol=1e-15)


def test_box_and_contains():
    S = unit_set(1.0)
    S.add_quadratic(*disc([0, 0], 0.5))
    assert S.contains([0.4, 0.0]) and not S.contains([0.6, 0.0])
    assert not S.contains([1.5, 0.0])
    records = S.violations([1.5, 0.0])
    assert [r.row for r in records] == [0, -1]  # worst first: the row's value is larger
    assert records[1].coordinate == 0 and records[1].amount == pytest.approx(0.5)


# ---------------------------------------------------------------------- classification
@pytest.mark.parametrize("A, kind", [
    (np.eye(2), "convex"),
    (np.diag([1.0, 1e-3]), "convex"),
    (np.diag([1.0, 0.0]), "degenerate"),
    (np.diag([1.0, 1e-12]), "degenerate"),
    (np.zeros((2, 2)), "degenerate"),
    (np.diag([1.0, -1.0]), "nonconvex"),
    (-np.eye(2), "nonconvex"),
    (np.array([[1.0, 2.0], [2.0, 1.0]]), "nonconvex"),  # eigenvalues 3, −1
])
def test_classification(A, kind):
    S = unit_set()
    S.add_quadratic(A, [0.0, 0.0], -1.0)
    assert S.kinds()[0] == kind


def test_classification_does_not_depend_on_units():
    # Sylvester: the inertia of D A D is that of A; rows whose axes differ by 10⁴ in θ units
    # (an ellipse 1e-3 × 10, and the outside of its hyperbolic twin) keep their class
    S = QuadraticSet.box([5e-6, 0.0], [1e4, 1e4])
    S.add_quadratic(np.diag([1e6, 1e-2]), [0, 0], -1.0)
    S.add_quadratic(np.diag([1e6, -1e-2]), [0, 0], -1.0)
    np.testing.assert_array_equal(S.kinds(), ["convex", "nonconvex"])


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize("args, match", [
    ((np.array([[1.0, 0.1], [0.0, 1.0]]), [0, 0], 0.0), "not symmetric"),
    ((np.eye(3), [0, 0], 0.0), "shape"),
    ((np.eye(2), [0, 0, 0], 0.0), "B must have shape"),
    ((np.stack([np.eye(2)] * 2), [0, 0], 0.0), "B must have shape"),
    ((np.stack([np.eye(2)] * 2), [[0, 0], [0, 0]], [0.0, 1.0, 2.0]), "C must"),
    ((np.array([[np.nan, 0], [0, 1]]), [0, 0], 0.0), "NaN or inf"),
    ((np.eye(2), [np.inf, 0], 0.0), "NaN or inf"),
    ((np.eye(2), [0, 0], np.inf), "NaN or inf"),
    ((np.eye(2), [0, 0], "x"), "numeric"),
])
def test_bad_quadratic_rows_rejected_and_set_unchanged(args, match):
    S = unit_set()
    S.add_quadratic(*disc([0, 0], 1.0), t=0.0)
    before = rows_snapshot(S)
    with pytest.raises(InvalidInputError, match=match):
        S.add_quadratic(*args)
    assert_same_rows(S, before)


@pytest.mark.parametrize("kwargs, match", [
    (dict(t=np.nan), "NaN or inf"),
    (dict(t=[0.0, 1.0]), "length"),
    (dict(tag=1.5), "integers"),
])
def test_bad_stamps_rejected_and_set_unchanged(kwargs, match):
    S = unit_set()
    before = rows_snapshot(S)
    with pytest.raises(InvalidInputError, match=match):
        S.add_quadratic(*disc([0, 0], 1.0), **kwargs)
    with pytest.raises(InvalidInputError, match=match):
        S.add_halfspaces([[1.0, 0.0]], [1.0], **kwargs)
    assert_same_rows(S, before)


def test_bad_halfspaces_and_boxes_rejected():
    S = unit_set()
    with pytest.raises(InvalidInputError, match="shape"):
        S.add_halfspaces([[1.0, 0.0, 0.0]], [1.0])
    with pytest.raises(InvalidInputError, match="NaN or inf"):
        S.add_halfspaces([[1.0, np.nan]], [1.0])
    assert S.n_constraints == 0
    with pytest.raises(InvalidInputError, match="below the upper"):
        QuadraticSet.box([0, 1], [1, 1])
    with pytest.raises(InvalidInputError, match="scale must be positive"):
        QuadraticSet.box([0, 0], [1, 1], scale=[1.0, 0.0])
    S.add_quadratic(*disc([0, 0], 1.0))
    with pytest.raises(InvalidInputError, match="prior rows"):
        S.add_halfspaces([[1.0, 0.0]], [1.0], prior=True)


def test_unknown_solver():
    S = unit_set()
    S.add_quadratic(*disc([0, 0], 1.0))
    with pytest.raises(UnknownSolverError, match="newton"):
        S.deepest_point("nope")


# ---------------------------------------------------------------------- deepest point
def test_deepest_point_of_two_mirrored_discs():
    # discs of radius 1 at (±a, 0) have equal ρ; the max-min point is on the mirror x = 0 and
    # there the slack (r² − a² − y²)/ρ is largest at y = 0
    a = 0.5
    S = unit_set()
    S.add_quadratic(*disc([a, 0], 1.0))
    S.add_quadratic(*disc([-a, 0], 1.0))
    rho = np.sqrt(2 + 2 * a**2 + (a**2 - 1) ** 2)
    result = S.deepest_point()
    assert result.ok and result.status == Status.OPTIMAL and result.figure_name == "slack"
    np.testing.assert_allclose(result.theta, [0.0, 0.0], atol=1e-8)
    assert result.figure == pytest.approx((1 - a**2) / rho, rel=1e-9)


def test_deepest_point_of_two_crossed_ellipses():
    # x²/4 + y² ≤ 1 and x² + y²/4 ≤ 1: symmetric under x ↔ y and sign flips → the origin;
    # ρ = ‖diag(1/4, 1, −1)‖_F = √33/4, slack there 1/ρ
    S = unit_set()
    S.add_quadratic(np.diag([0.25, 1.0]), [0, 0], -1.0)
    S.add_quadratic(np.diag([1.0, 0.25]), [0, 0], -1.0)
    result = S.deepest_point(previous=[0.7, -0.2])
    assert result.ok
    np.testing.assert_allclose(result.theta, [0.0, 0.0], atol=1e-8)
    assert result.figure == pytest.approx(4 / np.sqrt(33), rel=1e-9)


def test_deepest_point_of_one_ellipse_is_its_centre():
    S = unit_set()
    centre = np.array([1.5, -2.0])
    A = np.array([[2.0, 0.5], [0.5, 1.0]])
    S.add_quadratic(A, A @ centre, centre @ A @ centre - 1.0)
    result = S.deepest_point()
    np.testing.assert_allclose(result.theta, centre, atol=1e-8)


def test_nonconvex_annulus_certified_point():
    # outside the unit disc, inside the disc of radius 3: ρ₁ = √3, ρ₂ = √83; the slacks
    # (r² − 1)/√3 and (9 − r²)/√83 are equal at r² = (9√3 + √83)/(√3 + √83), and every point
    # of that circle is a deepest point: the procedure stays on the ray of its start
    S = unit_set()
    S.add_quadratic(*outside_disc([0, 0], 1.0))
    S.add_quadratic(*disc([0, 0], 3.0))
    np.testing.assert_array_equal(S.kinds(), ["nonconvex", "convex"])
    result = S.deepest_point(previous=[0.3, 0.4])
    assert result.ok and result.certified
    r2 = (9 * np.sqrt(3) + np.sqrt(83)) / (np.sqrt(3) + np.sqrt(83))
    radius = np.linalg.norm(result.theta)
    assert radius == pytest.approx(np.sqrt(r2), rel=1e-7)
    np.testing.assert_allclose(result.theta / radius, [0.6, 0.8], atol=1e-9)
    # exact check by hand, not through the set
    assert 1.0 < radius**2 < 9.0
    assert result.figure == pytest.approx((r2 - 1) / np.sqrt(3), rel=1e-7)


def test_nonconvex_pair_off_centre_from_a_symmetric_start():
    # outside the unit disc, inside the disc of radius 2 at (0.5, 0); starting from the box
    # centre (0, 0) — where the concave part has zero gradient — must still find a point
    S = unit_set()
    S.add_quadratic(*outside_disc([0, 0], 1.0))
    S.add_quadratic(*disc([0.5, 0], 2.0))
    result = S.deepest_point()
    assert result.ok and result.figure > 0
    theta = result.theta
    assert theta @ theta >= 1.0
    assert np.sum((theta - [0.5, 0]) ** 2) <= 4.0


DATA = __import__("pathlib").Path(__file__).parent / "data"


def test_mixed_scale_nonconvex_event_found_from_a_far_start():
    """A captured spacecraft event (705 nonconvex rows, η = 0, QuadraticSet.save) whose
    feasible points all have θ₁ < 1 on the box θ₁ ∈ [5e-6, 1e4]. From the controller in the
    loop, (1e4, 0), the box centre and uniform spread starts, the convex–concave procedure ends
    at local optima with slack −1.6 (before geometric starts: no point, every sample)."""
    S = QuadraticSet.load(DATA / "spacecraft_nonconvex_event.npz")
    assert S.n_constraints == 705 and set(S.kinds()) == {"nonconvex"}
    result = S.deepest_point(previous=[1e4, 3.79e-10])
    assert result.status == Status.OPTIMAL and result.ok
    assert result.theta[0] < 1.0
    assert np.max(S.values(result.theta)) <= 0.0 and S.box_violation(result.theta) <= 0.0


def test_starts_are_spread_geometrically_along_wide_box_sides():
    from unfalsified_opt.select.quadratic import MAX_STARTS, _Geometry, _halton, _starts

    def starts_of(S, previous=None):  # θ units; nonconvex as deepest_point classifies it
        return np.array(list(_starts(_Geometry(S), previous, "nonconvex" in S.kinds()))) * S.scale

    wide = QuadraticSet.box([5e-6, 0.0], [1e4, 1e4], scale=[1.0, 10.0])
    wide.add_quadratic(*outside_disc([0, 0], 1.0))
    starts = starts_of(wide)
    assert np.all((starts >= wide.lower) & (starts <= wide.upper))
    small = starts[np.all(starts < 1.0, axis=1)]  # a decade-scale region in both coordinates
    assert len(small) >= 2 and np.all(small > 0)
    narrow = QuadraticSet.box([1.0, 1.0], [2.0, 3.0])
    narrow.add_quadratic(*outside_disc([0, 0], 1.0))
    halton = [[1.0, 1.0] + np.array([1.0, 2.0]) * _halton(k, 2) for k in range(1, MAX_STARTS)]
    np.testing.assert_allclose(starts_of(narrow, [1.5, 2.0]),
                               [[1.5, 2.0], [1.5, 2.0], *halton])  # all linear
    convex = QuadraticSet.box([5e-6, 0.0], [1e4, 1e4])
    convex.add_quadratic(*disc([1, 1], 1.0))
    assert len(starts_of(convex)) == 1  # one pass is globally optimal


def test_empty_nonconvex_pair_is_proven_infeasible():
    S = unit_set()
    S.add_quadratic(*outside_disc([0, 0], 1.0))
    S.add_quadratic(*disc([0, 0], 0.5))
    result = S.deepest_point()
    assert result.status == Status.INFEASIBLE and result.theta is None and result.figure < 0
    assert S.is_empty()


def test_empty_convex_pair_is_proven_infeasible():
    S = unit_set()
    S.add_quadratic(*disc([2, 0], 1.0))
    S.add_quadratic(*disc([-2, 0], 1.0))
    result = S.deepest_point()
    assert result.status == Status.INFEASIBLE and result.figure < 0
    assert S.is_empty()


def test_no_rows_gives_box_centre():
    S = QuadraticSet.box([0, 0], [2, 4])
    result = S.deepest_point()
    assert result.ok
    np.testing.assert_array_equal(result.theta, [1.0, 2.0])
    assert not S.is_empty()


def test_mixed_scale_box():
    # θ₁ ∈ [5e-6, 1e4], θ₂ ∈ [0, 1e4] and an ellipse 1e-3 wide in θ₁, 10 wide in θ₂: in θ units
    # the set is 10⁷ times smaller than the box along θ₁; the answers must still be accurate
    lower, upper = [5e-6, 0.0], [1e4, 1e4]
    centre = np.array([2e-3, 50.0])
    semi = np.array([1e-3, 10.0])
    for scale in (None, [1e-3, 10.0]):
        S = QuadraticSet.box(lower, upper, scale=scale)
        A = np.diag(1 / semi**2)
        S.add_quadratic(A, A @ centre, centre @ A @ centre - 1.0)
        result = S.deepest_point(previous=[1.0, 1.0])
        assert result.ok
        # the slack is flat at its maximum: a relative gap ε in it leaves θ off by ~√ε
        assert np.all(np.abs(result.theta - centre) <= 1e-4 * semi)
        assert S.contains(result.theta)
        outside = centre + np.array([1.5e-3, 0.0])
        projected = S.project(outside)
        assert projected.ok
        np.testing.assert_allclose(projected.theta, centre + [1e-3, 0.0], rtol=1e-6)


# ---------------------------------------------------------------------- projection
def test_projection_onto_disc_and_annulus():
    S = unit_set()
    S.add_quadratic(*disc([0, 0], 2.0))
    result = S.project([4.0, 0.0])
    assert result.ok and result.figure_name == "distance"
    np.testing.assert_allclose(result.theta, [2.0, 0.0], atol=1e-7)
    assert result.figure == pytest.approx(2.0, rel=1e-7)
    inside = S.project([0.5, 0.5])
    np.testing.assert_array_equal(inside.theta, [0.5, 0.5])
    assert inside.figure == 0.0
    S.add_quadratic(*outside_disc([0, 0], 1.0))
    hole = S.project([0.1, 0.0])
    assert hole.ok
    np.testing.assert_allclose(hole.theta, [1.0, 0.0], atol=1e-7)


# ---------------------------------------------------------------------- outer bound, pruning
def test_outer_bound_box_of_a_disc():
    S = unit_set()
    S.add_quadratic(*disc([1, 0], 1.0))
    bound = S.outer_bound()
    assert not bound.empty
    # a single quadratic row: the S-lemma is exact, so the box is [0, 2] × [−1, 1]
    assert np.all(bound.lower <= [0.0, -1.0]) and np.all(bound.upper >= [2.0, 1.0])
    np.testing.assert_allclose(bound.lower, [0.0, -1.0], atol=1e-4)
    np.testing.assert_allclose(bound.upper, [2.0, 1.0], atol=1e-4)


def test_prune_drops_only_redundant_rows_and_never_changes_membership():
    # the big disc is implied by the small one, which is newer: it may go; a row implied only
    # by an older row may not (forgetting the older row would need it back)
    S = unit_set()
    S.add_quadratic(*disc([1, 0], 1.0), t=1.0)
    S.add_quadratic(*disc([1, 0], 5.0), t=0.0)              # contains the first disc
    S.add_halfspaces([[1.0, 0.0]], [20.0], t=2.0)            # far away
    S.add_quadratic(*outside_disc([1.0, 0.0], 0.5), t=3.0)   # the hole is not redundant
    grid = np.stack(np.meshgrid(np.linspace(-1, 3, 41), np.linspace(-2, 2, 41)), -1)
    grid = grid.reshape(-1, 2)
    before = [S.contains(p) for p in grid]
    dropped = S.prune()
    assert dropped == 2
    assert S.rows().t.tolist() == [1.0, 3.0]
    assert [S.contains(p) for p in grid] == before
    older = unit_set()
    older.add_quadratic(*disc([1, 0], 1.0), t=0.0)
    older.add_quadratic(*disc([1, 0], 5.0), t=1.0)          # implied only by an older row
    assert older.prune() == 0 and older.n_constraints == 2


# ---------------------------------------------------------------------- persistence, forgetting
def test_save_load_round_trip_is_exact(tmp_path):
    S = QuadraticSet.box([5e-6, 0.0], [1e4, 1e4], scale=[1e-3, 1.0])
    S.add_halfspaces([[1.0, 1.0]], [100.0], prior=True)
    rng = np.random.default_rng(4)
    for k in range(5):
        M = rng.normal(size=(2, 2))
        S.add_quadratic(M + M.T, rng.normal(size=2), rng.normal(), t=0.1 * k, tag=k)
    path = tmp_path / "q.npz"
    S.save(path)
    T = QuadraticSet.load(path)
    assert_same_rows(T, rows_snapshot(S))
    np.testing.assert_array_equal(T.scale, S.scale)
    np.testing.assert_array_equal(T.lower, S.lower)
    theta = np.array([0.3, 4.0])
    np.testing.assert_array_equal(T.values(theta), S.values(theta))
    (tmp_path / "bad.npz").write_bytes(b"not a file")
    with pytest.raises(InvalidInputError, match="not a saved QuadraticSet"):
        QuadraticSet.load(tmp_path / "bad.npz")
    np.save(tmp_path / "arr.npy", np.zeros(3))
    with pytest.raises(InvalidInputError, match="not a saved QuadraticSet"):
        QuadraticSet.load(tmp_path / "arr.npy")


def test_reset_forget_and_copy():
    S = unit_set()
    S.add_halfspaces([[1.0, 0.0]], [5.0], prior=True)
    for k in range(4):
        S.add_quadratic(*disc([0, 0], 2.0 + k), t=float(k))
    C = S.copy()
    assert S.forget_before(2.0) == 2
    assert S.rows().t[1:].tolist() == [2.0, 3.0]
    S.reset()
    assert S.n_constraints == 1 == S.n_prior
    assert C.n_constraints == 5
    with pytest.raises(InvalidInputError, match="NaN"):
        C.forget_before(np.nan)


# ---------------------------------------------------------------------- benchmark
@pytest.mark.benchmark
def test_benchmark_event_solves_against_stored_rows():
    """Event solve median/max against the number of stored rows (run with -m benchmark -s).

    Rows are running integrals as the spacecraft produces them: a tracking-error budget
    Σₖ (aₖᵀθ − bₖ)² ≤ t·w² (convex) and an effort floor Σₖ (cₖᵀθ − dₖ)² ≥ t·v² (the outside of
    an ellipse: nonconvex), one of each per sample, θ ∈ ℝ² on the mixed-scale box.
    """
    import time

    rng = np.random.default_rng(11)
    theta_true = np.array([2e-3, 30.0])
    unit = np.array([1e-3, 10.0])
    S = QuadraticSet.box([5e-6, 0.0], [1e4, 1e4], scale=unit)
    A1 = np.zeros((2, 2))
    B1 = np.zeros(2)
    C1 = 0.0
    A2 = np.zeros((2, 2))
    B2 = np.zeros(2)
    C2 = 0.0
    checkpoints = (100, 1000, 5000)
    per_sample = []
    previous, hint = None, None
    print("\nrows   solves  newton/solve  median_ms  max_ms  per-sample_us")
    for k in range(max(checkpoints) // 2):
        a = rng.normal(size=2) / unit
        b = a @ theta_true + rng.normal(scale=0.3)
        c = rng.normal(size=2) / unit
        dd = c @ theta_true + rng.normal(scale=0.3)
        started = time.perf_counter()
        A1 += np.outer(a, a)
        B1 += a * b
        C1 += b * b - 1.0
        A2 += np.outer(c, c)
        B2 += c * dd
        C2 += dd * dd - 1e-3
        sl = S.add_quadratic(np.stack([A1, -A2]), np.stack([B1, -B2]), [C1, -C2], t=float(k))
        S.worst_violation(theta_true, sl.start)
        per_sample.append(time.perf_counter() - started)
        if S.n_constraints in checkpoints:
            assert S.contains(theta_true)
            times = []
            for _ in range(10):
                started = time.perf_counter()
                result = S.deepest_point(previous=previous, working_set=hint)
                times.append(time.perf_counter() - started)
                assert result.ok
                previous, hint = result.theta, result.working_set
            print(f"{S.n_constraints:5d}  {result.n_solves:6d}  "
                  f"{result.iterations / result.n_solves:12.0f}  {1e3 * np.median(times):9.2f}"
                  f"  {1e3 * max(times):6.2f}  {1e6 * np.median(per_sample):13.1f}")


def test_projection_when_the_deepest_point_lies_on_a_box_face():
    """Regression: the disc centred below the box makes the deepest point sit on θ₂ = 0; the
    projection must start strictly inside the box instead of failing."""
    Q = QuadraticSet.box([0.0, 0.0], [10.0, 10.0])
    centre = np.array([5.0, -1.0])
    Q.add_quadratic(np.eye(2), centre, centre @ centre - 4.0)  # |θ − c|² ≤ 4
    sol = Q.project([5.0, 5.0])
    assert sol.ok
    np.testing.assert_allclose(sol.theta, [5.0, 1.0], atol=1e-6)  # the top of the disc


def test_quadratic_rules_built_by_name_keep_their_own_solver():
    """Regression: make_rule resolved an LP/QP backend chain for the quadratic rules too,
    which the quadratic set rejects."""
    from unfalsified_opt.select import make_rule

    Q = QuadraticSet.box([0.0, 0.0], [10.0, 10.0])
    Q.add_quadratic(np.eye(2), np.array([5.0, 5.0]), 46.0)  # |θ − (5, 5)|² ≤ 4
    for name in ("deepest", "quadratic_projection"):
        sol = make_rule(name).select(Q, np.array([1.0, 1.0]), None)
        assert sol.ok and np.linalg.norm(sol.theta - 5.0) <= 2.0
