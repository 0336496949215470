"""The working-set loop and the polytope rules against scripted backends, emptiness proofs, thin
sets, NaN rows and option checks (issue 9 items 1, 3, 5, 6, 9)."""

from __future__ import annotations

import importlib.util
from fractions import Fraction

import numpy as np
import pytest
from scipy.optimize import linprog

from unfalsified_opt import HalfspaceSet, InvalidInputError, Status, UnknownSolverError
from unfalsified_opt.select import _working_set as ws
from unfalsified_opt.select.emptiness import farkas_bound, prove_empty
from unfalsified_opt.select.rules import ChebyshevRule, DeepProjectionRule, ProjectionRule
from unfalsified_opt.solvers import RawResult, get_backend
from unfalsified_opt.solvers.fallback import FallbackChain


class ScriptedBackend:
    """An LP backend that answers each solve with the next prepared point (or status), whatever
    the problem: the loop's refine, trust-region, fail and fallback branches on demand. (The
    tie-break QPs go to Clarabel, as for any LP-only backend.)"""

    capabilities = frozenset({"lp"})

    def __init__(self, answers, name="scripted"):
        self.name = name
        self.answers = list(answers)
        self.calls = 0

    def solve(self, problem):
        self.calls += 1
        answer = self.answers.pop(0) if self.answers else Status.SOLVER_ERROR
        if isinstance(answer, Status):
            return RawResult(answer, None, float("nan"), 1, 0.0, 0.0)
        x = np.asarray(answer, dtype=float)
        return RawResult(Status.OPTIMAL, x, float(problem.q @ x), 1, 0.0, 0.0, vertex=True)


class ClaimsInfeasible:
    """A backend that says "infeasible" to every LP (what DAQP said on zero-width slabs)."""

    name = "liar"
    capabilities = frozenset({"lp", "qp"})

    def solve(self, problem):
        return RawResult(Status.INFEASIBLE, None, float("nan"), 1, 0.0, 0.0)


def unit_interval_in_a_huge_box():
    S = HalfspaceSet.box([-1e6], [1e6])
    S.add_halfspaces([[1.0], [-1.0]], [1.0, 1.0])  # |θ| ≤ 1
    return S


def exact_violation(G, h, theta) -> Fraction:
    """max_i (gᵢᵀθ − hᵢ)/‖gᵢ‖∞ in exact rational arithmetic, on the rows as given."""
    worst = None
    for g, b in zip(G, h, strict=True):
        value = sum((Fraction(float(a)) * Fraction(float(t)) for a, t in zip(g, theta,
                                                                            strict=True)),
                    Fraction(0)) - Fraction(float(b))
        worst = value if worst is None else max(worst, value)
    return worst


# ------------------------------------------------------------------ item 1: the loop's branches
def test_a_trust_region_point_that_was_never_checked_is_not_returned():
    # σ = 2 here. Round 1 overshoots δ* = 1 (refined), round 2 lands on the trust-region edge
    # (x = 1000, not checked, trust enlarged), round 3 fails: the old loop returned θ = 2000 as
    # certified (with the overshoot 1e-6 and its absolute tolerance; the overshoot is
    # 0.1 here so that it also exceeds the relative tolerance 1e-8·L = 1e-2).
    S = unit_interval_in_a_huge_box()
    backend = ScriptedBackend([(0.0, 0.6), (1000.0, 0.0), Status.SOLVER_ERROR])
    sol = S.chebyshev_center(backend)
    assert backend.calls >= 3
    assert sol.theta is None or abs(sol.theta[0]) <= 1.0
    if sol.certified:
        assert S.contains(sol.theta) and sol.ok
    assert not (sol.ok and not S.contains(sol.theta))


def test_the_loop_returns_only_evaluated_points():
    seen = []

    def violation(x):
        seen.append(np.array(x))
        return np.array([x[0] + 0.5])  # violated by 0.5 at x = 0: refine

    backend = ScriptedBackend([(0.0,), (1000.0,), Status.SOLVER_ERROR])
    out = ws.solve(backend, q=np.array([1.0]), P=None, fixed_A=np.array([[1.0], [-1.0]]),
                   fixed_b=np.array([1e6, 1e6]), rows_A=lambda idx: np.ones((idx.size, 1)),
                   rows_b=lambda idx: np.ones(idx.size), violation=violation,
                   working_set=np.array([0]), tol=1e-8, rhs_scale=1.0)
    assert backend.calls == 3
    assert out.x is not None and any(np.array_equal(out.x, p) for p in seen)
    assert not np.array_equal(out.x, [1000.0])


def test_refinement_then_convergence_certifies_the_final_point():
    # Round 1 overshoots δ* = 1 (σ = 2 here, so the scaled δ is 0.5) and is refined; round 2
    # answers the true centre: the result is certified from that point itself.
    S = unit_interval_in_a_huge_box()
    backend = ScriptedBackend([(0.0, 0.6), (0.0, 0.5)])
    sol = S.chebyshev_center(backend, tie_break=False)
    assert backend.calls == 2
    assert sol.ok and sol.theta[0] == 0.0 and sol.figure == pytest.approx(1.0)
    assert sol.max_violation == S.certify(sol.theta).max_violation


def test_a_failing_first_backend_is_passed_over_by_the_chain():
    S = unit_interval_in_a_huge_box()
    chain = FallbackChain([ScriptedBackend([Status.SOLVER_ERROR] * 10), get_backend("clarabel")])
    sol = S.chebyshev_center(chain, tie_break=False)
    assert sol.ok and sol.solver == "clarabel" and S.contains(sol.theta)
    assert sol.figure == pytest.approx(1.0, abs=1e-7)


def test_a_wrong_point_from_the_only_backend_is_not_certified():
    S = unit_interval_in_a_huge_box()
    sol = S.chebyshev_center(ScriptedBackend([(3.0, 0.5)] * 5), tie_break=False)
    assert not sol.ok and sol.status != Status.INFEASIBLE


# ------------------------------------------------------------------ item 3: emptiness proofs
def zero_width_slab(a, p):
    S = HalfspaceSet.box([-1e3, -1e3], [1e3, 1e3])
    a = np.asarray(a, dtype=float)
    S.add_slabs([a], [float(a @ np.asarray(p, dtype=float))], [0.0])
    return S


def test_the_zero_width_slab_of_the_fuzz_gets_a_certified_point():
    S = zero_width_slab([0.88254, 0.58035], [-409.15, 160.50])
    for tie_break in (True, False):
        sol = S.chebyshev_center(tie_break=tie_break)
        assert sol.ok and S.contains(sol.theta)
        assert abs(sol.figure) <= 1e-8 * S.length_scale


def test_no_zero_width_slab_is_called_empty():
    rng = np.random.default_rng(20240917)
    answers = []
    for _ in range(300):
        S = zero_width_slab(rng.uniform(-1, 1, 2), rng.uniform(-500, 500, 2))
        sol = S.chebyshev_center()
        answers.append(sol.status)
        assert sol.status != Status.INFEASIBLE
        assert not sol.certified or S.contains(sol.theta)
    assert answers.count(Status.INFEASIBLE) == 0
    assert sum(s.has_solution for s in answers) == 300  # the old code: 103 "infeasible"


def test_an_unproven_claim_of_emptiness_is_undecided_not_infeasible():
    S = HalfspaceSet.box([-1.0], [1.0])
    S.add_halfspaces([[1.0]], [0.5])
    sol = S.chebyshev_center(ClaimsInfeasible())
    assert sol.status == Status.UNDECIDED and not sol.ok and sol.theta is None
    assert "undecided" in sol.message


def test_the_default_chain_asks_the_next_backends_when_daqp_claims_emptiness():
    S = HalfspaceSet.box([-1.0], [1.0])
    S.add_halfspaces([[1.0]], [0.5])
    sol = S.chebyshev_center(FallbackChain([ClaimsInfeasible(), get_backend("clarabel")]))
    assert sol.ok and "clarabel" in sol.solver and S.contains(sol.theta)


def test_infeasible_comes_with_a_farkas_bound_that_the_multipliers_reproduce():
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_slabs([[1.0], [1.0]], [0.0, 4.0], [1.0, 1.0])  # θ ≤ 1 and θ ≥ 3
    sol = S.chebyshev_center()
    assert sol.status == Status.INFEASIBLE and sol.theta is None
    proof = prove_empty(S, get_backend(None))
    assert proof.empty and sol.figure == pytest.approx(-proof.bound, rel=1e-9)
    assert farkas_bound(S, proof.rows, proof.multipliers) == proof.bound
    # The exact signed radius is −1 (at θ = 2): the figure is an upper bound, and close.
    assert -1.0 <= sol.figure <= -1.0 + 1e-5


def test_a_farkas_bound_from_wrong_multipliers_proves_nothing():
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_slabs([[1.0]], [0.0], [1.0])  # nonempty
    rows = np.arange(S.n_constraints)
    for y in ([1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [5.0, 0.1]):
        assert farkas_bound(S, rows, y) <= 0
    assert farkas_bound(S, rows, [0.0, 0.0]) == -np.inf
    assert np.isnan(farkas_bound(S, rows, [np.nan, 1.0]))


def test_two_hard_rows_meeting_in_a_line_are_not_empty_for_any_rule():
    S = HalfspaceSet.box([0.0, 0.0], [1.0, 1.0])
    S.add_halfspaces([[1.0, 0.0], [-1.0, 0.0]], [0.2, -0.2])  # θ₁ = 0.2
    S.add_slabs([[0.0, 1.0]], [0.5], [0.1])
    level = S.least_level()
    assert level.ok and level.theta[0] == pytest.approx(0.2, abs=1e-12)
    projected = S.project([0.9, 0.9])
    assert projected.ok and S.contains(projected.theta)
    np.testing.assert_allclose(projected.theta, [0.2, 0.6], atol=1e-9)
    assert S.chebyshev_center().ok


@pytest.mark.parametrize("width", [4e-8, 1e-12, 0.0])
def test_projection_onto_a_slab_thinner_than_the_margin(width):
    S = HalfspaceSet.box([0.0, 0.0], [1.0, 1.0])
    S.add_slabs([[1.0, 0.0]], [0.5], [width / 2])
    sol = ProjectionRule().select(S, np.array([0.9, 0.3]), None)
    assert sol.ok and S.contains(sol.theta), sol
    assert sol.theta[0] == pytest.approx(0.5, abs=width + 1e-9)


def test_projection_and_least_level_onto_inconsistent_hard_rows_prove_it():
    S = HalfspaceSet.box([-10.0], [10.0])
    S.add_halfspaces([[1.0], [-1.0]], [-1.0, -1.0])  # θ ≤ −1 and θ ≥ 1
    S.add_slabs([[1.0]], [0.0], [1.0])
    for sol in (S.least_level(), S.project([5.0])):
        assert sol.status == Status.INFEASIBLE and sol.theta is None
        assert sol.figure < 0 and "proof" in sol.message


def test_projection_far_from_the_origin_satisfies_its_row_exactly():
    # Box [1e10 − 1, 1e10 + 1] (L = 1): the rounding at |θ| = 1e10 (~1e-5) exceeds tol·L.
    offset = 1e10
    S = HalfspaceSet.box([offset - 1, offset - 1], [offset + 1, offset + 1])
    G = np.array([[1.0, 1.0]])
    h = np.array([2 * offset - 0.5])
    S.add_halfspaces(G, h)
    sol = S.project([offset + 0.9, offset + 0.9])
    assert sol.ok, sol
    norm = max(abs(Fraction(1.0)), abs(Fraction(1.0)))
    assert exact_violation(G, h, sol.theta) / norm <= Fraction(1e-8) * Fraction(S.length_scale)


def test_bounding_box_of_an_unproven_empty_claim_is_no_box():
    S = HalfspaceSet.box([-1.0], [1.0])
    S.add_halfspaces([[1.0]], [0.5])
    box = S.bounding_box(ClaimsInfeasible())
    assert box.status == "undecided" and box.lower is None
    assert S.prune(ClaimsInfeasible()) == 0 and S.n_constraints == 1


# ------------------------------------------------------------------ item 6: NaN
def test_a_nan_in_a_stored_row_is_never_certified():
    for query in ("chebyshev_center", "project", "least_level"):
        S = HalfspaceSet.box([0.0, 0.0], [1.0, 1.0])
        S.add_slabs([[1.0, 0.0]], [0.5], [0.2])
        S._G[0, 0] = np.nan
        sol = (S.project([2.0, 2.0]) if query == "project" else getattr(S, query)())
        assert not sol.ok and not sol.certified, (query, sol)
        assert sol.status != Status.INFEASIBLE


# ------------------------------------------------------------------ item 9: missing backends
def test_no_default_backend_installed_is_a_named_error(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name in ("daqp", "clarabel") else real(name, *a))
    S = HalfspaceSet.box([0.0], [1.0])
    with pytest.raises(UnknownSolverError, match="pip install daqp clarabel.*available: highs"):
        S.chebyshev_center()
    with pytest.raises(UnknownSolverError, match="available"):
        FallbackChain([])


# ------------------------------------------------------------------ options
@pytest.mark.parametrize("options, message", [
    (dict(depth_fraction=float("nan")), "depth_fraction"),
    (dict(depth_fraction=1.5), "depth_fraction"),
    (dict(depth_fraction="x"), "depth_fraction"),
    (dict(working_set="abc"), "working_set"),
    (dict(working_set=[0.5]), "working_set"),
    (dict(strategy="ful"), "unknown strategy"),
    (dict(strategy=3), "unknown strategy"),
    (dict(tol=-1.0), "tol"),
    (dict(tol=float("nan")), "tol"),
    (dict(previous=[0.5, 0.5]), "theta"),
    (dict(previous=[float("nan")]), "theta"),
    (dict(tie_break="no"), "tie_break"),
])
def test_chebyshev_options_are_validated(options, message):
    S = HalfspaceSet.box([0.0], [1.0])
    with pytest.raises(InvalidInputError, match=message):
        S.chebyshev_center(**options)


@pytest.mark.parametrize("margin", [-1.0, float("nan"), "x"])
def test_projection_margin_is_validated(margin):
    S = HalfspaceSet.box([0.0], [1.0])
    with pytest.raises(InvalidInputError, match="margin"):
        S.project([2.0], margin=margin)
    with pytest.raises(InvalidInputError, match="margin"):
        ProjectionRule(margin=margin)


def test_rule_options_are_validated_when_the_rule_is_built():
    with pytest.raises(InvalidInputError, match="unknown strategy"):
        ChebyshevRule(strategy="working-set")
    with pytest.raises(InvalidInputError, match="depth"):
        DeepProjectionRule(depth=float("nan"))


def test_least_level_and_bounding_box_options_are_validated():
    S = HalfspaceSet.box([0.0], [1.0])
    with pytest.raises(InvalidInputError, match="tol"):
        S.least_level(tol=-1.0)
    with pytest.raises(InvalidInputError, match="theta"):
        S.least_level(previous=[1.0, 2.0])
    with pytest.raises(InvalidInputError, match="enlarge"):
        S.bounding_box(enlarge=float("nan"))


def test_the_farkas_figure_bounds_the_exact_signed_radius():
    """An independent LP (HiGHS via SciPy on the rows as given) gives the exact signed radius;
    the rule's figure must be an upper bound on it for random empty sets."""
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(20):
        S = HalfspaceSet.box([-5.0, -5.0], [5.0, 5.0])
        a = rng.normal(size=(2, 2))
        S.add_slabs(a[:1], [0.0], [0.3])
        S.add_slabs(a[:1], [float(rng.uniform(1.0, 3.0) * np.linalg.norm(a[0]))], [0.3])
        sol = S.chebyshev_center(tie_break=False)
        if sol.status != Status.INFEASIBLE:
            continue
        rows = S.rows()
        G, h = rows.G, rows.rhs(S.level)
        A = np.vstack([np.hstack([G, np.ones((G.shape[0], 1))]),
                       np.hstack([np.eye(2), np.ones((2, 1))]),
                       np.hstack([-np.eye(2), np.ones((2, 1))])])
        b = np.concatenate([h, S.upper, -S.lower])
        res = linprog([0, 0, -1], A_ub=A, b_ub=b, bounds=(None, None), method="highs")
        assert res.status == 0
        assert -res.fun <= sol.figure + 1e-9 and sol.figure < 0
        checked += 1
    assert checked >= 5
