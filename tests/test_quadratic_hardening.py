"""QuadraticSet hardening (issue 9): each test is a reproduction of a defect found by review.

Items: 2 (normalisation overflow/underflow), 5 (centred coordinates), certification with a
rounding bound, 3 (emptiness only with an S-lemma proof), 10 (the convex deepest point is global
from any start, checked against cvxpy), 4 (prune then forget), 7 (load validates its file),
11 (numeric options validated).
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from unfalsified_opt import InvalidInputError, QuadraticSet, SolverBackendError, Status
from unfalsified_opt.select import quadratic as select_quadratic

DATA = __import__("pathlib").Path(__file__).parent / "data"


def ball(centre, radius):
    c = np.atleast_1d(np.asarray(centre, dtype=float))
    return np.eye(c.size), c, float(c @ c - radius**2)


# ---------------------------------------------------------------------- item 2
@pytest.mark.parametrize("size", [1e200, 1e-170, 1e-300, 1e300])
def test_badly_scaled_empty_row_is_stored_and_proven_empty(size):
    # θ² + 1 ≤ 0 times `size`: before, the norm overflowed (1e200 → zero row) or underflowed
    # (1e-170 → kept unnormalised, value ≈ 0) and deepest_point said ok at θ = 0
    S = QuadraticSet.box([-1.0], [1.0])
    S.add_quadratic([[size]], [0.0], size)
    assert np.linalg.norm(S.rows().Q[0]) == pytest.approx(1.0, rel=1e-15)
    assert not S.contains([0.0])
    result = S.deepest_point()
    assert result.status == Status.INFEASIBLE and not result.ok and result.theta is None
    assert S.is_empty()


def test_badly_scaled_linear_row_keeps_its_meaning():
    S = QuadraticSet.box([-2.0, -2.0], [2.0, 2.0])
    S.add_halfspaces([[1e200, 0.0]], [-1e200])  # θ₁ ≤ −1
    S.add_halfspaces([[0.0, 1e-170]], [-1e-170])  # θ₂ ≤ −1
    assert not S.contains([0.0, -1.5]) and not S.contains([-1.5, 0.0])
    assert S.contains([-1.5, -1.5])
    result = S.deepest_point()
    assert result.ok and np.all(result.theta < -1.0)


def test_row_that_cannot_be_represented_is_refused_by_index():
    S = QuadraticSet.box([-1e200], [1e200])  # d = 1e200: d² overflows
    S.add_quadratic([[0.0]], [1.0], 0.0)  # a linear row in quadratic form is still fine
    with pytest.raises(InvalidInputError, match="row 1 of this update"):
        S.add_quadratic(np.stack([np.zeros((1, 1)), np.ones((1, 1))]), [[1.0], [0.0]],
                        [0.0, -1.0])
    assert S.n_constraints == 1


def test_exactly_zero_row_holds_everywhere_and_is_kept():
    S = QuadraticSet.box([-1.0], [1.0])
    S.add_quadratic([[0.0]], [0.0], 0.0)
    assert S.n_constraints == 1 and S.describe_row(0)[2] == 1.0
    assert S.values([0.3])[0] == 0.0 and S.contains([0.3])
    assert S.deepest_point().ok


# ---------------------------------------------------------------------- item 5: origin
def test_far_box_is_centred_and_a_point_outside_the_ball_is_outside():
    # before: normalised in θ/d, the constant term ≈ 1e8 swamped the row and 9999.5, 0.9 outside
    # the ball of radius 0.1 around 1e4 + 0.5, was contained
    S = QuadraticSet.box([1e4 - 1], [1e4 + 1])
    np.testing.assert_array_equal(S.origin, [1e4])
    S.add_quadratic(*ball([1e4 + 0.5], 0.1))
    assert not S.contains([9999.5])
    assert S.contains([1e4 + 0.5]) and S.contains([1e4 + 0.59]) and not S.contains([1e4 + 0.61])
    result = S.deepest_point()
    assert result.ok and result.theta[0] == pytest.approx(1e4 + 0.5, abs=1e-9)


def test_origin_rule_and_override():
    spacecraft = QuadraticSet.box([5e-6, 0.0], [1e4, 1e4])
    np.testing.assert_array_equal(spacecraft.origin, [0.0, 0.0])
    S = QuadraticSet.box([3.0, -5.0, 10.0], [4.0, -4.5, 30.0])
    # [3, 4]: 3 from 0, width 1 → centre; [−5, −4.5]: 4.5 from 0, width 0.5 → centre;
    # [10, 30]: 10 from 0, width 20 → 0
    np.testing.assert_array_equal(S.origin, [3.5, -4.75, 0.0])
    chosen = QuadraticSet.box([3.0], [4.0], origin=[0.0])
    np.testing.assert_array_equal(chosen.origin, [0.0])
    with pytest.raises(InvalidInputError, match="origin"):
        QuadraticSet.box([3.0], [4.0], origin=[np.nan])


def test_saved_origin_round_trips_and_version_1_files_load_with_origin_0(tmp_path):
    S = QuadraticSet.box([1e4 - 1], [1e4 + 1], origin=[1e4 + 0.25])
    S.add_quadratic(*ball([1e4 + 0.5], 0.1), t=1.0)
    S.save(tmp_path / "s.npz")
    back = QuadraticSet.load(tmp_path / "s.npz")
    np.testing.assert_array_equal(back.origin, S.origin)
    np.testing.assert_array_equal(back.rows().Q, S.rows().Q)
    old = QuadraticSet.load(DATA / "spacecraft_nonconvex_event.npz")  # written by version 1
    np.testing.assert_array_equal(old.origin, [0.0, 0.0])
    with np.load(DATA / "spacecraft_nonconvex_event.npz") as data:
        assert json.loads(str(data["header"]))["version"] == 1


# ---------------------------------------------------------------------- certification
def test_certify_is_nan_safe_and_implies_contains():
    S = QuadraticSet.box([-2.0, -2.0], [2.0, 2.0])
    S.add_quadratic(*ball([0.0, 0.0], 1.0))
    bad = S.certify([np.nan, 0.0])
    assert not bad.certified and np.isnan(bad.max_violation)
    inside = S.certify([0.5, 0.0])
    assert inside.certified and inside.max_violation == 0.0
    np.testing.assert_allclose(inside.slack, -S.values([0.5, 0.0]))
    on = S.certify([1.0, 0.0])
    assert on.certified and 0 < on.max_violation <= S.rounding_bound([1.0, 0.0])
    rng = np.random.default_rng(5)
    for theta in rng.uniform(-2.2, 2.2, size=(300, 2)):
        if S.certify(theta, tol=1e-3).certified:
            assert S.contains(theta, tol=1e-3)


def test_every_returned_point_is_certified_by_certify_on_that_point():
    S = QuadraticSet.box([-3.0, -3.0], [3.0, 3.0])
    S.add_quadratic(*ball([0.5, 0.0], 1.0))
    S.add_quadratic(-np.eye(2), [0.0, 0.0], 0.25)  # outside the disc of radius 0.5
    for result in (S.deepest_point(), S.deepest_point(previous=[2.0, 2.0]),
                   S.project([2.5, 2.5]), S.project([2.5, 2.5], margin=1e-3)):
        assert result.ok
        check = S.certify(result.theta)
        assert check.certified and result.max_violation == check.max_violation


# ---------------------------------------------------------------------- item 3: emptiness
def test_infeasible_needs_an_s_lemma_proof(monkeypatch):
    S = QuadraticSet.box([-10.0, -10.0], [10.0, 10.0])
    S.add_quadratic(*ball([2.0, 0.0], 1.0))
    S.add_quadratic(*ball([-2.0, 0.0], 1.0))
    assert S.deepest_point().status == Status.INFEASIBLE
    # without a verified certificate (no SDP solver, or it failed) the barrier's gap estimate
    # used to decide "infeasible"; now it is undecided, and is_empty does not answer
    monkeypatch.setattr(select_quadratic, "_emptiness_proof", lambda S, ws: None)
    result = S.deepest_point()
    assert result.status == Status.UNDECIDED and result.theta is None and not result.ok
    projected = S.project([5.0, 5.0])
    assert projected.status == Status.UNDECIDED and projected.theta is None
    with pytest.raises(SolverBackendError, match="undecided"):
        S.is_empty()


def test_thin_nonempty_set_is_never_called_infeasible():
    # a slab of width 2e-9 (relative): nonempty with a point of slack about 0
    S = QuadraticSet.box([-1.0, -1.0], [1.0, 1.0])
    S.add_halfspaces([[1.0, 0.0], [-1.0, 0.0]], [0.2 + 1e-9, -0.2 + 1e-9])
    result = S.deepest_point()
    assert result.status != Status.INFEASIBLE
    assert result.ok and abs(result.theta[0] - 0.2) <= 2e-9


# ---------------------------------------------------------------------- item 10: global optimum
def test_boundary_start_reaches_the_global_deepest_point_without_warnings():
    Q = QuadraticSet.box([5e-6, 0], [1e4, 1e4])
    A = np.diag([1, .01])
    B = np.array([1., 50])
    Q.add_quadratic(A, B, B @ np.linalg.solve(A, B) - 1)
    reference = Q.deepest_point()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = Q.deepest_point(previous=[1.0, 4990.0])  # on the ellipse's boundary
    assert result.ok
    np.testing.assert_allclose(result.theta, [1.0, 5000.0], rtol=1e-4)
    assert result.figure == pytest.approx(reference.figure, rel=1e-6)


def _oracle_deepest_slack(S):
    """max s s.t. every stored row's value + s ≤ 0 and the box, by cvxpy (Clarabel): (the
    solver's value, the minimum slack evaluated at the solver's point)."""
    cp = pytest.importorskip("cvxpy")
    rows = S.rows()
    n = S.n
    lo, hi = S.to_coordinates(S.lower), S.to_coordinates(S.upper)
    x, s = cp.Variable(n), cp.Variable()
    cons = [x >= lo, x <= hi]
    for Q in rows.Q:
        A = 0.5 * (Q[:n, :n] + Q[:n, :n].T)
        cons.append(cp.quad_form(x, cp.psd_wrap(A)) + 2 * Q[:n, n] @ x + Q[n, n] + s <= 0)
    problem = cp.Problem(cp.Maximize(s), cons)
    with warnings.catch_warnings():  # the tight tolerances can end "inaccurate": accepted below
        warnings.filterwarnings("ignore", message="Solution may be inaccurate")
        problem.solve(solver="CLARABEL", tol_gap_abs=1e-13, tol_gap_rel=1e-11, tol_feas=1e-11)
    assert problem.status in ("optimal", "optimal_inaccurate")
    return float(s.value), -float(np.max(S.values(S.from_coordinates(x.value))))


def _assert_global(figure, oracle):
    """Our figure is the minimum slack at a point: at least the oracle's point's, at most the
    oracle's bound (both up to the oracle's accuracy)."""
    claimed, achieved = oracle
    assert figure >= achieved - 1e-6 * abs(achieved) - 1e-13
    assert figure <= claimed + 1e-6 * abs(claimed) + 1e-13


def test_convex_deepest_point_matches_an_independent_solver_from_any_start():
    rng = np.random.default_rng(20260916)
    checked = 0
    for trial in range(25):
        n = int(rng.integers(1, 4))
        half = 10.0 ** rng.uniform(-2, 3, size=n)
        centre_box = rng.uniform(-1, 1, size=n) * 10.0 ** rng.uniform(0, 4)
        S = QuadraticSet.box(centre_box - half, centre_box + half)
        point = centre_box + rng.uniform(-0.5, 0.5, size=n) * half
        for _ in range(int(rng.integers(1, 4))):
            M = rng.normal(size=(n, n)) / half
            A = M @ M.T + np.diag(rng.uniform(0.05, 1.0, size=n) / half**2)
            c = point + rng.uniform(-0.1, 0.1, size=n) * half
            level = (point - c) @ A @ (point - c) + rng.uniform(0.5, 2.0)
            S.add_quadratic(A, A @ c, c @ A @ c - level)
        oracle = _oracle_deepest_slack(S)
        assert np.max(S.values(point)) < 0  # the rows share `point` strictly inside
        boundary = S.project(centre_box + 2 * half * rng.choice([-1, 1], size=n)).theta
        starts = [None, S.lower + rng.uniform(0.01, 0.99, size=n) * (S.upper - S.lower),
                  boundary]
        for previous in starts:
            result = S.deepest_point(previous=previous)
            assert result.ok, (trial, previous, result)
            _assert_global(result.figure, oracle)
            checked += 1
    assert checked == 75


def test_single_3d_ellipsoid_from_its_projection():
    rng = np.random.default_rng(3)
    for _ in range(5):
        S = QuadraticSet.box(-10 * np.ones(3), 10 * np.ones(3))
        M = rng.normal(size=(3, 3))
        A = M @ M.T + 0.1 * np.eye(3)
        c = rng.normal(size=3)
        S.add_quadratic(A, A @ c, c @ A @ c - 1.0)
        oracle = _oracle_deepest_slack(S)
        start = S.project(rng.uniform(-10, 10, size=3)).theta
        _assert_global(S.deepest_point(previous=start).figure, oracle)


# ---------------------------------------------------------------------- item 4: prune, forget
def test_prune_then_forget_does_not_change_membership():
    S = QuadraticSet.box([-10.0], [10.0])
    S.add_halfspaces([[1.0]], [1.0], t=0.0)
    S.add_halfspaces([[1.0]], [5.0], t=1.0)
    unpruned = S.copy()
    S.prune()
    S.forget_before(0.5)
    unpruned.forget_before(0.5)
    for theta in (0.0, 3.0, 7.0, 9.9):
        assert S.contains([theta]) == unpruned.contains([theta])
    assert not S.contains([7.0])


def test_prune_uses_newer_rows_and_unstamped_rows_are_never_forgotten():
    S = QuadraticSet.box([-10.0], [10.0])
    S.add_halfspaces([[1.0]], [5.0], t=0.0)  # implied by the newer θ ≤ 1: may go
    S.add_halfspaces([[1.0]], [1.0], t=1.0)
    S.add_halfspaces([[1.0]], [0.5])  # unstamped (never forgotten): implies both
    assert S.prune() == 2
    assert np.isnan(S.rows().t).all()
    assert S.forget_before(np.inf) == 0 and not S.contains([0.7])


# ---------------------------------------------------------------------- item 7: load
def _saved(tmp_path):
    S = QuadraticSet.box([-1.0, -1.0], [1.0, 2.0])
    S.add_halfspaces([[1.0, 0.0]], [0.5], t=0.0, prior=True)
    S.add_quadratic(*ball([0.0, 0.0], 0.9), t=[1.0], tag=3)
    S.add_quadratic(np.stack([np.eye(2), -np.eye(2)]), [[0, 0], [0, 0]], [-1.0, 0.04],
                    t=[2.0, 3.0])
    path = tmp_path / "s.npz"
    S.save(path)
    with np.load(path) as data:
        fields = {k: data[k] for k in data.files}
    return path, fields


def _rewrite(path, fields, **changes):
    fields = {**fields, **changes}
    fields = {k: v for k, v in fields.items() if v is not None}
    with open(path, "wb") as fh:
        np.savez(fh, **fields)
    return path


def _header(fields, **changes):
    header = {**json.loads(str(fields["header"])), **changes}
    header = {k: v for k, v in header.items() if v is not None}
    return np.array(json.dumps(header))


def test_load_rejects_a_truncated_file(tmp_path):
    path, _ = _saved(tmp_path)
    raw = path.read_bytes()
    for cut in (len(raw) // 2, 40, len(raw) - 30):
        broken = tmp_path / f"cut{cut}.npz"
        broken.write_bytes(raw[:cut])
        with pytest.raises(InvalidInputError, match="QuadraticSet"):
            QuadraticSet.load(broken)


def _bad_q(fields, i, value):
    Q = fields["Q"].copy()
    Q[i] = value
    return Q


@pytest.mark.parametrize("change, field", [
    (lambda f: {"rho": f["rho"][:1]}, "rho"),  # length 1: used to broadcast to every row
    (lambda f: {"t": f["t"][:2]}, "'t'"),
    (lambda f: {"tag": f["tag"].astype(float)}, "tag"),
    (lambda f: {"kind": np.full_like(f["kind"], 7)}, "kind"),
    (lambda f: {"kind": f["kind"].astype(float)}, "kind"),
    (lambda f: {"Q": f["Q"][:, :2, :2]}, "'Q'"),
    (lambda f: {"Q": _bad_q(f, 1, np.nan)}, "'Q'"),
    (lambda f: {"Q": 2.0 * f["Q"]}, "not normalised"),
    (lambda f: {"Q": _bad_q(f, 0, np.triu(f["Q"][0]))}, "'Q'"),
    (lambda f: {"rho": -f["rho"]}, "rho"),
    (lambda f: {"rho": np.full_like(f["rho"], np.inf)}, "rho"),
    (lambda f: {"lower": f["lower"][:1]}, "lower"),
    (lambda f: {"upper": np.array([np.nan, 1.0])}, "upper"),
    (lambda f: {"scale": np.array([0.0, 1.0])}, "scale"),
    (lambda f: {"origin": np.array([np.inf, 0.0])}, "origin"),
    (lambda f: {"origin": None}, "origin"),
    (lambda f: {"lower": f["upper"] + 1.0}, "lower"),
    (lambda f: {"extra": np.zeros(2)}, "extra"),
    (lambda f: {"header": _header(f, n_prior=9)}, "n_prior"),
    (lambda f: {"header": _header(f, n_prior=-1)}, "n_prior"),
    (lambda f: {"header": _header(f, n_prior=1.5)}, "n_prior"),
    (lambda f: {"header": _header(f, kind_tol="abc")}, "kind_tol"),
    (lambda f: {"header": _header(f, kind_tol=2.0)}, "kind_tol"),
    (lambda f: {"header": _header(f, version=3)}, "version"),
    (lambda f: {"header": _header(f, n=True)}, "'n'"),
    (lambda f: {"header": _header(f, pruned_level="abc")}, "pruned_level"),
    (lambda f: {"header": _header(f, format="other")}, "format"),
    (lambda f: {"header": np.array("not json")}, "QuadraticSet"),
    (lambda f: {"header": None}, "header"),
])
def test_load_validates_every_field(tmp_path, change, field):
    path, fields = _saved(tmp_path)
    _rewrite(path, fields, **change(fields))
    with pytest.raises(InvalidInputError, match=field):
        QuadraticSet.load(path)


def test_load_accepts_what_save_wrote(tmp_path):
    path, fields = _saved(tmp_path)
    S = QuadraticSet.load(path)
    assert S.n_constraints == 4 and S.n_prior == 1
    np.testing.assert_array_equal(S.rows().Q, fields["Q"])


# ---------------------------------------------------------------------- item 11: options
@pytest.fixture
def disc_set():
    S = QuadraticSet.box([-2.0, -2.0], [2.0, 2.0])
    S.add_quadratic(*ball([0.0, 0.0], 1.0), t=1.0)
    return S


@pytest.mark.parametrize("call, match", [
    (lambda S: S.contains([0, 0], tol="x"), "tol"),
    (lambda S: S.contains([0, 0], tol=np.nan), "tol"),
    (lambda S: S.contains([0, 0], tol=-1), "tol"),
    (lambda S: S.violations([0, 0], tol=np.nan), "tol"),
    (lambda S: S.certify([0, 0], tol=-1), "tol"),
    (lambda S: S.forget_before("x"), "forget_before"),
    (lambda S: S.forget_before(np.nan), "NaN"),
    (lambda S: S.describe_row(1.5), "integer"),
    (lambda S: S.describe_row(5), "out of range"),
    (lambda S: S.original(-1), "out of range"),
    (lambda S: S.worst_violation([0, 0], start=-1), "start"),
    (lambda S: S.worst_violation([0, 0], start=0.5), "start"),
    (lambda S: S.deepest_point(previous=[0.0]), "length 2"),
    (lambda S: S.deepest_point(previous=[0.0, np.nan]), "NaN"),
    (lambda S: S.deepest_point(tol=-1), "tol"),
    (lambda S: S.deepest_point(working_set="abc"), "working_set"),
    (lambda S: S.deepest_point(working_set=[0.5]), "working_set"),
    (lambda S: S.project([np.nan, 0.0]), "NaN"),
    (lambda S: S.project([0.0, 3.0], tol="x"), "tol"),
    (lambda S: S.is_empty(tol=-1), "tol"),
    (lambda S: S.prune(tol=np.inf), "tol"),
    (lambda S: S.add_quadratic(np.eye(2) * (1 + 1j), [0, 0], -1.0), "real"),
    (lambda S: S.add_quadratic(np.eye(2), [0j, 0], -1.0), "real"),
    (lambda S: S.add_quadratic(np.eye(2), [0, 0], -1.0 + 2j), "real"),
    (lambda S: S.add_halfspaces([[1 + 1j, 0]], [1.0]), "real"),
])
def test_bad_options_raise_invalid_input_saying_what_to_fix(disc_set, call, match):
    before = disc_set.rows().Q.copy()
    with pytest.raises(InvalidInputError, match=match):
        call(disc_set)
    np.testing.assert_array_equal(disc_set.rows().Q, before)


def test_far_box_rows_are_stored_as_given_not_as_cancelled():
    # on a box near 1.9e9 the centred constant term cancels from ~1e19 to ~1e2: in plain
    # floating point the stored ball moved by tens of θ units, and a proven "empty" of the
    # stored rows was wrong about the given ones (fuzz q_far_box, seed 3, index 42)
    from fractions import Fraction

    o = 1.9e9 + 0.123
    S = QuadraticSet.box([o - 1e3], [o + 1e3])
    assert S.origin[0] == o
    c = o + 0.5
    C = c * c - 100.0  # rounded: the given row is (θ − c)² ≤ c² − C, whatever that is
    S.add_quadratic([[1.0]], [c], C)
    radius2 = Fraction(c) ** 2 - Fraction(C)
    for theta in np.linspace(o - 40.0, o + 40.0, 801):
        exact = (Fraction(theta) - Fraction(c)) ** 2 - radius2
        if abs(exact) > 1e-6 * radius2:  # away from the boundary, in the row's own units
            assert S.contains([theta]) == (exact < 0), theta


def test_projection_onto_a_set_without_interior_returns_a_certified_point():
    # the slab θ₁ = 0.2 exactly: no strictly interior start for the barrier; before, the
    # answer carried no point at all
    S = QuadraticSet.box([-1.0, -1.0], [1.0, 1.0])
    S.add_halfspaces([[1.0, 0.0], [-1.0, 0.0]], [0.2, -0.2])
    result = S.project([0.9, 0.5])
    assert result.status == Status.OPTIMAL_INACCURATE and result.ok
    assert S.certify(result.theta).certified and result.theta[0] == pytest.approx(0.2, abs=1e-8)
    assert result.figure == pytest.approx(np.linalg.norm(S.to_coordinates(result.theta)
                                                         - S.to_coordinates([0.9, 0.5])))


def test_rows_symmetric_up_to_round_off_keep_their_exact_quadratic_form_on_a_far_box():
    # A₁₂ and A₂₁ differ in the last digit; (A + Aᵀ)/2 rounds, and the rounding times
    # θ₁θ₂ ≈ 6e13 moved the centred row by 2e-8 (normalised): a projection certified with
    # max_violation 0 violated the row as given (Hypothesis, test_quadratic_properties)
    from fractions import Fraction

    lower = np.array([122867.61704781823, -500984920.5860931])
    upper = np.array([122867.97105959893, -500483637.7738368])
    A = np.array([[620.6743790564364, -8.658252159582394e-05],
                  [-8.658252159582395e-05, 5.421576277453376e-10]])
    B = np.array([76304236.26155709, -10.909681402664994])
    C = 9380794766060.822
    S = QuadraticSet.box(lower, upper)
    S.add_quadratic(A, B, C)
    rho = S.describe_row(0)[2]
    rng = np.random.default_rng(0)
    for theta in rng.uniform(lower, upper, size=(200, 2)):
        x = [Fraction(v) for v in theta]
        exact = (sum(Fraction(A[i, j]) * x[i] * x[j] for i in range(2) for j in range(2))
                 - 2 * sum(Fraction(B[i]) * x[i] for i in range(2)) + Fraction(C))
        assert abs(float(exact) / rho - S.values(theta)[0]) <= S.rounding_bound(theta)


def test_a_far_start_does_not_end_the_search_with_a_loose_gap():
    """The benchmark's running-integral set at 100 rows (θ_true inside, nonconvex rows): from
    the box centre, far from the set, the first convex subproblem converged to a gap target
    relative to the huge values there, was taken as the global answer, and the search stopped
    after one solve with "undecided" (minimum slack −0.602)."""
    rng = np.random.default_rng(11)
    theta_true, unit = np.array([2e-3, 30.0]), np.array([1e-3, 10.0])
    S = QuadraticSet.box([5e-6, 0.0], [1e4, 1e4], scale=unit)
    A1, B1, C1 = np.zeros((2, 2)), np.zeros(2), 0.0
    A2, B2, C2 = np.zeros((2, 2)), np.zeros(2), 0.0
    for k in range(50):
        a = rng.normal(size=2) / unit
        b = a @ theta_true + rng.normal(scale=0.3)
        c = rng.normal(size=2) / unit
        d = c @ theta_true + rng.normal(scale=0.3)
        A1, B1, C1 = A1 + np.outer(a, a), B1 + a * b, C1 + b * b - 1.0
        A2, B2, C2 = A2 + np.outer(c, c), B2 + c * d, C2 + d * d - 1e-3
        S.add_quadratic(np.stack([A1, -A2]), np.stack([B1, -B2]), [C1, -C2], t=float(k))
    assert S.contains(theta_true)
    result = S.deepest_point()
    assert result.ok and result.n_solves > 1
    assert result.figure >= -float(np.max(S.values(theta_true)))  # at least as deep as θ_true
