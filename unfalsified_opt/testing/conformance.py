"""Conformance kit: every solver backend through the same checks on problems with known answers.

``conformance_cases()`` yields one named case per (backend, check) for every installed backend;
``tests/test_conformance.py`` runs them all with one parametrised test (scikit-learn style).
A check raises :class:`ConformanceFailure` (an ``AssertionError``) saying what was wrong.

A backend that differs for a documented reason is listed in ``KNOWN_DIFFERENCES``; the test then
asserts that the check still fails *honestly* (a non-solution status, never a wrong certified
answer), so a difference that goes away, or turns into a wrong answer, is noticed.

Problems (all in the θ-space of a ``HalfspaceSet``): a box, corner simplices in 2 and 3 dimensions,
a degenerate square (repeated rows, more active rows than variables at the centre), a thin slab
(radius 5e-5 in a box of 10), disjoint slabs (empty at level 1, least level 2; every "infeasible"
must carry a negative figure that a Farkas bound recomputed by the kit reproduces), and, for
QP-capable backends, projections with known nearest points (including a narrow wedge far outside the
engine's trust region), and for SOCP-capable backends intersections of discs and ellipses (largest
inscribed ball with a known centre and radius, and a disjoint pair that must be reported
infeasible).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..select.emptiness import farkas_bound, prove_empty
from ..sets.halfspace import HalfspaceSet
from ..solution import Status
from ..solvers import ConvexProblem, WarmStart, available_solvers, get_backend


class ConformanceFailure(AssertionError):
    """A backend gave a wrong or missing answer on a problem with a known one."""


@dataclass(frozen=True)
class KnownProblem:
    name: str
    build: Callable[[], HalfspaceSet]
    radius: float | None
    """The Chebyshev radius δ* (None for an empty set)."""
    centre: tuple[float, ...] | None = None
    """The centre when it is unique."""


def _box() -> HalfspaceSet:
    return HalfspaceSet.box([0.0, 0.0], [2.0, 2.0])


def _simplex(n: int) -> Callable[[], HalfspaceSet]:
    def build():
        S = HalfspaceSet.box(np.zeros(n), np.ones(n))
        S.add_halfspaces(np.ones((1, n)), [1.0])
        return S
    return build


def _degenerate() -> HalfspaceSet:
    S = HalfspaceSet.box([0.0, 0.0], [2.0, 2.0])
    rows = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [1.0, 1.0], [1.0, -1.0]])
    S.add_halfspaces(rows, [2.0, 2.0, 2.0, 0.0, 4.0, 2.0])  # repeats; x+y ≤ 4, x−y ≤ 2 touch
    return S


def _thin() -> HalfspaceSet:
    S = HalfspaceSet.box([0.0, 0.0], [10.0, 10.0])
    S.add_slabs([[0.0, 1.0]], [5e-5], [5e-5])  # 0 ≤ θ₂ ≤ 1e-4
    return S


def _narrow_wedge(e: float = 1e-4) -> HalfspaceSet:
    """{θ₁ ≥ 100, |θ₂| ≤ e(θ₁ − 100)} in [−1000, 1000]²: seen from the origin its rows are
    violated by only ~100e, yet the set is 100 away (beyond the engine's trust region)."""
    S = HalfspaceSet.box([-1000.0, -1000.0], [1000.0, 1000.0])
    S.add_halfspaces([[-e, 1.0], [-e, -1.0]], [-100 * e, -100 * e])
    return S


def _disjoint() -> HalfspaceSet:
    S = HalfspaceSet.box([-10.0, -10.0], [10.0, 10.0])
    S.add_slabs([[1.0, 0.0], [1.0, 0.0]], [1.0, 3.0], [0.5, 0.5])
    return S


PROBLEMS = (
    KnownProblem("box", _box, 1.0, (1.0, 1.0)),
    KnownProblem("simplex2", _simplex(2), 1.0 / (2.0 + math.sqrt(2.0)),
                 (1.0 / (2.0 + math.sqrt(2.0)),) * 2),
    KnownProblem("simplex3", _simplex(3), 1.0 / (3.0 + math.sqrt(3.0)),
                 (1.0 / (3.0 + math.sqrt(3.0)),) * 3),
    KnownProblem("degenerate_square", _degenerate, 1.0, (1.0, 1.0)),
    KnownProblem("thin_slab", _thin, 5e-5),
    KnownProblem("disjoint_slabs", _disjoint, None),
)

PROJECTIONS = (
    # (name, set, point, nearest point of the set shrunk by the margin 1e-7 used, tolerance)
    ("box_corner", _box, (3.0, 3.0), (2.0 - 1e-7, 2.0 - 1e-7), 1e-7),
    ("simplex_face", _simplex(2), (1.0, 1.0), (0.5 - 1e-7 / math.sqrt(2.0),) * 2, 1e-7),
    ("thin_slab", _thin, (5.0, 1.0), (5.0, 1e-4 - 1e-7), 1e-7),
    ("narrow_wedge", _narrow_wedge, (0.0, 0.0), (100 + 1e-7 * math.sqrt(1 + 1e-8) / 1e-4, 0.0),
     1e-6),
)

RADIUS_RTOL = 1e-6
RADIUS_ATOL = 1e-9
"""The radius must match δ* within 1e-6 relative or 1e-9 absolute (θ units), whichever is
larger. The absolute floor matters only for the thin slab (δ* = 5e-5): the subproblems are
solved in coordinates scaled by the slacks at the start point (≈ 5 there), and the solvers'
tolerances (1e-9) are relative to that scale. Certification itself uses 1e-8."""


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise ConformanceFailure(message)


def _ok(sol, what: str) -> None:
    _check(sol.status.has_solution and sol.ok,
           f"{what}: expected a certified solution, got {sol.status} ({sol.message}) "
           f"from {sol.solver}")


# ------------------------------------------------------------------------------------- checks
def check_chebyshev_radius(backend) -> None:
    """δ* within 1e-6 relative on every non-empty problem (no tie-break), the centre where it
    is unique, and a certified point."""
    for p in PROBLEMS:
        if p.radius is None:
            continue
        sol = p.build().chebyshev_center(backend, tie_break=False)
        _ok(sol, p.name)
        _check(abs(sol.figure - p.radius) <= max(RADIUS_RTOL * p.radius, RADIUS_ATOL),
               f"{p.name}: radius {sol.figure!r}, expected {p.radius!r}")
        if p.centre is not None:
            _check(np.allclose(sol.theta, p.centre, rtol=0, atol=1e-6 * max(1.0, p.radius)),
                   f"{p.name}: centre {sol.theta}, expected {p.centre}")


def check_tie_break_depth(backend) -> None:
    """With the tie-break the point keeps at least (1 − 1e-3) of δ* and is certified."""
    for p in PROBLEMS:
        if p.radius is None:
            continue
        sol = p.build().chebyshev_center(backend, previous=None)
        _ok(sol, p.name)
        _check((1 - 1e-3) * p.radius * (1 - RADIUS_RTOL) <= sol.figure
               <= p.radius * (1 + RADIUS_RTOL), f"{p.name}: tie-broken radius {sol.figure!r}")


DISJOINT_RADIUS = -0.5
"""The signed Chebyshev radius of the disjoint slabs (θ₁ ≤ 1.5 and θ₁ ≥ 2.5: −0.5 at θ₁ = 2)."""


def _check_proven_empty(sol, S, backend, rows, what: str) -> None:
    """"infeasible" with a negative figure that an LP-dual (Farkas) bound reproduces: the kit
    solves the phase-I LP itself and recomputes the bound from the multipliers in NumPy."""
    _check(sol.status == Status.INFEASIBLE and sol.theta is None and sol.figure < 0,
           f"{what}: expected infeasible with a negative figure, got {sol.status} "
           f"figure={sol.figure}")
    proof = prove_empty(S, backend, rows)
    _check(proof.empty and farkas_bound(S, proof.rows, proof.multipliers) == proof.bound > 0,
           f"{what}: the kit's own phase-I LP gives no proof (bound {proof.bound})")
    _check(math.isclose(sol.figure, -proof.bound, rel_tol=1e-6, abs_tol=1e-9),
           f"{what}: figure {sol.figure} is not the proven bound {-proof.bound}")


def check_infeasible_status(backend) -> None:
    """An empty set is the status ``infeasible`` with a negative figure that a Farkas bound
    reproduces, not a point, for the centre and the projection; the figure of the centre is an
    upper bound on the exact signed radius (−0.5); the least level is found instead (2), and
    inconsistent hard rows are a proven ``infeasible`` least level."""
    S = _disjoint()
    sol = S.chebyshev_center(backend, tie_break=False)
    _check_proven_empty(sol, S, backend, None, "disjoint slabs, centre")
    _check(DISJOINT_RADIUS <= sol.figure, f"figure {sol.figure} is below the exact signed "
           f"radius {DISJOINT_RADIUS}: not an upper bound")
    if "qp" in backend.capabilities:
        _check_proven_empty(S.project([2.0, 0.0], backend), S, backend, None,
                            "disjoint slabs, projection")
    hard = HalfspaceSet.box([-10.0], [10.0])
    hard.add_halfspaces([[1.0], [-1.0]], [-1.0, -1.0])  # θ ≤ −1 and θ ≥ 1
    hard.add_slabs([[1.0]], [0.0], [1.0])
    _check_proven_empty(hard.least_level(backend), hard, backend,
                        hard.rows().w <= 0, "inconsistent hard rows, least level")
    least = S.least_level(backend)
    _ok(least, "least level of the disjoint slabs")
    _check(abs(least.figure - 2.0) <= 1e-6, f"least level {least.figure}, expected 2")
    raw = _lp_backend(backend).solve(ConvexProblem(q=np.zeros(1), A=np.array([[1.0], [-1.0]]),
                                                   b=np.array([-1.0, -1.0])))
    _check(raw.status == Status.INFEASIBLE and raw.x is None,
           f"raw infeasible LP: status {raw.status}")


def check_projection(backend) -> None:
    """Projections (QP) land on the known nearest point, certified."""
    for name, build, point, nearest, atol in PROJECTIONS:
        sol = build().project(point, backend)
        _ok(sol, f"projection {name}")
        _check(np.allclose(sol.theta, nearest, rtol=0, atol=atol),
               f"projection {name}: {sol.theta}, expected {nearest}")


def check_raw_lp_answer_and_duals(backend) -> None:
    """The LP min −x₁ − x₂ over the square [0,1]² with x₁+x₂ ≤ 1.5: value −1.5, multipliers
    y ≥ 0 with q + Aᵀy = 0 (used by the proven bounding box)."""
    problem = _square_lp()
    raw = _lp_backend(backend).solve(problem)
    _check(raw.status == Status.OPTIMAL and raw.x is not None, f"status {raw.status}")
    _check(abs(float(problem.q @ raw.x) + 1.5) <= 1e-7, f"objective {problem.q @ raw.x}")
    _check(float(np.max(problem.A @ raw.x - problem.b)) <= 1e-7, "point violates a row")
    if raw.duals is not None:
        _check(float(np.min(raw.duals)) >= -1e-7, f"negative multiplier {raw.duals}")
        _check(np.allclose(problem.q + problem.A.T @ raw.duals, 0.0, atol=1e-6),
               "multipliers do not satisfy q + Aᵀy = 0")


def check_timings(backend) -> None:
    """Setup and solve times and the iteration count are non-negative and finite."""
    for problem in (_square_lp(), _square_qp()):
        target = _lp_backend(backend) if problem.P is None else _qp_backend(backend)
        raw = target.solve(problem)
        for field in ("setup_time", "solve_time"):
            value = getattr(raw, field)
            _check(math.isfinite(value) and value >= 0.0, f"{problem.kind} {field} = {value}")
        _check(raw.iterations >= 0, f"{problem.kind} iterations = {raw.iterations}")
    sol = _box().chebyshev_center(backend)
    _check(sol.setup_time >= 0 and sol.solve_time >= 0 and sol.total_time >= 0,
           "negative time in the Solution")


def check_warm_start_reproduces_cold(backend) -> None:
    """For warm-start backends: the square LP/QP grown by rows and re-solved from the previous
    answer gives the cold answer of the grown problem (and a reused state is not trusted)."""
    if "warm_start" not in backend.capabilities:
        return
    kinds = [k for k in ("lp", "qp") if k in backend.capabilities]
    for kind in kinds:
        small, grown, row_map = _growing_pair(kind)
        first = backend.solve(small)
        _check(first.status == Status.OPTIMAL, f"{kind} small: {first.status}")
        warm = WarmStart(x=first.x, row_map=row_map, duals=first.duals, state=first.state)
        again = backend.solve(grown, warm=warm)
        cold = backend.solve(grown)
        _check(again.status == Status.OPTIMAL and cold.status == Status.OPTIMAL,
               f"{kind} grown: warm {again.status}, cold {cold.status}")
        _check(np.allclose(again.x, cold.x, rtol=0, atol=1e-6),
               f"{kind}: warm {again.x} differs from cold {cold.x}")
        reused = backend.solve(grown, warm=warm)  # the same state twice: must still be right
        _check(reused.status == Status.OPTIMAL and np.allclose(reused.x, cold.x, atol=1e-6),
               f"{kind}: re-used warm state gave {reused.status} {reused.x}")


def _inscribed_ball(discs) -> ConvexProblem:
    """max δ s.t. the ball (x, δ) lies in every ellipse {‖D(x − c)‖ ≤ 1} with ‖D‖₂ = 1, i.e.
    ‖D(x − c)‖ ≤ 1 − δ: one second-order cone (1 − δ, D(x − c)) per ellipse; δ ≤ 10."""
    cones = []
    for D, c in discs:
        D, c = np.asarray(D, float), np.asarray(c, float)
        F = np.zeros((3, 3))
        F[0, 2] = 1.0  # s₀ = 1 − δ
        F[1:, :2] = -D  # s₁: = D(x − c) = −(−D)x − Dc
        cones.append((F, np.concatenate([[1.0], -D @ c])))
    return ConvexProblem(q=np.array([0.0, 0.0, -1.0]), A=np.array([[0.0, 0.0, 1.0]]),
                         b=np.array([10.0]), cones=tuple(cones))


def check_second_order_cones(backend) -> None:
    """Ellipse and disc intersections: the lens of two unit discs at (±0.5, 0) holds a ball of
    radius 0.5 at the origin; the ellipses x²/4 + y² ≤ 1 and x² + y²/4 ≤ 1 hold one of radius 1
    there; two discs of radius 0.5 at (±2, 0) have no common point (infeasible)."""
    lens = _inscribed_ball([(np.eye(2), [0.5, 0.0]), (np.eye(2), [-0.5, 0.0])])
    ellipses = _inscribed_ball([(np.diag([0.5, 1.0]), [0.0, 0.0]),
                                (np.diag([1.0, 0.5]), [0.0, 0.0])])
    for name, problem, radius in (("lens", lens, 0.5), ("ellipses", ellipses, 1.0)):
        raw = backend.solve(problem)
        _check(raw.status == Status.OPTIMAL and raw.x is not None, f"{name}: {raw.status}")
        _check(np.allclose(raw.x, [0.0, 0.0, radius], atol=1e-6),
               f"{name}: {raw.x}, expected centre (0, 0) and radius {radius}")
    disjoint = _inscribed_ball([(np.eye(2), [2.0, 0.0]), (np.eye(2), [-2.0, 0.0])])
    disjoint = ConvexProblem(q=np.zeros(3), A=np.array([[0.0, 0.0, -1.0]]),
                             b=np.array([-0.5]), cones=disjoint.cones)  # δ ≥ 0.5: radius-½ discs
    raw = backend.solve(disjoint)
    _check(raw.status == Status.INFEASIBLE and raw.x is None,
           f"disjoint discs: status {raw.status}")


CHECKS = {
    "chebyshev_radius": check_chebyshev_radius,
    "tie_break_depth": check_tie_break_depth,
    "infeasible_status": check_infeasible_status,
    "projection": check_projection,
    "raw_lp_answer_and_duals": check_raw_lp_answer_and_duals,
    "timings": check_timings,
    "warm_start_reproduces_cold": check_warm_start_reproduces_cold,
    "second_order_cones": check_second_order_cones,
}

KNOWN_DIFFERENCES: dict[tuple[str, str], str] = {
    ("osqp", "projection"): (
        "On the narrow wedge (half-angle 1e-4, 100 beyond the trust region) ADMM reports the "
        "trust-clipped subproblem and then the enlarged, feasible one as 'primal infeasible "
        "inaccurate' (its iterates diverge to ~1e9): the backend returns solver_error, never a "
        "point, and the registry's 'osqp' hands the problem to Clarabel."),
}
"""(backend, check) → why the bare backend is expected to fail that check honestly."""


# ------------------------------------------------------------------------------- backends
def conformance_backends() -> dict[str, Callable[[], object]]:
    """Every installed backend, bare (no fallback), by registry name."""
    factories: dict[str, Callable[[], object]] = {}
    for name in available_solvers():
        if name == "osqp":
            from ..solvers.osqp_ import OsqpBackend

            factories[name] = OsqpBackend
        else:
            factories[name] = lambda name=name: get_backend(name)
    return factories


def conformance_cases() -> list[tuple[str, str, Callable[[object], None], str | None]]:
    """(case id, backend name, check, known difference or None) for every backend × check.
    Checks that do not apply to a backend (projection on an LP-only one) are left out."""
    cases = []
    for backend_name, factory in conformance_backends().items():
        capabilities = factory().capabilities
        for check_name, check in CHECKS.items():
            if check_name == "projection" and "qp" not in capabilities:
                continue
            if check_name == "warm_start_reproduces_cold" and "warm_start" not in capabilities:
                continue
            if check_name == "second_order_cones" and "socp" not in capabilities:
                continue
            cases.append((f"{backend_name}-{check_name}", backend_name, check,
                          KNOWN_DIFFERENCES.get((backend_name, check_name))))
    return cases


def run_case(backend_name: str, check) -> None:
    check(conformance_backends()[backend_name]())


# ------------------------------------------------------------------------------- helpers
def _lp_backend(backend):
    return backend if "lp" in backend.capabilities else get_backend(None)


def _qp_backend(backend):
    return backend if "qp" in backend.capabilities else get_backend("clarabel")


def _square_lp() -> ConvexProblem:
    A = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 1.0]])
    return ConvexProblem(q=np.array([-1.0, -1.0]), A=A, b=np.array([1.0, 1.0, 0.0, 0.0, 1.5]))


def _square_qp() -> ConvexProblem:
    lp = _square_lp()
    return ConvexProblem(q=np.array([-2.0, -1.0]), A=lp.A, b=lp.b, P=np.eye(2))


def _growing_pair(kind: str):
    """A problem, the same problem with two rows inserted (the working set grows in sorted
    order, so new rows land in the middle), and the row map between them."""
    base = _square_lp() if kind == "lp" else _square_qp()
    A_small, b_small = base.A[:4], base.b[:4]
    extra_A = np.array([[1.0, 1.0], [1.0, 2.0]])
    extra_b = np.array([1.5, 2.0])
    A = np.vstack([A_small[:2], extra_A[:1], A_small[2:], extra_A[1:]])
    b = np.concatenate([b_small[:2], extra_b[:1], b_small[2:], extra_b[1:]])
    row_map = np.array([0, 1, -1, 2, 3, -1])
    return (ConvexProblem(q=base.q, A=A_small, b=b_small, P=base.P),
            ConvexProblem(q=base.q, A=A, b=b, P=base.P), row_map)
