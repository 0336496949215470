"""Selection rules and solver-backed queries of HalfspaceSet against hand-checkable answers and an
independent reference (scipy.optimize.linprog on the original, unnormalised data)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import linprog, nnls

from unfalsified_opt import (
    ChebyshevRule,
    HalfspaceSet,
    InvalidInputError,
    ProjectionRule,
    SolverBackendError,
    Status,
    UnknownSolverError,
    available_solvers,
)
from unfalsified_opt.select.rules import make_rule
from unfalsified_opt.solvers import ConvexProblem, get_backend

SOLVERS = sorted(available_solvers())
"""Every installed backend runs through the solver-backed checks (at least the three below)."""
CERT_TOL = 1e-8
RHO = 1e-3
"""Documented tie-break loss: the tie-broken centre keeps at least (1 − ρ) of the radius."""


def independent_radius(S: HalfspaceSet, theta) -> float:
    """Smallest distance from θ to a box side or a directional row, from ``S.rows()``."""
    rows = S.rows()
    theta = np.asarray(theta, dtype=float)
    slack = rows.rhs(S.level) - rows.G @ theta
    directional = np.linalg.norm(rows.G, axis=1) > 0
    box = min(np.min(theta - S.lower), np.min(S.upper - theta))
    return float(min(box, np.min(slack[directional], initial=np.inf)))


def assert_certified(S: HalfspaceSet, sol) -> None:
    assert sol.status.has_solution, sol
    assert sol.certified and sol.ok
    assert sol.max_violation <= CERT_TOL
    assert S.contains(sol.theta)


def assert_certified_centre(S: HalfspaceSet, sol) -> None:
    assert_certified(S, sol)
    assert sol.figure_name == "radius"
    assert sol.figure == pytest.approx(independent_radius(S, sol.theta), rel=0, abs=1e-12)


def reference_chebyshev(A_ub, b_ub, lower, upper):
    """max δ s.t. A θ + δ‖a‖ ≤ b and the box, solved by HiGHS on the data as given."""
    n = A_ub.shape[1]
    norms = np.linalg.norm(A_ub, axis=1)
    A = np.vstack([np.hstack([A_ub, norms[:, None]]),
                   np.hstack([np.eye(n), np.ones((n, 1))]),
                   np.hstack([-np.eye(n), np.ones((n, 1))])])
    b = np.concatenate([b_ub, upper, -lower])
    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    res = linprog(cost, A_ub=A, b_ub=b, bounds=(None, None), method="highs")
    assert res.status == 0
    return res.x[:n], -res.fun


def slabs_as_halfspaces(A, b, width):
    return np.vstack([A, -A]), np.concatenate([b + width, width - b])


@pytest.fixture(scope="module")
def random_slabs():
    """500 random slabs around a true θ in ℝ⁴ (θ_true inside every slab)."""
    rng = np.random.default_rng(20240917)
    n, m = 4, 500
    theta_true = rng.uniform(-1.0, 1.0, n)
    A = rng.normal(size=(m, n)) * rng.uniform(0.2, 5.0, size=(m, 1))
    width = rng.uniform(0.5, 2.0, m)
    b = A @ theta_true + rng.uniform(-0.4, 0.4, m) * width
    lower, upper = np.full(n, -10.0), np.full(n, 10.0)
    return dict(A=A, b=b, width=width, lower=lower, upper=upper, theta_true=theta_true)


def slab_set(data) -> HalfspaceSet:
    S = HalfspaceSet.box(data["lower"], data["upper"])
    S.add_slabs(data["A"], data["b"], data["width"])
    return S


# ---------------------------------------------------------------------------- Chebyshev centre
@pytest.mark.parametrize("solver", SOLVERS)
def test_box_centre_is_the_midpoint_and_radius_half_the_smallest_edge(solver):
    lower, upper = np.array([0.0, -1.0, 2.0]), np.array([4.0, 1.0, 3.0])
    S = HalfspaceSet.box(lower, upper)
    sol = S.chebyshev_center(solver)
    assert_certified_centre(S, sol)
    np.testing.assert_allclose(sol.theta, 0.5 * (lower + upper), rtol=0, atol=1e-9)
    assert sol.figure == pytest.approx(0.5, abs=1e-9)


@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("encoding", ["box", "rows"])
@pytest.mark.parametrize("tie_break", [False, True])
def test_simplex_radius_has_the_closed_form(n, encoding, tie_break):
    # θ ≥ 0, Σθ ≤ 1: the ball touching every facet has r = (1 − n r)/√n, so r = 1/(n + √n).
    r = 1.0 / (n + np.sqrt(n))
    if encoding == "box":
        S = HalfspaceSet.box(np.zeros(n), np.full(n, 10.0))
    else:
        S = HalfspaceSet.box(np.full(n, -10.0), np.full(n, 10.0))
        S.add_halfspaces(-np.eye(n), np.zeros(n))
    S.add_halfspaces(np.ones((1, n)), [1.0])
    sol = S.chebyshev_center(tie_break=tie_break)
    assert_certified_centre(S, sol)
    assert sol.figure <= r + 1e-12  # no point of the set is deeper than the closed form
    if tie_break:
        assert sol.figure >= (1.0 - RHO) * r - 1e-8
    else:
        assert sol.figure == pytest.approx(r, rel=1e-8)
        np.testing.assert_allclose(sol.theta, np.full(n, r), rtol=0, atol=1e-7)


def test_slab_radius_is_half_its_width_within_the_tie_break_loss():
    S = HalfspaceSet.box([0.0, 0.0], [10.0, 10.0])
    S.add_slabs([[1.0, 0.0]], [5.0], [1.0])  # |θ₁ − 5| ≤ 1
    sol = S.chebyshev_center()
    assert_certified_centre(S, sol)
    assert (1.0 - RHO) * 1.0 - 1e-8 <= sol.figure <= 1.0 + 1e-12
    assert sol.theta[0] == pytest.approx(5.0, abs=1e-7)


def test_centre_in_a_tiny_set_inside_a_huge_prior_box():
    # The prior box is 10⁴ times the set, which the trust region has to handle.
    S = HalfspaceSet.box([-1e4, -1e4], [1e4, 1e4])
    S.add_slabs([[1.0, 0.0], [0.0, 1.0]], [3.0, -2.0], [0.5, 0.25])
    sol = S.chebyshev_center()
    assert_certified_centre(S, sol)
    # r* = 0.25. Ties on θ₁ ∈ [2.75, 3.25] are broken toward the box midpoint 0 among points of
    # radius (1 − ρ) r*: θ₁ = 2.5 + (1 − ρ)·0.25 and θ₂ = −2 + ρ·0.25 (closest to 0).
    np.testing.assert_allclose(sol.theta, [2.5 + (1 - RHO) * 0.25, -2.0 + RHO * 0.25],
                               rtol=0, atol=1e-7)
    assert sol.figure == pytest.approx((1 - RHO) * 0.25, abs=1e-8)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("strategy", ["full", "working_set"])
def test_a_long_slab_in_a_huge_prior_box(solver, strategy):
    # Centres fill the segment θ₂ = 0, |θ₁| ≤ 10⁴ − 1; a vertex solver returns an end of it,
    # far outside the solvers' trust region around the box midpoint.
    S = HalfspaceSet.box([-1e4, -1e4], [1e4, 1e4])
    S.add_slabs([[0.0, 1.0]], [0.0], [1.0])
    exact = S.chebyshev_center(solver, strategy=strategy, tie_break=False)
    assert_certified_centre(S, exact)
    assert exact.figure == pytest.approx(1.0, abs=1e-8)
    tied = S.chebyshev_center(solver, strategy=strategy)
    assert_certified_centre(S, tied)
    np.testing.assert_allclose(tied.theta, [0.0, 0.0], rtol=0, atol=1e-6)  # the midpoint


def test_backends_and_strategies_agree_with_an_independent_lp(random_slabs):
    S = slab_set(random_slabs)
    A_ub, b_ub = slabs_as_halfspaces(random_slabs["A"], random_slabs["b"],
                                     random_slabs["width"])
    _, r_ref = reference_chebyshev(A_ub, b_ub, random_slabs["lower"], random_slabs["upper"])
    assert r_ref > 0.01
    broken = {}
    for solver in SOLVERS:
        for strategy in ("full", "working_set"):
            exact = S.chebyshev_center(solver, strategy=strategy, tie_break=False)
            assert_certified_centre(S, exact)
            assert exact.figure == pytest.approx(r_ref, rel=1e-6), (solver, strategy)
            assert exact.figure <= r_ref * (1 + 1e-9)
            tied = S.chebyshev_center(solver, strategy=strategy)
            assert_certified_centre(S, tied)
            assert (1 - RHO) * r_ref * (1 - 1e-6) <= tied.figure <= r_ref * (1 + 1e-9)
            broken[solver, strategy] = tied.theta
    # The tie-break QP has a unique solution, so every path must return the same point.
    first = next(iter(broken.values()))
    for key, theta in broken.items():
        np.testing.assert_allclose(theta, first, rtol=0, atol=1e-6, err_msg=str(key))


def test_working_set_uses_few_rows_and_a_hint_reproduces_the_answer(random_slabs):
    S = slab_set(random_slabs)
    first = S.chebyshev_center()
    assert first.working_set.size < S.n_constraints // 4
    again = S.chebyshev_center(working_set=first.working_set)
    assert_certified_centre(S, again)
    np.testing.assert_allclose(again.theta, first.theta, rtol=0, atol=1e-7)


@pytest.mark.parametrize("strategy", ["working_set", "full"])
def test_ties_are_broken_deterministically_toward_the_previous_point(strategy):
    S = HalfspaceSet.box([0.0, 0.0], [10.0, 10.0])
    S.add_slabs([[1.0, 0.0]], [5.0], [1.0])  # centres: θ₁ = 5, θ₂ ∈ [1, 9], radius 1
    low = S.chebyshev_center(previous=[5.0, 0.0], strategy=strategy)
    low_again = S.chebyshev_center(previous=[5.0, 0.0], strategy=strategy)
    high = S.chebyshev_center(previous=[5.0, 10.0], strategy=strategy)
    for sol in (low, low_again, high):
        assert_certified_centre(S, sol)
    np.testing.assert_array_equal(low.theta, low_again.theta)
    # Among points of radius ≥ (1 − ρ), the nearest to (5, 0) is (5, 1 − ρ); to (5, 10) it is
    # (5, 9 + ρ).
    np.testing.assert_allclose(low.theta, [5.0, 1.0 - RHO], rtol=0, atol=1e-7)
    np.testing.assert_allclose(high.theta, [5.0, 9.0 + RHO], rtol=0, atol=1e-7)
    assert np.linalg.norm(low.theta - [5, 0]) < np.linalg.norm(high.theta - [5, 0])
    # Without a previous point ties go toward the box midpoint.
    middle = S.chebyshev_center(strategy=strategy)
    np.testing.assert_allclose(middle.theta, [5.0, 5.0], rtol=0, atol=1e-7)


def test_tie_break_in_a_flat_box_moves_along_the_long_edge():
    S = HalfspaceSet.box([0.0, 0.0], [10.0, 2.0])
    left = S.chebyshev_center(previous=[0.0, 0.0])
    right = S.chebyshev_center(previous=[10.0, 2.0])
    np.testing.assert_allclose(left.theta, [1.0 - RHO, 1.0 - RHO], rtol=0, atol=1e-7)
    np.testing.assert_allclose(right.theta, [9.0 + RHO, 1.0 + RHO], rtol=0, atol=1e-7)


@pytest.mark.parametrize("solver", SOLVERS)
def test_empty_set_is_a_status_with_a_radius_bound(solver):
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_slabs([[1.0], [1.0]], [0.0, 4.0], [1.0, 1.0])  # [−1, 1] ∩ [3, 5]
    sol = S.chebyshev_center(solver)
    assert sol.status == Status.INFEASIBLE and sol.theta is None and not sol.ok
    assert not sol.certified
    # The signed radius max_θ min slack is −1 (at θ = 2); the figure bounds it from above.
    assert -1.0 - 1e-8 <= sol.figure < 0
    assert "empty" in sol.message


def test_centre_follows_the_level():
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_slabs([[1.0], [1.0]], [0.0, 4.0], [1.0, 1.0])
    S.set_level(3.0)  # [−3, 3] ∩ [1, 7] = [1, 3]
    sol = S.chebyshev_center(tie_break=False)
    assert_certified_centre(S, sol)
    assert sol.theta[0] == pytest.approx(2.0, abs=1e-7)
    assert sol.figure == pytest.approx(1.0, abs=1e-8)


# ---------------------------------------------------------------------------- projection
@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("point", [[2.0, 0.5], [2.0, 3.0], [-1.0, -1.0], [0.3, -4.0]])
def test_projection_onto_a_box_clips_each_coordinate(solver, point):
    lower, upper = np.array([0.0, 0.0]), np.array([1.0, 1.0])
    S = HalfspaceSet.box(lower, upper)
    margin = 1e-7
    sol = S.project(point, solver)
    assert_certified(S, sol)
    # The projection is onto the box shrunk by the margin, so it lands strictly inside.
    np.testing.assert_allclose(sol.theta, np.clip(point, lower + margin, upper - margin),
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(sol.theta, np.clip(point, lower, upper), rtol=0,
                               atol=margin + 1e-9)
    assert sol.figure_name == "distance"
    assert sol.figure == pytest.approx(np.linalg.norm(sol.theta - point), abs=1e-15)


@pytest.mark.parametrize("solver", SOLVERS)
def test_projection_onto_a_halfspace_moves_along_its_normal(solver):
    S = HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])
    S.add_halfspaces([[2.0, 2.0]], [2.0])  # θ₁ + θ₂ ≤ 1
    point = np.array([3.0, 3.0])
    sol = S.project(point, solver)
    assert_certified(S, sol)
    normal = np.array([1.0, 1.0]) / np.sqrt(2)
    distance = (normal @ point - 1 / np.sqrt(2))
    np.testing.assert_allclose(sol.theta, [0.5, 0.5], rtol=0, atol=1e-7)
    np.testing.assert_allclose(sol.theta, point - (distance + 1e-7) * normal, rtol=0,
                               atol=1e-9)
    assert sol.figure == pytest.approx(distance + 1e-7, abs=1e-9)
    qp_capable = "qp" in get_backend(solver).capabilities
    assert sol.solver == (solver if qp_capable else "clarabel")


def test_projection_of_an_inside_point_is_the_point():
    S = HalfspaceSet.box([0.0, 0.0], [1.0, 1.0])
    S.add_halfspaces([[1.0, 1.0]], [1.5])
    sol = S.project([0.25, 0.5])
    assert_certified(S, sol)
    np.testing.assert_array_equal(sol.theta, [0.25, 0.5])
    assert sol.figure == 0.0 and sol.solver == "none" and sol.n_solves == 0


def test_projection_onto_many_slabs_satisfies_the_kkt_conditions(random_slabs):
    S = slab_set(random_slabs)
    point = random_slabs["theta_true"] + np.array([3.0, -2.0, 1.5, 2.5])
    assert not S.contains(point)
    margin = 1e-7
    sol = S.project(point, margin=margin)
    assert_certified(S, sol)
    # x is the projection onto {Gx ≤ ĥ − margin} iff p − x = Gᵀλ with λ ≥ 0 on active rows.
    A_ub, b_ub = slabs_as_halfspaces(random_slabs["A"], random_slabs["b"],
                                     random_slabs["width"])
    norms = np.linalg.norm(A_ub, axis=1)
    G, h = A_ub / norms[:, None], b_ub / norms - margin
    slack = h - G @ sol.theta
    assert slack.min() >= -1e-9
    active = slack <= 1e-7
    assert 1 <= np.count_nonzero(active) <= 4
    multipliers, residual = nnls(G[active].T, point - sol.theta)
    assert residual <= 1e-7 * np.linalg.norm(point - sol.theta)
    # and nothing closer exists: the distance equals the KKT value ‖Gᵀλ‖.
    assert sol.figure == pytest.approx(np.linalg.norm(G[active].T @ multipliers), rel=1e-7)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize(("lower", "upper"), [([1.0, 2.0], [1.0, 2.0]), ([0.0, 2.0], [1.0, 2.0])])
def test_projection_onto_a_zero_width_box(solver, lower, upper):
    S = HalfspaceSet.box(lower, upper)
    sol = S.project([5.0, 5.0], solver)
    assert_certified(S, sol)
    np.testing.assert_allclose(sol.theta, [1.0, 2.0], rtol=0, atol=1e-7)


def narrow_wedge(e=1e-4):
    """{θ₁ ≥ 100, |θ₂| ≤ e(θ₁ − 100)} in the box [−1000, 1000]²: from the origin the rows are
    violated by only ~100e, yet the set is 100 away (beyond the solvers' trust region)."""
    S = HalfspaceSet.box([-1000.0, -1000.0], [1000.0, 1000.0])
    S.add_halfspaces([[-e, 1.0], [-e, -1.0]], [-100 * e, -100 * e])
    return S


@pytest.mark.parametrize("solver", SOLVERS)
def test_projection_reaches_a_set_far_beyond_its_row_violations(solver):
    S, e, margin = narrow_wedge(), 1e-4, 1e-7
    sol = S.project([0.0, 0.0], solver, margin=margin)
    assert_certified(S, sol)
    # The apex of the wedge shrunk by the margin: each row moves by margin·√(1 + e²) in its
    # own units, which moves the apex by that over e along θ₁.
    apex = 100 + margin * np.sqrt(1 + e**2) / e
    np.testing.assert_allclose(sol.theta, [apex, 0.0], rtol=0, atol=1e-6)
    assert sol.figure == pytest.approx(apex, rel=1e-8)


@pytest.mark.parametrize("solver", SOLVERS)
def test_bounding_box_of_a_set_far_from_the_box_centre(solver):
    box = narrow_wedge().bounding_box(solver)
    assert box.status == "optimal"
    true_lower, true_upper = np.array([100.0, -0.09]), np.array([1000.0, 0.09])
    assert np.all(box.lower <= true_lower) and np.all(box.upper >= true_upper)
    # the bound is proven from the backend's multipliers; its tightness is theirs (≲ 1e-5)
    allowance = 1e-5 * (1 + np.abs(true_lower))
    assert np.all(box.lower >= true_lower - allowance)
    assert np.all(box.upper <= true_upper + allowance)


def test_least_level_far_from_the_box_centre():
    S = narrow_wedge()
    # Only hard rows, consistent: level 0 and a point of the wedge.
    sol = S.least_level()
    assert sol.certified and sol.figure == 0.0 and S.contains(sol.theta)
    # |θ₂ − 1| ≤ 0.01 is relaxable. In the wedge θ₂ ≤ e(θ₁ − 100) ≤ 0.09, best at the corner
    # θ = (1000, 0.09): γ = (1 − 0.09)/0.01 = 91.
    S.add_slabs([[0.0, 1.0]], [1.0], [0.01])
    for previous in (None, [0.0, 0.0]):
        sol = S.least_level(previous=previous)
        assert sol.certified, sol
        assert sol.figure == pytest.approx(91.0, rel=1e-6)
        np.testing.assert_allclose(sol.theta, [1000.0, 0.09], rtol=0, atol=1e-5)


def test_projection_onto_an_empty_set_reports_infeasible():
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_slabs([[1.0], [1.0]], [0.0, 4.0], [1.0, 1.0])
    sol = S.project([2.0])
    assert sol.status == Status.INFEASIBLE and sol.theta is None and not sol.ok


# ---------------------------------------------------------------------------- least level
@pytest.mark.parametrize("solver", SOLVERS)
def test_least_level_of_two_disjoint_slabs(solver):
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_slabs([[1.0], [1.0]], [0.0, 4.0], [1.0, 1.0])  # |θ| ≤ γ and |θ − 4| ≤ γ: γ = 2 at 2
    sol = S.least_level(solver)
    assert sol.status.has_solution and sol.certified
    assert sol.figure_name == "level"
    assert sol.figure == pytest.approx(2.0, abs=1e-7)
    assert sol.theta[0] == pytest.approx(2.0, abs=1e-6)
    assert S.level == 1.0  # the query does not change the set
    S.set_level(sol.figure)
    assert S.contains(sol.theta)


def test_least_level_weights_the_widths():
    # |θ| ≤ γ·1 and |θ − 6| ≤ γ·3: θ = γ and 6 − γ = 3γ, so γ = 1.5 at θ = 1.5.
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_slabs([[1.0], [2.0]], [0.0, 12.0], [1.0, 6.0])
    sol = S.least_level()
    assert sol.figure == pytest.approx(1.5, abs=1e-7)
    assert sol.theta[0] == pytest.approx(1.5, abs=1e-6)


def test_least_level_keeps_hard_rows_hard():
    # Adding the hard row θ ≤ 1.5 moves the best point to 1.5, where γ = max(1.5, 2.5) = 2.5.
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_slabs([[1.0], [1.0]], [0.0, 4.0], [1.0, 1.0])
    S.add_halfspaces([[1.0]], [1.5])
    sol = S.least_level()
    assert sol.certified
    # Hard rows may be tightened by up to 1e-7 so that the point certifies; γ moves with them.
    assert sol.figure == pytest.approx(2.5, abs=1e-6)
    assert sol.theta[0] == pytest.approx(1.5, abs=1e-6)
    assert sol.theta[0] <= 1.5 + 1e-8


def test_least_level_of_a_non_empty_set_is_below_one():
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_slabs([[1.0], [1.0]], [0.0, 0.5], [1.0, 1.0])  # γ = 0.25 at θ = 0.25
    sol = S.least_level()
    assert sol.figure == pytest.approx(0.25, abs=1e-7)


def test_least_level_with_inconsistent_hard_rows_is_infeasible():
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_halfspaces([[1.0], [-1.0]], [-1.0, -1.0])  # θ ≤ −1 and θ ≥ 1
    S.add_slabs([[1.0]], [0.0], [1.0])
    sol = S.least_level()
    assert sol.status == Status.INFEASIBLE and sol.theta is None
    assert "hard" in sol.message


def test_least_level_matches_an_independent_lp():
    rng = np.random.default_rng(99)
    n, m = 3, 200
    A = rng.normal(size=(m, n))
    b = A @ rng.uniform(-1, 1, n) + rng.normal(scale=2.0, size=m)  # far from consistent
    width = rng.uniform(0.1, 0.5, m)
    S = HalfspaceSet.box(np.full(n, -5.0), np.full(n, 5.0))
    S.add_slabs(A, b, width)
    assert S.is_empty()
    # min γ s.t. ±(Aθ − b) ≤ γ w, box, γ ≥ 0, on the data as given.
    A_ub = np.vstack([np.hstack([A, -width[:, None]]), np.hstack([-A, -width[:, None]])])
    b_ub = np.concatenate([b, -b])
    bounds = [(-5.0, 5.0)] * n + [(0.0, None)]
    ref = linprog(np.r_[np.zeros(n), 1.0], A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
    assert ref.status == 0 and ref.fun > 1.0
    sol = S.least_level()
    assert sol.certified
    assert sol.figure == pytest.approx(ref.fun, rel=1e-6)
    recomputed = np.max(np.abs(A @ sol.theta - b) / width)
    assert sol.figure == pytest.approx(recomputed, rel=1e-12)
    S.set_level(sol.figure)
    assert S.contains(sol.theta)
    S.set_level(0.999 * sol.figure)
    assert S.is_empty()


# ---------------------------------------------------------------------------- bounding box
def assert_tight_outer_box(box, true_lower, true_upper, slack=1e-5):
    assert box.status == "optimal"
    assert np.all(box.lower <= true_lower) and np.all(box.upper >= true_upper)
    assert np.all(box.lower >= np.asarray(true_lower) - slack)
    assert np.all(box.upper <= np.asarray(true_upper) + slack)


@pytest.mark.parametrize("solver", SOLVERS)
def test_bounding_box_of_a_diamond(solver):
    S = HalfspaceSet.box([-5.0, -5.0], [5.0, 5.0])
    S.add_halfspaces([[1, 1], [1, -1], [-1, 1], [-1, -1]], [1.0, 1.0, 1.0, 1.0])
    assert_tight_outer_box(S.bounding_box(solver), [-1.0, -1.0], [1.0, 1.0])


def test_bounding_box_of_a_triangle_and_of_a_set_reaching_the_prior_box():
    S = HalfspaceSet.box([-5.0, -5.0], [5.0, 5.0])
    S.add_halfspaces([[-1, 0], [0, -1], [1, 2]], [0.0, 0.0, 2.0])
    assert_tight_outer_box(S.bounding_box(), [0.0, 0.0], [2.0, 1.0])
    T = HalfspaceSet.box([-5.0, -5.0], [5.0, 5.0])
    T.add_halfspaces([[1.0, 0.0]], [2.0])
    box = T.bounding_box()
    assert_tight_outer_box(box, [-5.0, -5.0], [2.0, 5.0])
    np.testing.assert_array_equal(box.lower, [-5.0, -5.0])  # clipped to the prior box


def test_bounding_box_enlarged_by_a_distance():
    # Every row relaxed by distance e: |θ₁| + |θ₂| ≤ 1 + √2 e, box ±(5 + e).
    S = HalfspaceSet.box([-5.0, -5.0], [5.0, 5.0])
    S.add_halfspaces([[1, 1], [1, -1], [-1, 1], [-1, -1]], [1.0, 1.0, 1.0, 1.0])
    e = 0.01
    reach = 1 + np.sqrt(2) * e
    assert_tight_outer_box(S.bounding_box(enlarge=e), [-reach, -reach], [reach, reach])


def test_bounding_box_of_random_slabs_matches_independent_lps(random_slabs):
    S = slab_set(random_slabs)
    A_ub, b_ub = slabs_as_halfspaces(random_slabs["A"], random_slabs["b"],
                                     random_slabs["width"])
    n = S.n
    bounds = list(zip(random_slabs["lower"], random_slabs["upper"], strict=True))
    true_lower, true_upper = np.empty(n), np.empty(n)
    for j in range(n):
        e = np.eye(n)[j]
        true_lower[j] = linprog(e, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs").fun
        true_upper[j] = -linprog(-e, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs").fun
    for solver in ("clarabel", "highs"):
        assert_tight_outer_box(S.bounding_box(solver), true_lower, true_upper)


def test_bounding_box_of_an_empty_set():
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_slabs([[1.0], [1.0]], [0.0, 4.0], [1.0, 1.0])
    box = S.bounding_box()
    assert box.status == "infeasible" and box.lower is None and box.upper is None


# ---------------------------------------------------------------------------- emptiness
@pytest.mark.parametrize("solver", SOLVERS)
def test_is_empty(solver):
    S = HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])
    S.add_slabs([[1.0, 0.0]], [0.0], [1.0])
    assert not S.is_empty(solver)
    S.add_slabs([[1.0, 0.0]], [3.0], [1.0])  # [−1, 1] ∩ [2, 4] in θ₁
    assert S.is_empty(solver)
    S.set_level(1.5)  # [−1.5, 1.5] ∩ [1.5, 4.5]: a single line
    assert not S.is_empty(solver)


def test_is_empty_on_a_zero_row_with_negative_right_hand_side():
    S = HalfspaceSet.box([0.0, 0.0], [1.0, 1.0])
    S.add_halfspaces([[0.0, 0.0]], [1.0])
    assert not S.is_empty()
    assert S.chebyshev_center().figure == pytest.approx(0.5, abs=1e-9)  # the zero row is no wall
    S.add_halfspaces([[0.0, 0.0]], [-1e-3])
    assert S.is_empty()


def test_is_empty_distinguishes_just_touching_from_apart():
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_halfspaces([[1.0], [-1.0]], [1.0, -1.0])  # θ ≤ 1 and θ ≥ 1: the single point 1
    assert not S.is_empty()
    T = HalfspaceSet.box([-10.0], [10.0])
    T.add_halfspaces([[1.0], [-1.0]], [1.0, -1.0 - 1e-6])
    assert T.is_empty()


# ---------------------------------------------------------------------------- pruning
def test_prune_drops_exactly_the_redundant_rows():
    S = HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])
    S.add_halfspaces([[1.0, 0.0]], [5.0], prior=True)  # redundant, but prior rows stay
    S.add_halfspaces([[1.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]],
                     [1.0, 5.0, 100.0, 2.0, 3.0], t=[0.0, 1.0, 2.0, 3.0, 4.0])
    before = S.copy()
    # θ₁ + θ₂ ≤ 100 and the zero row hold on the whole box. θ₁ ≤ 5 (t = 1) holds on the set only
    # because of θ₁ ≤ 1 (t = 0), an older row that forget_before may drop: it stays.
    assert S.prune() == 2
    assert S.n_prior == 1 and S.n_constraints == 4
    np.testing.assert_array_equal(S.rows().t, [np.nan, 0.0, 1.0, 3.0])
    grid = np.stack(np.meshgrid(np.linspace(-11, 11, 45), np.linspace(-11, 11, 45)), -1)
    for theta in grid.reshape(-1, 2):
        assert S.contains(theta) == before.contains(theta)
    assert S.prune() == 0


def test_prune_keeps_duplicate_binding_rows():
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_halfspaces([[1.0], [2.0]], [1.0, 2.0])  # the same wall twice: neither is redundant
    assert S.prune() == 0 and S.n_constraints == 2


def test_prune_on_an_empty_set_or_without_data_rows_drops_nothing():
    S = HalfspaceSet.box([-10.0], [10.0])
    assert S.prune() == 0
    S.add_slabs([[1.0], [1.0], [1.0]], [0.0, 4.0, 0.0], [1.0, 1.0, 50.0])
    assert S.prune() == 0 and S.n_constraints == 6
    assert S.is_empty()


# ---------------------------------------------------------------------------- solver choice
def test_the_three_reference_backends_are_installed():
    assert {"clarabel", "highs", "cvxpy"} <= set(available_solvers())


QUERIES = {
    "chebyshev_center": lambda S, solver: S.chebyshev_center(solver),
    "project": lambda S, solver: S.project([20.0, 0.0], solver),
    "least_level": lambda S, solver: S.least_level(solver),
    "bounding_box": lambda S, solver: S.bounding_box(solver),
    "is_empty": lambda S, solver: S.is_empty(solver),
    "prune": lambda S, solver: S.prune(solver),
}


@pytest.mark.parametrize("query", list(QUERIES))
def test_unknown_solver_names_the_available_ones_and_changes_nothing(query):
    S = HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])
    S.add_slabs([[1.0, 0.0], [1.0, 0.0]], [0.0, 0.0], [1.0, 5.0])
    rows_before, m_before = S.rows(), S.n_constraints
    with pytest.raises(UnknownSolverError, match="unknown solver 'gurobee'") as info:
        QUERIES[query](S, "gurobee")
    for name in available_solvers():
        assert name in str(info.value)
    assert S.n_constraints == m_before
    for name in ("G", "c", "w", "norm", "t", "tag"):
        assert getattr(S.rows(), name).tobytes() == getattr(rows_before, name).tobytes()


def test_unknown_solver_is_a_value_error_and_rejects_non_backends():
    S = HalfspaceSet.box([0.0], [1.0])
    with pytest.raises(ValueError):
        S.chebyshev_center("nope")
    with pytest.raises(UnknownSolverError, match="a name or a backend instance"):
        S.chebyshev_center(object())


def test_unknown_strategy_is_rejected():
    S = HalfspaceSet.box([0.0], [1.0])
    S.add_halfspaces([[1.0]], [0.5])
    before = S.rows().G.tobytes()
    with pytest.raises(InvalidInputError, match="unknown strategy 'greedy'.*'working_set'"):
        S.chebyshev_center(strategy="greedy")
    assert S.rows().G.tobytes() == before and S.n_constraints == 1


def test_a_backend_instance_can_be_passed():
    S = HalfspaceSet.box([0.0, 0.0], [2.0, 4.0])
    sol = S.chebyshev_center(get_backend("highs"), tie_break=False)
    assert_certified_centre(S, sol)
    assert sol.solver == "highs" and sol.figure == pytest.approx(1.0, abs=1e-9)


def test_an_lp_only_backend_hands_the_qps_to_clarabel():
    S = HalfspaceSet.box([0.0, 0.0], [10.0, 10.0])
    S.add_slabs([[1.0, 0.0]], [5.0], [1.0])
    assert S.chebyshev_center("highs").solver == "highs+clarabel"
    assert S.chebyshev_center("highs", tie_break=False).solver == "highs"
    assert S.project([20.0, 5.0], "highs").solver == "clarabel"
    with pytest.raises(SolverBackendError, match="does not solve qp problems"):
        get_backend("highs").solve(ConvexProblem(q=np.zeros(1), A=np.ones((1, 1)),
                                                 b=np.ones(1), P=np.eye(1)))


def test_solutions_report_timings_and_solve_counts(random_slabs):
    sol = slab_set(random_slabs).chebyshev_center()
    assert sol.n_solves >= 2  # the LP and the tie-break QP
    assert sol.solve_time >= 0 and sol.setup_time >= 0
    assert sol.total_time >= sol.solve_time
    assert sol.iterations > 0


class OffsetBackend:
    """Clarabel with every answer moved by ``shift``: a backend that returns wrong points."""

    name = "offset"
    capabilities = frozenset({"lp", "qp"})

    def __init__(self, shift: float):
        self._inner = get_backend("clarabel")
        self._shift = shift

    def solve(self, problem):
        raw = self._inner.solve(problem)
        return raw if raw.x is None else dataclasses.replace(raw, x=raw.x + self._shift)


def independent_worst_violation(S: HalfspaceSet, theta) -> float:
    rows = S.rows()
    slack = rows.rhs(S.level) - rows.G @ theta
    box = min(np.min(theta - S.lower), np.min(S.upper - theta))
    return float(max(0.0, -box, -np.min(slack, initial=np.inf)))


@pytest.mark.parametrize("shift", [1e-3, 1.0, 5.0])
@pytest.mark.parametrize("query", ["chebyshev_center", "project"])
def test_a_wrong_backend_answer_is_never_passed_off_as_certified(query, shift):
    S = HalfspaceSet.box([0.0, 0.0], [10.0, 10.0])
    S.add_slabs([[1.0, 0.0], [0.0, 1.0]], [5.0, 5.0], [1.0, 1.0])
    backend = OffsetBackend(shift)
    sol = S.chebyshev_center(backend) if query == "chebyshev_center" else S.project([9, 9],
                                                                                     backend)
    assert sol.theta is not None
    worst = independent_worst_violation(S, sol.theta)
    # max_violation is the computed violation plus its rounding bound: never below the truth.
    assert worst <= sol.max_violation <= worst + 1e-13
    if sol.certified:
        assert sol.ok and S.contains(sol.theta) and worst <= CERT_TOL
    else:
        assert not sol.ok and sol.status != Status.OPTIMAL and worst > CERT_TOL
    if query == "chebyshev_center":
        assert sol.figure == pytest.approx(independent_radius(S, sol.theta), abs=1e-12)


# ---------------------------------------------------------------------------- rule objects
def test_rules_delegate_to_the_set():
    S = HalfspaceSet.box([0.0, 0.0], [10.0, 10.0])
    S.add_slabs([[1.0, 0.0]], [5.0], [1.0])
    previous = np.array([5.0, 0.0])
    by_rule = ChebyshevRule().select(S, previous, None)
    np.testing.assert_array_equal(by_rule.theta,
                                  S.chebyshev_center(previous=previous).theta)
    projected = ProjectionRule().select(S, np.array([8.0, 3.0]), None)
    np.testing.assert_allclose(projected.theta, [6.0 - 1e-7, 3.0], rtol=0, atol=1e-9)
    made = make_rule("projection", solver="highs")
    assert isinstance(made, ProjectionRule) and made.solver.name == "highs"  # resolved once
    with pytest.raises(InvalidInputError, match="unknown selection rule 'best'"):
        make_rule("best")


@pytest.mark.parametrize("dual_scale", [1.0, 0.0, 3.7])
def test_bounding_box_is_an_outer_bound_even_from_a_wrong_backend(dual_scale):
    """The bound comes from LP duality, not from the backend's point: moving every point and
    distorting the multipliers can only make the box looser, never too small."""

    class Distorting(OffsetBackend):
        def solve(self, problem):
            raw = super().solve(problem)
            if raw.duals is None:
                return raw
            return dataclasses.replace(raw, duals=dual_scale * raw.duals)

    S = HalfspaceSet.box([0.0, 0.0], [10.0, 10.0])
    S.add_slabs([[1.0, 0.0], [0.0, 1.0]], [5.0, 5.0], [1.0, 1.0])  # the set is [4, 6]²
    box = S.bounding_box(Distorting(1.0))
    assert box.status == "optimal"
    assert np.all(box.lower <= 4.0) and np.all(box.upper >= 6.0)
    if dual_scale == 1.0:  # the true multipliers give back the tight box
        np.testing.assert_allclose(box.lower, [4.0, 4.0], atol=1e-6)
        np.testing.assert_allclose(box.upper, [6.0, 6.0], atol=1e-6)
