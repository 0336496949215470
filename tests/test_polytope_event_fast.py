"""The polytope event's shortcuts (issue 15) give the answers of the plain computations.

Each shortcut of the Chebyshev event is checked against the computation it replaces: the
largest violation taken without forming every violation (``worst1``/``worst2``) against
``stage1(x).max()`` / ``stage2(u).max()``, bit for bit, NaN and empty sets included; the whole
event with the shortcuts against the event with the plain formulas and a freshly built default
chain, on seeded slab streams (bit-identical θ, radius, status, certificate and working set);
the fast option checks against the validating ones (same values, same errors); the trust-region
clip's short cases against the general one.
"""

from __future__ import annotations

import numpy as np
import pytest

from unfalsified_opt import HalfspaceSet, InvalidInputError
from unfalsified_opt._validate import checked_tolerance, finite_vector, theta_vector, tolerance
from unfalsified_opt.select import _common, _working_set
from unfalsified_opt.select import chebyshev as cheb
from unfalsified_opt.solvers import get_backend
from unfalsified_opt.testing.streams import slab_set


def answer(sol) -> tuple:
    """What an event hands on, as exact bits."""
    theta = None if sol.theta is None else sol.theta.tobytes()
    ws = None if sol.working_set is None else sol.working_set.tolist()
    return (str(sol.status), theta, np.float64(sol.figure).tobytes(), sol.certified,
            np.float64(sol.max_violation).tobytes(), ws, sol.solver, sol.n_solves,
            sol.iterations, sol.message)


def events(S, rng, previous, count):
    """A loop-shaped sequence: θ moves a little, the last working set is the hint."""
    hint = None
    for _ in range(count):
        yield previous, hint
        sol = S.chebyshev_center(previous=previous, working_set=hint)
        hint = sol.working_set
        if sol.theta is not None:
            previous = sol.theta + 0.01 * rng.normal(size=previous.shape[0])


def plain_worst(monkeypatch):
    """The reference: the largest violation taken from the full array, as before issue 15."""
    monkeypatch.setattr(cheb._Evaluations, "worst1", lambda self, x: self.stage1(x).max())
    monkeypatch.setattr(cheb._Evaluations, "worst2",
                        lambda self, u, delta2: self.stage2(u, delta2).max())


@pytest.mark.parametrize("n_slabs, seed", [(40, 1), (300, 2), (2500, 2026)])
def test_the_event_gives_the_answers_of_the_plain_formulas_and_a_fresh_chain(
        n_slabs, seed, monkeypatch):
    rng = np.random.default_rng(seed)
    S, *_, theta_true = slab_set(rng, 4, n_slabs)
    sequence = list(events(S, rng, theta_true + 0.05, 8))
    fast = [answer(S.chebyshev_center(previous=p, working_set=h)) for p, h in sequence]
    fast_no_tie = [answer(S.chebyshev_center(previous=p, working_set=h, tie_break=False))
                   for p, h in sequence]
    plain_worst(monkeypatch)
    reference = [answer(cheb.chebyshev_center(S, solver=get_backend(None), previous=p,
                                              working_set=h)) for p, h in sequence]
    reference_no_tie = [answer(cheb.chebyshev_center(S, solver=get_backend(None), previous=p,
                                                     working_set=h, tie_break=False))
                        for p, h in sequence]
    assert fast == reference
    assert fast_no_tie == reference_no_tie
    assert all(a[3] for a in fast)  # every event certified: the comparison covers the usual path


def test_a_set_with_a_constant_row_and_violated_rows_gives_the_plain_answers(monkeypatch):
    # κ = 0 rows take the masked formulas; a far previous point makes the first rounds miss
    # rows, so the loop adds rows (violation arrays formed) before it converges
    rng = np.random.default_rng(5)
    S, *_, theta_true = slab_set(rng, 3, 200)
    S.add_halfspaces(np.zeros((1, 3)), np.array([1.0]))
    far = theta_true + 30.0
    fast = [answer(S.chebyshev_center(previous=far)),
            answer(S.chebyshev_center(previous=far, depth_fraction=0.3))]
    plain_worst(monkeypatch)
    reference = [answer(S.chebyshev_center(previous=far)),
                 answer(S.chebyshev_center(previous=far, depth_fraction=0.3))]
    assert fast == reference
    assert fast[0][7] > 2  # more than one round: rows were added


def evaluations_for(S, centre):
    rows = S._arrays()
    slack = rows.h - rows.G @ centre
    sigma = _common.scale_of(slack, S.upper - S.lower)
    return cheb._Evaluations(S, rows, centre, sigma)


@pytest.mark.parametrize("case", ["slabs", "constant_row", "nan_row", "no_rows"])
def test_the_largest_violation_is_the_maximum_of_every_violation(case):
    rng = np.random.default_rng(11)
    if case == "no_rows":
        S = HalfspaceSet.box(-np.ones(3), np.ones(3))
    else:
        S, *_ = slab_set(rng, 3, 500)
    if case == "constant_row":
        S.add_halfspaces(np.zeros((1, 3)), np.array([0.5]))
    if case == "nan_row":
        S._h[3] = np.nan  # a row the arithmetic turns to NaN (no way in stores one)
    centre = rng.normal(size=3)
    for _ in range(20):
        x = rng.normal(size=4) * 10.0 ** rng.uniform(-3, 1)
        u, delta2 = x[:3].copy(), float(rng.normal()) * 0.1
        fresh = evaluations_for(S, centre)
        full1, full2 = fresh.stage1(x).max(initial=-np.inf), fresh.stage2(u, delta2).max(
            initial=-np.inf)
        fresh = evaluations_for(S, centre)
        top1, top2 = fresh.worst1(x), fresh.worst2(u, delta2)
        assert np.float64(top1).tobytes() == np.float64(full1).tobytes()
        assert np.float64(top2).tobytes() == np.float64(full2).tobytes()
        if case == "nan_row":
            assert np.isnan(top1) and np.isnan(top2)
        # the arrays formed after the shortcut are those of the plain call (the kept product)
        assert fresh.stage1(x).tobytes() == evaluations_for(S, centre).stage1(x).tobytes()
        slack = fresh.last[2][2]
        if fresh.directional and slack.size:
            assert np.float64(fresh.least(slack)).tobytes() == slack.min().tobytes()
        assert fresh.least(slack.copy()) is None  # only the kept array's minimum is reused


@pytest.mark.parametrize("value", [
    np.array([0.1, -0.2, 0.3]), [0.1, -0.2, 0.3], np.array([1, 2, 3]),
    np.array([1e308, 1e308, 1e308]), np.array([np.nan, 0.0, 0.0]),
    np.array([np.inf, 0.0, 0.0]), np.array([0.1, 0.2]), np.array([[0.1, 0.2, 0.3]]),
    np.array([0.1, 0.2, 0.3], dtype=np.float32), "abc",
])
def test_the_fast_point_check_accepts_and_refuses_what_the_validating_one_does(value):
    try:
        expected = finite_vector(value, "theta", length=3)  # the full check
    except InvalidInputError as exc:
        with pytest.raises(InvalidInputError) as caught:
            theta_vector(value, 3)
        assert str(caught.value) == str(exc)
        return
    got = theta_vector(value, 3)
    assert got.dtype == np.float64 and got.tobytes() == expected.tobytes()


@pytest.mark.parametrize("value", [0.0, 1e-8, 0.5, 1.0, 1.5, -0.1, float("nan"), float("inf"),
                                   1, np.float64(0.2), np.float32(0.2), True, "0.1", None])
def test_the_fast_number_checks_accept_and_refuse_what_the_validating_ones_do(value):
    for fast, name in ((tolerance, "tol"), (_common.fraction, "depth_fraction")):
        try:
            expected = checked_tolerance(value, name)  # the full check
            if fast is _common.fraction and expected > 1.0:
                raise InvalidInputError(f"{name} must lie in [0, 1], got {expected!r}")
        except InvalidInputError as exc:
            with pytest.raises(InvalidInputError) as caught:
                fast(value, name)
            assert str(caught.value) == str(exc)
            continue
        got = fast(value, name)
        assert type(got) is float and got == expected


@pytest.mark.parametrize("hint, expected", [
    (np.array([3, 1, 7]), [3, 1, 7]), (np.array([3, 1, 7], dtype=np.int32), [3, 1, 7]),
    ([3, 1, 7], [3, 1, 7]), (np.zeros(0, dtype=np.int64), []), ([], []), (None, None),
    (np.array([0.5]), "integer"), (np.array([[1, 2]]), "integer"), ("abc", "integer"),
])
def test_a_hint_array_is_read_as_before(hint, expected):
    if expected == "integer":
        with pytest.raises(InvalidInputError, match="working_set must be"):
            _common.row_hint(hint)
        return
    got = _common.row_hint(hint)
    if expected is None:
        assert got is None
    else:
        assert got.dtype == np.int64 and got.ndim == 1 and got.tolist() == expected


@pytest.mark.parametrize("fixed_b", [np.array([1.0, 2.0, 3.0, 4.0]),
                                     np.array([5e3, 2e4, 1e5, 7e3]),
                                     np.array([5e3, 2.0, 1e5, 3.0]),
                                     np.array([np.nan, 2e4, 1.0, 1e3])])
def test_the_trust_region_clip_short_cases_equal_the_general_one(fixed_b):
    fixed_A = np.vstack([np.eye(2), -np.eye(2)])
    trust = 1e3
    used, any_clipped, clipped_A, clipped_b = _working_set._clip(fixed_A, fixed_b, trust)
    mask = fixed_b > trust
    general = np.minimum(fixed_b, trust)
    assert used.tobytes() == general.tobytes()
    assert any_clipped == bool(mask.any())
    if any_clipped:
        assert clipped_A.tobytes() == fixed_A[mask].tobytes()
        assert clipped_b.tobytes() == general[mask].tobytes()
    else:
        assert clipped_A is None and clipped_b is None


def test_the_default_chain_is_built_once_per_set_and_bad_options_are_still_refused():
    rng = np.random.default_rng(3)
    S, *_ = slab_set(rng, 2, 20)
    assert S._default_chain is None  # nothing is built before the first query
    S.chebyshev_center()
    chain = S._default_chain
    S.chebyshev_center()
    assert S._default_chain is chain and chain.name == get_backend(None).name
    assert S.copy()._default_chain is None  # a copy builds its own
    for options in (dict(tol=-1.0), dict(tol=float("nan")), dict(tol="x"),
                    dict(depth_fraction=2.0), dict(previous=[np.nan, 0.0]),
                    dict(working_set=np.array([0.5]))):
        with pytest.raises(InvalidInputError):
            S.chebyshev_center(**options)


def test_the_clipped_row_check_decides_as_the_row_by_row_count():
    rng = np.random.default_rng(9)
    fixed_A = np.concatenate((np.vstack([np.eye(3), -np.eye(3)]), np.ones((6, 1))), axis=1)
    for trust in (1e3, 1e5):
        for fixed_b in (np.full(6, 3e4), np.array([3e4, 2.0, 5e5, 1.0, 2e5, 7.0])):
            _, _, clipped_A, clipped_b = _working_set._clip(fixed_A, fixed_b, trust)
            if clipped_A is None:
                continue
            xs = [rng.normal(size=4) * 10.0 ** rng.uniform(-2, 6) for _ in range(300)]
            xs += [np.array([trust, 0.0, 0.0, 0.0]), np.array([trust * (1 - 1e-6), 0, 0, 0.0]),
                   np.array([np.nan, trust, 0.0, 0.0]), np.array([np.nan, 0.0, 0.0, 0.0])]
            for x in xs:
                count = np.count_nonzero(clipped_b - clipped_A @ x <= 1e-6 * trust)
                assert _working_set._clipped_active(clipped_A, clipped_b, x, trust) == bool(count)


def test_a_set_still_deep_copies_after_an_event_and_the_copy_answers_the_same():
    import copy

    rng = np.random.default_rng(4)
    S, *_ = slab_set(rng, 3, 50)
    first = S.chebyshev_center()
    other = copy.deepcopy(S)  # the cached chain (solver modules) is not copied
    assert other._default_chain is None
    assert answer(other.chebyshev_center()) == answer(first)
