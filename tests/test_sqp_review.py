"""Review R2 (issue 15) of the quadratic deepest-point fast path (select/quadratic_sqp.py), of the
hint the deepest-point rule now passes, and of ``SupervisorConfig.prune_growth``.

The oracle shares no code with the engine: the deepest point of convex rows is re-solved as a
conic program by cvxpy/Clarabel (maximise s subject to xᵀAx + 2bᵀx + c + s ≤ 0 per stored row
Q̂ = [[A, b], [bᵀ, c]], A = LLᵀ by an eigen-decomposition, in the set's scaled coordinates
x = (θ − o)/d and box); Clarabel's point, clipped to the box and polished by SciPy's SLSQP,
has its minimum slack evaluated in rational arithmetic: an *achieved* value, so the optimum is
at least that. Returned points are re-checked in fractions.Fraction on the stored Q̂ and θ.
Every input is seeded.

The tests under "counterexamples" each have a minimal input and the exact expectation. The
first four found (a thin set's figure 1.3e-4 short and start-dependent, a face point one ulp
outside the box, a raising DAQP) were fixed in 688c9d5 and are plain regression tests now;
the two found next (the SQP declaring convergence where DAQP cannot resolve the remaining
gain of ~1e-11, with degenerate rows and on a sliver of four ellipses) were fixed by keeping
the SQP's answer only at a slack of at least ``quadratic.SQP_MIN_SLACK``. Still open, as a
strict xfail: the 1e-6 relative reading of claim 2 at slacks of ~1e-9, where the convex–concave
procedure's own absolute gap floor (1e-3·tol) decides.
"""

from __future__ import annotations

import warnings
from fractions import Fraction

import numpy as np
import pytest
from scipy.optimize import minimize

from unfalsified_opt import InvalidInputError, QuadraticSet, SolverBackendError, Status
from unfalsified_opt.loop import Supervisor, SupervisorConfig
from unfalsified_opt.select import quadratic_sqp
from unfalsified_opt.select.rules import make_rule
from unfalsified_opt.solution import DEFAULT_TOL
from unfalsified_opt.solvers.base import RawResult

cp = pytest.importorskip("cvxpy")

TOL = DEFAULT_TOL
PROJECT_ERRORS = (InvalidInputError, SolverBackendError)


# ------------------------------------------------------------------ the independent oracle
def _exact_slack(Q, x) -> Fraction:
    """min over rows of −φᵀQ̂φ, φ = (x, 1), in rational arithmetic."""
    phi = [Fraction(float(v)) for v in x] + [Fraction(1)]
    k = len(phi)
    worst = None
    for q in Q:
        v = sum(Fraction(float(q[a, b])) * phi[a] * phi[b] for a in range(k) for b in range(k))
        worst = v if worst is None or v > worst else worst
    return -worst


def oracle_deepest(S):
    """(upper, achieved): Clarabel's optimal s (approximate) and the exact minimum slack at
    its point clipped to the box (a value some point of the box attains)."""
    rows = S.rows().Q
    n = S.n
    lo = (S.lower - S.origin) / S.scale
    hi = (S.upper - S.origin) / S.scale
    x, s = cp.Variable(n), cp.Variable()
    cons = [x >= lo, x <= hi]
    for q in rows:
        A, b, c = q[:n, :n], q[:n, n], q[n, n]
        w, V = np.linalg.eigh(0.5 * (A + A.T))
        expr = 2 * b @ x + c + s
        if np.any(w > 0):
            expr = expr + cp.sum_squares((V * np.sqrt(np.clip(w, 0.0, None))).T @ x)
        cons.append(expr <= 0)
    problem = cp.Problem(cp.Maximize(s), cons)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            problem.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12,
                          tol_feas=1e-12, max_iter=500)
        except cp.error.SolverError:
            problem.solve(solver="CLARABEL")
    point = np.clip(x.value, lo, hi)
    achieved = _exact_slack(rows, point)
    # Clarabel stops ~1e-4 relative short on some of these rows: polish its point with SLSQP
    # on (x, s) and keep whichever attains more
    flat = rows.reshape(rows.shape[0], -1)

    def values(z):
        phi = np.append(z[:n], 1.0)
        return flat @ np.outer(phi, phi).ravel()

    def jac(z):
        phi = np.append(z[:n], 1.0)
        g = 2.0 * np.einsum("mij,j->mi", rows, phi)[:, :n]
        return np.hstack([-g, -np.ones((rows.shape[0], 1))])

    polished = minimize(lambda z: -z[n], np.append(point, float(achieved)),
                        jac=lambda z: -np.eye(n + 1)[n], method="SLSQP",
                        bounds=list(zip(lo, hi, strict=True)) + [(None, None)],
                        constraints=[{"type": "ineq", "fun": lambda z: -values(z) - z[n],
                                      "jac": jac}],
                        options={"ftol": 1e-16, "maxiter": 200})
    if np.all(np.isfinite(polished.x)):
        achieved = max(achieved, _exact_slack(rows, np.clip(polished.x[:n], lo, hi)))
    return float(s.value), float(achieved)


def exactly_certified(S, theta, tol=TOL) -> bool:
    """Every stored row ≤ tol and the box within tol·d, in rational arithmetic on θ."""
    o, d = S.origin, S.scale
    phi = [(Fraction(float(t)) - Fraction(float(a))) / Fraction(float(b))
           for t, a, b in zip(theta, o, d, strict=True)] + [Fraction(1)]
    k = len(phi)
    limit = Fraction(tol)
    for q in S.rows().Q:
        if sum(Fraction(float(q[a, b])) * phi[a] * phi[b]
               for a in range(k) for b in range(k)) > limit:
            return False
    for j in range(S.n):
        t, dj = Fraction(float(theta[j])), Fraction(float(d[j]))
        if t < Fraction(float(S.lower[j])) - limit * dj or \
                t > Fraction(float(S.upper[j])) + limit * dj:
            return False
    return True


# ------------------------------------------------------------------ seeded inputs
def random_set(seed, *, convex=True, margins=(-4.0, 0.0), empty=False, m_max=60):
    """A box (mixed scales θ₁ ∈ [5e-6, 1e4] next to [0, 1e4], unit, asymmetric, or narrow and
    far from 0) and rows around a hidden point: half-spaces, ellipsoids, rank-one (degenerate)
    rows, near duplicates, rows × 10**U(−150, 150); with ``convex=False`` also holes
    (outsides of ellipsoids) away from the point. The hidden point has slack 10**U(margins)
    on each row (in the row's own units); ``empty`` makes the first row exclude it."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 6))
    mode = int(rng.integers(0, 4))
    if mode == 0:
        lower, upper = np.zeros(n), np.full(n, 1e4)
        lower[0] = 5e-6
    elif mode == 1:
        lower, upper = -(10 ** rng.uniform(-3, 3, n)), 10 ** rng.uniform(-3, 3, n)
    elif mode == 2:
        centre = 10 ** rng.uniform(0, 6, n)
        half = centre * 10 ** rng.uniform(-3, -1, n)  # rows keep their margins
        lower, upper = centre - half, centre + half
    else:
        lower, upper = -np.ones(n), np.ones(n)
    S = QuadraticSet.box(lower, upper)
    width = upper - lower
    hidden = lower + width * rng.uniform(0.0, 1.0, n) ** rng.choice([1.0, 4.0])
    D = np.diag(1.0 / width)
    for i in range(int(rng.integers(1, m_max))):
        size = 10 ** rng.uniform(-150, 150) if rng.random() < 0.3 else 1.0
        margin = 10 ** rng.uniform(*margins) * (-1.0 if empty and i == 0 else 1.0)
        kind = int(rng.integers(0, 5 if not convex else 4))
        if kind == 0:
            g = rng.normal(size=n) / width
            S.add_halfspaces(size * g[None], np.array([size * (g @ hidden + margin)]))
            continue
        if kind == 4:  # a hole: outside an ellipsoid that misses the hidden point
            A = D @ np.diag(rng.uniform(0.5, 2.0, n)) @ D
            c0 = hidden + width * rng.uniform(0.2, 0.4, n) * rng.choice([-1.0, 1.0], n)
            r2 = 0.5 * (hidden - c0) @ A @ (hidden - c0)
            S.add_quadratic(-size * A, -size * (A @ c0), -size * (c0 @ A @ c0 - r2))
            continue
        M = rng.normal(size=(n, n))
        A = M @ M.T
        if kind == 2 and n > 1:
            v = rng.normal(size=n)
            A = np.outer(v, v)
        A = D @ A @ D
        c0 = hidden + width * rng.normal(size=n) * 10 ** rng.uniform(-3, 0)
        r2 = (hidden - c0) @ A @ (hidden - c0) + margin
        S.add_quadratic(size * A, size * (A @ c0), size * (c0 @ A @ c0 - r2))
        if kind == 3 and rng.random() < 0.5:  # a near duplicate of the same row
            S.add_quadratic(size * A * (1 + 1e-12), size * (A @ c0), size * (c0 @ A @ c0 - r2)
                            * (1 + 1e-13))
    return S


# Three ellipses in [−1, 1]² whose common part is thin (deepest normalised slack ≈ 7.74e-8):
# drawn by np.random.default_rng(30) (centres near a hidden point, slack 10**U(−8, −6) there).
THIN = (
    ([[0.12715993300001385, -0.23039235410852016], [-0.23039235410852016, 6.470697478831313]],
     [0.018993303913566996, -0.6468266097370409], -0.5382529126193373),
    ([[0.39550263501288246, 0.3628934784832605], [0.3628934784832605, 0.4361373993404051]],
     [0.1670478439678371, 0.16715097661083447], -0.2554597099730076),
    ([[0.20372244824016789, 0.43690399975645505], [0.43690399975645505, 2.8422837499602025]],
     [-0.4498038662120128, -2.6438891520928167], 1.720958942753887),
)


def thin_set():
    S = QuadraticSet.box([-1.0, -1.0], [1.0, 1.0])
    for A, B, C in THIN:
        S.add_quadratic(np.array(A), np.array(B), C)
    return S


# ================================================================== counterexamples
def test_sqp_stops_short_of_the_convex_optimum_on_a_thin_set():
    S = thin_set()
    sol = S.deepest_point()
    assert sol.status == Status.OPTIMAL and sol.certified
    _, achieved = oracle_deepest(S)
    # observed: figure 7.73962e-08, achieved by the oracle 7.74067e-08 (the old convex–concave
    # path alone: 7.74072e-08), 1.3e-4 relative short
    assert sol.figure >= achieved - 1e-6 * abs(achieved)


def test_sqp_stops_short_with_degenerate_rows():
    # n = 3, 6 rows (2 degenerate, 2 convex, 2 linear) around a hidden point of slack
    # 10**U(−10, −5) per row
    S = random_set(125, margins=(-10.0, -5.0))
    sol = S.deepest_point()
    assert sol.status == Status.OPTIMAL and sol.certified
    _, achieved = oracle_deepest(S)
    # observed: figure 1.3054907e-06; oracle 1.3055033e-06 (the procedure alone 1.3055033e-06)
    assert sol.figure >= achieved - 1e-6 * abs(achieved)


# Four ellipses in [−1, 1]² (np.random.default_rng(63), slack 10**U(−11, −8) at a hidden
# point): a convex set whose deepest normalised slack is about 3.2e-11
SLIVER = (
    ([[1.5277366136539843, 1.6409029794271603], [1.6409029794271603, 3.1208145031365917]],
     [1.9969606898189896, 2.7156456641146005], 0.15135526610426098),
    ([[2.184693422364437, -2.43766402194309], [-2.43766402194309, 3.867729611413822]],
     [2.8508585125234798, -3.6571525746881917], 3.412096992202028),
    ([[2.8610695324222557, -0.4107885906644737], [-0.4107885906644737, 0.15534179124156086]],
     [1.722556074436256, -0.24690712652769617], 1.0154166521449088),
    ([[4.319245579161315, 2.2656624734736726], [2.2656624734736726, 1.307786575085703]],
     [-0.48285306223409774, -0.3045954953951842], -0.7809863760195725),
)


def test_sqp_stops_short_on_a_sliver_of_four_ellipses():
    S = QuadraticSet.box([-1.0, -1.0], [1.0, 1.0])
    for A, B, C in SLIVER:
        S.add_quadratic(np.array(A), np.array(B), C)
    sol = S.deepest_point()
    assert sol.status == Status.OPTIMAL and sol.certified
    _, achieved = oracle_deepest(S)
    # the weakest reading of claim 2: within 1e-6 relative or the convex–concave procedure's
    # gap floor (OPTIMAL_GAP: 1e-3·tol absolute), whichever is larger
    assert sol.figure >= achieved - max(1e-6 * abs(achieved), 1e-3 * TOL)


@pytest.mark.xfail(strict=True, reason="R2: below a slack of ~1e-5 the relative claim fails "
                   "in the convex–concave procedure itself (not the SQP, which hands over there): "
                   "its optimality gap target has an absolute floor of 1e-3·tol = 1e-11, so at a "
                   "deepest slack of 1.0e-9 the figure is 4.2e-5 relative (4e-14 absolute) short")
def test_tiny_slack_figure_within_1e_6_relative():
    # n = 1, 19 convex and linear rows around a hidden point of slack 10**U(−10, −5)
    S = random_set(155, margins=(-10.0, -5.0))
    sol = S.deepest_point()
    assert sol.status == Status.OPTIMAL and sol.certified
    _, achieved = oracle_deepest(S)
    assert achieved - sol.figure <= 1e-3 * TOL  # within the procedure's own absolute floor
    # observed: figure 1.014122e-09, oracle 1.014164e-09
    assert sol.figure >= achieved - 1e-6 * abs(achieved)


def test_convex_figure_does_not_depend_on_the_start():
    S = thin_set()
    plain = S.deepest_point()
    from_corner = S.deepest_point(previous=[-1.0, -1.0])
    # observed: 7.73962e-08 without previous, 7.74081e-08 from the corner (−1, −1)
    assert from_corner.figure == pytest.approx(plain.figure, rel=1e-6)


def test_a_deepest_point_on_a_box_face_lies_inside_the_box():
    S = QuadraticSet.box([0.1], [3.0])
    S.add_halfspaces([[1.0]], [1.5])  # θ ≤ 1.5: deepest at the lower face θ = 0.1
    sol = S.deepest_point()
    assert sol.status == Status.OPTIMAL and sol.certified and exactly_certified(S, sol.theta)
    assert S.lower[0] <= sol.theta[0] <= S.upper[0]
    assert S.box_violation(sol.theta) <= 0
    Supervisor(S, sol.theta, SupervisorConfig(rule=make_rule("deepest"), empty_policy="keep"))


class _Raising:
    """DAQP's backend as it behaves when the daqp call throws (it wraps the exception)."""

    def solve(self, problem):
        raise SolverBackendError("daqp failed (injected)")


class _Failing:
    """A DAQP answer with an error flag (no point)."""

    def solve(self, problem):
        return RawResult(status=Status.SOLVER_ERROR, x=None, objective=float("nan"),
                         iterations=0, setup_time=0.0, solve_time=0.0)


def _stream_into(S, sup):
    sup.observe_quadratic(0.0, np.eye(2)[None], np.array([[0.2, 0.1]]), np.array([0.05 - 0.25]))


def test_a_raising_daqp_falls_back(monkeypatch):
    S = QuadraticSet.box([-1.0, -1.0], [1.0, 1.0])
    sup = Supervisor(S, [0.9, 0.9], SupervisorConfig(rule=make_rule("deepest"),
                                                     empty_policy="keep"))
    monkeypatch.setattr(quadratic_sqp, "get_backend", lambda name: _Raising())
    _stream_into(S, sup)  # (0.9, 0.9) is outside the new disc: an event
    assert sup.events[-1].kind == "falsified" and sup.events[-1].status == "optimal"


# ================================================================== what held
def test_a_failing_daqp_answer_falls_back(monkeypatch):
    S = QuadraticSet.box([-1.0, -1.0], [1.0, 1.0])
    sup = Supervisor(S, [0.9, 0.9], SupervisorConfig(rule=make_rule("deepest"),
                                                     empty_policy="keep"))
    monkeypatch.setattr(quadratic_sqp, "get_backend", lambda name: _Failing())
    _stream_into(S, sup)
    event = sup.events[-1]
    assert event.kind == "falsified" and event.status == "optimal"
    # the disc |θ − (0.2, 0.1)|² ≤ 0.25 normalised: its deepest point is the centre
    np.testing.assert_allclose(sup.candidate, [0.2, 0.1], atol=1e-6)
    assert exactly_certified(S, sup.candidate)


CONVEX_SEEDS = range(0, 36)


@pytest.mark.parametrize("block", range(4))
def test_convex_figure_is_the_global_optimum_and_certified_exactly(block):
    """Claims 1–3 on convex rows whose optimum has slack ≥ 1e-4 (row units) at the hidden
    point: the figure is within 1e-6 relative of what the oracle attains and never above the
    oracle's optimum; each point certifies exactly and lies in the box within tol."""
    for seed in CONVEX_SEEDS[block::4]:
        S = random_set(seed)
        sol = S.deepest_point()
        _, achieved = oracle_deepest(S)
        assert achieved > 0, seed  # the hidden point is inside: the set is not empty
        assert sol.status == Status.OPTIMAL and sol.certified, (seed, sol.status)
        assert S.certify(sol.theta).certified and S.contains(sol.theta)
        assert exactly_certified(S, sol.theta), seed
        # the figure is the slack at the solver's x; θ = o + d·x and back moves x by
        # 2eps(|o/d| + |x|) per coordinate, and |∇v| ≤ 2(1 + |x|) for ‖Q̂‖_F = 1
        x = S.to_coordinates(sol.theta)
        drift = 4 * np.finfo(float).eps * np.sqrt(S.n) * (1 + np.abs(x).max()) * (
            1 + np.abs(x).max() + np.abs(S.origin / S.scale).max()) + S.rounding_bound(sol.theta)
        assert abs(sol.figure + float(np.max(S.values(sol.theta)))) <= drift, seed
        assert sol.figure >= achieved - 1e-6 * abs(achieved), (seed, sol.figure, achieved)


@pytest.mark.parametrize("block", range(2))
def test_empty_sets_are_never_optimal_and_infeasible_means_empty(block):
    """Claim 3: an empty convex set (the hidden point excluded by 10**U(−4, 0)) is never
    returned with a point; ``infeasible`` only where the oracle's optimum is negative."""
    for seed in range(100 + block, 124, 2):
        S = random_set(seed, empty=True, m_max=30)
        sol = S.deepest_point()
        upper, _ = oracle_deepest(S)
        if sol.status == Status.INFEASIBLE:
            assert upper < 0, (seed, upper)
            assert sol.theta is None
        elif sol.ok:  # a certified point: the set must be nonempty
            assert exactly_certified(S, sol.theta), seed
            assert upper >= -1e-7, (seed, upper)


def test_one_point_sets_are_not_reported_infeasible():
    """A unit ball touching a half-space (and another ball) at a single point, in several
    units: the set is not empty, so ``infeasible`` would be false."""
    for s in (2.0**-10, 1.0, 2.0**10):
        for second in ("halfspace", "ball"):
            S = QuadraticSet.box([-2 * s, -2 * s], [3 * s, 3 * s])
            S.add_quadratic(np.eye(2), np.zeros(2), -s * s)
            if second == "halfspace":
                S.add_halfspaces([[-1.0, 0.0]], [-s])  # θ₁ ≥ s
            else:
                S.add_quadratic(np.eye(2), np.array([2 * s, 0.0]), 3 * s * s)
            sol = S.deepest_point()
            assert sol.status != Status.INFEASIBLE, (s, second, sol.message)
            if sol.certified:
                assert exactly_certified(S, sol.theta)


@pytest.mark.parametrize("seed", [3, 7, 11, 19, 23, 31])
def test_nonconvex_rows_points_certify_exactly(seed):
    """Claim 1 with holes (nonconvex rows), near duplicates and huge/tiny rows: every
    certified point is inside in rational arithmetic; ``infeasible`` never for these sets
    (the hidden point is inside every row)."""
    S = random_set(seed, convex=False)
    sol = S.deepest_point()
    assert sol.status != Status.INFEASIBLE, (seed, sol.message)
    if sol.certified:
        assert exactly_certified(S, sol.theta)
        assert S.contains(sol.theta)


def test_nonconvex_sets_never_take_the_sqp(monkeypatch):
    """d01cdc3: with a nonconvex row the convex–concave procedure answers alone (the SQP
    reached other local optima on the spacecraft), from every start."""
    from unfalsified_opt.select import quadratic as select_quadratic

    def refuse(*args, **kwargs):
        raise AssertionError("the SQP ran on a nonconvex set")

    checked = 0
    for seed in range(8):
        S = random_set(seed, convex=False)
        if "nonconvex" not in set(S.kinds()):
            continue
        with monkeypatch.context() as patch:
            patch.setattr(select_quadratic, "deepest_sqp", refuse)
            S.deepest_point()
            S.deepest_point(previous=S.upper)
        checked += 1
    assert checked >= 6


def _hints(S, sol, rng):
    m = S.n_constraints
    corner = S.upper.copy()
    corner[0] = S.lower[0]
    return {
        "none": {},
        "full range": dict(working_set=np.arange(m)),
        "stale": dict(working_set=rng.integers(-5, m + 50, size=40)),
        "duplicated": dict(working_set=np.repeat(sol.working_set, 3)),
        "empty hint": dict(working_set=np.array([], dtype=np.int64)),
        "previous at a corner": dict(previous=corner),
        "previous at the lower corner": dict(previous=S.lower),
        "previous outside the box": dict(previous=S.upper + (S.upper - S.lower)),
        "previous and its hint": dict(previous=sol.theta, working_set=sol.working_set),
    }


@pytest.mark.parametrize("block", range(3))
def test_convex_figure_does_not_depend_on_the_hint(block):
    """Claim 4 (and 6: only the project's exceptions) on the sets of the optimality test."""
    for seed in range(block, 24, 3):
        S = random_set(seed)
        base = S.deepest_point()
        rng = np.random.default_rng(seed)
        for name, kw in _hints(S, base, rng).items():
            sol = S.deepest_point(**kw)
            assert sol.status == Status.OPTIMAL, (seed, name)
            assert sol.figure == pytest.approx(base.figure, rel=1e-6), (seed, name)
            assert exactly_certified(S, sol.theta), (seed, name)


class _Recording:
    """The deepest-point rule, recording at each event the figure it returned (with the
    loop's previous point and hint) and the figure of a fresh computation (neither)."""

    name = "deepest"
    solver = None
    set_kind = "quadratic"

    def __init__(self):
        self.rule = make_rule("deepest")
        self.figures = []

    def select(self, S, previous, hint):
        sol = self.rule.select(S, previous, hint)
        self.figures.append((sol.figure, S.deepest_point().figure, hint is not None))
        return sol


@pytest.mark.parametrize("prune", [0.0, 1.5])
def test_loop_events_do_not_depend_on_the_hint(prune):
    """Claim 4 in the loop: convex rows streamed into a mixed-scale box; each event's figure
    (previous point and the last event's working set passed) is a fresh computation's."""
    S = QuadraticSet.box([5e-6, 0.0], [1e4, 1e4])
    rule = _Recording()
    sup = Supervisor(S, [9e3, 9e3], SupervisorConfig(rule=rule, empty_policy="keep",
                                                     prune_growth=prune))
    for t, kind, A, offset, radius in _mixed_stream(6, samples=80):
        if kind != "hole":
            _feed(S, sup, t, kind, A, offset, radius)
    assert len(rule.figures) >= 5 and any(hinted for _, _, hinted in rule.figures)
    for with_hint, fresh, _ in rule.figures:
        assert with_hint == pytest.approx(fresh, rel=1e-7)


@pytest.mark.parametrize("hint", [np.array([[0, 1]]), np.array([0.5, 1.0]), "rows",
                                  np.array([True, False])])
def test_malformed_hints_raise_the_projects_error(hint):
    S = random_set(5)
    with pytest.raises(InvalidInputError):
        S.deepest_point(working_set=hint)


@pytest.mark.parametrize("previous", [[np.nan], [np.inf], [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]])
def test_malformed_previous_raises_the_projects_error(previous):
    S = QuadraticSet.box([-1.0], [1.0])
    S.add_quadratic([[1.0]], [0.0], -0.25)
    with pytest.raises(InvalidInputError):
        S.deepest_point(previous=previous)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_single_row_and_corner_starts(n):
    """A single ball whose deepest point is its centre, from the box corners and from outside
    the box: the centre every time (a convex problem), certified exactly."""
    S = QuadraticSet.box(np.zeros(n), np.full(n, 1e4))
    centre = np.full(n, 2.5e3)
    centre[0] = 1e-2  # next to the θ₁ = 0 face, in a box 1e6 times wider
    S.add_quadratic(np.eye(n), centre, centre @ centre - 1e-4)
    for previous in (None, S.lower, S.upper, 2 * S.upper, -S.upper):
        sol = S.deepest_point(previous=previous)
        assert sol.status == Status.OPTIMAL and exactly_certified(S, sol.theta)
        np.testing.assert_allclose(sol.theta, centre, rtol=0, atol=1e-6)


# ------------------------------------------------------------------ claim 5: prune_growth
def _mixed_stream(seed, samples=60):
    """Shrinking ellipses around a point 40 above the θ₁ = 5e-6 face of the box
    [5e-6, 1e4] × [0, 1e4], a half-space now and then, and a hole (nonconvex row) now and
    then."""
    rng = np.random.default_rng(seed)
    centre = np.array([40.0, 4e3])
    scale = np.array([30.0, 1e4])  # axes 3e-3 and 1 of the box: convex, not degenerate
    for k in range(samples):
        radius = 2.0 * 0.95**k
        offset = centre + 0.15 * radius * scale * rng.normal(size=2)
        A = np.diag(1.0 / scale**2)[None]
        kind = "quadratic"
        if k % 9 == 4:
            kind = "hole"
        elif k % 7 == 3:
            kind = "halfspace"
        yield float(k), kind, A, offset, radius


def _feed(S, sup, t, kind, A, offset, radius):
    if kind == "halfspace":  # a face just beyond the point, normalised by the box scale
        G = np.array([[1.0 / 30.0, 1.0 / 1e4]])
        h = np.array([G[0] @ np.array([40.0, 4e3]) + 0.1 * radius])
        (sup.observe_halfspaces(t, G, h) if sup else S.add_halfspaces(G, h, t))
        return
    sign = -1.0 if kind == "hole" else 1.0
    far = offset + np.array([90.0, 5e3]) * (1.0 if kind == "hole" else 0.0)
    B = sign * (A[0] @ far)[None]
    C = np.array([sign * (far @ A[0] @ far - (0.3 if kind == "hole" else 1.0) * radius**2)])
    if sup:
        sup.observe_quadratic(t, sign * A, B, C)
    else:
        S.add_quadratic(sign * A, B, C, t)


def _probes(S, rng):
    """Points within round-off of the set's boundary at each tolerance checked (bisection on
    ``contains(·, tol)`` from the deepest point along random directions; both ends kept), the
    box corners and random points."""
    lo, hi = S.lower, S.upper
    pts = [lo + (hi - lo) * rng.uniform(size=(60, 2)), np.array([lo, hi, [lo[0], hi[1]]])]
    inside = S.deepest_point().theta
    assert inside is not None  # the stream keeps the set nonempty
    for tol in (0.0, TOL):
        for _ in range(25):
            a, b = inside, lo + (hi - lo) * rng.uniform(size=2)
            if S.contains(b, tol):
                continue
            for _ in range(70):
                mid = 0.5 * (a + b)
                if S.contains(mid, tol):
                    a = mid
                else:
                    b = mid
            pts.append(np.array([a, b]))
    return np.vstack(pts)


@pytest.mark.parametrize("seed", [1, 3])
def test_prune_growth_changes_no_contains_answer(seed):
    """Claim 5: at checkpoints along the stream (not only at its end, where the shrinking
    rows make most old ones redundant anyway) and after forgetting, the pruned set answers
    ``contains`` as an unpruned copy fed the same rows, at points on its boundary."""
    box = ([5e-6, 0.0], [1e4, 1e4])
    pruned, kept = QuadraticSet.box(*box), QuadraticSet.box(*box)
    sup = Supervisor(pruned, [9e3, 9e3], SupervisorConfig(rule=make_rule("deepest"),
                                                          empty_policy="keep",
                                                          prune_growth=1.5))
    rng = np.random.default_rng(seed)
    for t, kind, A, offset, radius in _mixed_stream(seed):
        _feed(pruned, sup, t, kind, A, offset, radius)
        _feed(kept, None, t, kind, A, offset, radius)
        if int(t) % 15 == 14:
            for theta in _probes(kept, rng):
                for tol in (0.0, 1e-12, TOL):
                    assert pruned.contains(theta, tol) == kept.contains(theta, tol), (t, tol)
    assert pruned.n_constraints < kept.n_constraints  # the option did prune
    assert len(sup.events) >= 3 and all(e.kind == "falsified" for e in sup.events)
    for t in (20.0, 45.0):  # forgetting after pruning keeps the answers too
        pruned.forget_before(t)
        kept.forget_before(t)
        for theta in _probes(kept, rng):
            assert pruned.contains(theta) == kept.contains(theta), (theta, t)


def _jumping_stream(seed, samples=90):
    """Shrinking ellipses whose centre jumps now and then (the plant changed): the old rows
    then exclude it, the set empties and the ``reset`` policy acts."""
    rng = np.random.default_rng(seed)
    centre, scale = np.array([40.0, 4e3]), np.array([30.0, 1e4])
    since = 0
    for k in range(samples):
        if rng.random() < 0.06:
            centre, since = np.array([rng.uniform(10, 200), rng.uniform(1e3, 9e3)]), k
        radius = 2.0 * 0.93 ** (k - since)
        offset = centre + 0.15 * radius * scale * rng.normal(size=2)
        A = np.diag(1.0 / scale**2)[None]
        yield float(k), A, (A[0] @ offset)[None], np.array([offset @ A[0] @ offset - radius**2])


@pytest.mark.parametrize("seed", [1])
def test_prune_growth_with_resets_matches_an_unpruned_loop(seed):
    """Claim 5 through emptiness and resets: a loop with prune_growth and one without, fed
    the same stream, take the same kinds of events, and their sets answer ``contains`` alike
    at checkpoints."""
    box = ([5e-6, 0.0], [1e4, 1e4])
    sets = QuadraticSet.box(*box), QuadraticSet.box(*box)
    loops = [Supervisor(S, [9e3, 9e3], SupervisorConfig(rule=make_rule("deepest"),
                                                        empty_policy="reset", prune_growth=g))
             for S, g in zip(sets, (1.5, 0.0), strict=True)]
    rng = np.random.default_rng(seed)
    for t, A, B, C in _jumping_stream(seed):
        for sup in loops:
            sup.observe_quadratic(t, A, B, C)
        if int(t) % 10 == 9 and sets[1].deepest_point().theta is not None:
            for theta in _probes(sets[1], rng):
                for tol in (0.0, TOL):
                    assert sets[0].contains(theta, tol) == sets[1].contains(theta, tol), t
    kinds = [[e.kind for e in sup.events] for sup in loops]
    assert kinds[0] == kinds[1] and "reset" in kinds[0]
    assert sets[0].n_constraints < sets[1].n_constraints  # the option did prune


@pytest.mark.parametrize("growth", [True, "2", float("inf"), -1.0, 1.0, 0.999, 1 + 0j,
                                    np.float64("nan")])
def test_prune_growth_refuses_bad_values(growth):
    with pytest.raises(InvalidInputError, match="prune_growth"):
        SupervisorConfig(rule=make_rule("deepest"), empty_policy="keep", prune_growth=growth)
