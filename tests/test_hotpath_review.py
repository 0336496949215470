"""Adversarial review of the issue-15 hot path (R6): counterexamples to its contracts, each
written as a strict xfail that failed because of its defect (all four are fixed; the tests now
guard the fixes), and guard tests of what held.

Oracles share no code with the library: membership of a point is decided in exact rational
arithmetic (fractions.Fraction) from the stored rows, and the pre-issue-15 behaviour is what
the validating paths (``add_halfspaces``/``add_slabs``/``add_quadratic``) do.
"""

from __future__ import annotations

import numpy as np
import pytest

from unfalsified_opt import HalfspaceSet
from unfalsified_opt.errors import InvalidInputError
from unfalsified_opt.loop import Supervisor, SupervisorConfig
from unfalsified_opt.select import make_rule
from unfalsified_opt.sets.quadratic import QuadraticSet

FIELDS = ("G", "c", "w", "norm", "t", "tag")


def _bits(a: np.ndarray) -> bytes:
    return a.dtype.str.encode() + repr(a.shape).encode() + np.ascontiguousarray(a).tobytes()


def _same_rows(s1: HalfspaceSet, s2: HalfspaceSet) -> bool:
    r1, r2 = s1.rows(), s2.rows()
    return all(_bits(getattr(r1, f)) == _bits(getattr(r2, f)) for f in FIELDS)


def _outcome(add, *args, **kwargs):
    try:
        add(*args, **kwargs)
    except Exception as exc:  # noqa: BLE001 - the type and message are what is compared
        return type(exc).__name__, str(exc)
    return None


# ---------------------------------------------------------------- defects
def test_observe_halfspaces_still_streams_into_a_quadratic_set():
    """Before issue 15 the loop called ``set.add_halfspaces``, which QuadraticSet has; the lean
    switch made ``_require('add_halfspaces_lean')`` refuse every QuadraticSet."""
    Q = QuadraticSet.box([-1.0, -1.0], [1.0, 1.0])
    sup = Supervisor(Q, [0.0, 0.0], SupervisorConfig(rule=make_rule("deepest"),
                                                     empty_policy="keep"))
    falsified = sup.observe_halfspaces(0.0, np.array([[1.0, 0.0]]), np.array([-0.5]))
    assert falsified
    assert Q.n_constraints == 1
    assert sup.candidate[0] <= -0.5 + 1e-8


def test_an_empty_quadratic_append_stores_nothing():
    """HalfspaceSet's lean appends take an empty sample (slice(m, m)); the quadratic lean path
    goes straight to ``_normalise``, whose ``reshape(0, -1)`` raises ValueError, which is not
    the project's exception and aborts a loop whose sample produced no constraint."""
    Q = QuadraticSet.box([-1.0, -1.0], [1.0, 1.0])
    got = Q.add_quadratic_lean(np.zeros((0, 2, 2)), np.zeros((0, 2)), np.zeros(0), 0.0)
    assert (got.start, got.stop) == (0, 0)
    assert Q.n_constraints == 0


def _pruned_pair(seed: int):
    """A set whose oldest row (|x|² ≤ 100) is redundant on the box, newer convex rows after it,
    and its copy pruned by the box rule (the kept rows move up one place)."""
    rng = np.random.default_rng(seed)
    Q = QuadraticSet.box(-np.ones(2), np.ones(2))
    Q.add_quadratic(np.eye(2), np.zeros(2), -100.0, 0.0)
    for _ in range(9):
        L = rng.standard_normal((2, 2))
        A = L @ L.T + 0.5 * np.eye(2)
        c = rng.uniform(-0.2, 0.2, 2)
        Q.add_quadratic(A, A @ c, c @ A @ c - rng.uniform(0.2, 0.6), 1.0)
    P = Q.copy()
    return Q, P


@pytest.mark.parametrize("method", ["box", "sdp"])
def test_prune_never_changes_a_contains_answer_on_the_boundary(method):
    """prune (both methods) promises that no ``contains(θ, tol′)``, tol′ ≤ tol, changes. Its
    argument covers the dropped rows only; the kept rows move up and ``_rowdot``'s matrix-vector
    kernel gives a row a different last bit at another position, so at points within an ulp of
    a kept row's boundary the answer flips (found: tol′ = 0 and tol′ ≈ 3e-16, both ≤ 1e-8)."""
    Q, P = _pruned_pair(0)
    assert P.prune(method=method) == 1
    rng = np.random.default_rng(1)
    flips = []
    for _ in range(40):
        d = rng.standard_normal(2)
        d /= np.linalg.norm(d)
        lo, hi = 0.0, 3.0
        for _ in range(60):  # bisect to the set's boundary along d
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if Q.max_violation(mid * d) <= 0 else (lo, mid)
        for s in hi + np.arange(40) * np.spacing(hi):
            theta = s * d
            a, b = Q.max_violation(theta), P.max_violation(theta)
            tol = min(a, b)
            if a != b and 0.0 <= tol <= 1e-8 and Q.contains(theta, tol) != P.contains(theta, tol):
                flips.append((theta.tolist(), tol))
        if flips:
            break
    assert not flips, flips[:3]


def test_a_saved_set_without_rows_loads(tmp_path):
    """``save`` writes it; ``load`` must give it back (the cached rounding bound's contract names
    save/load). QuadraticSet's round trip of the same empty set works."""
    S = HalfspaceSet.box([-1.0, -1.0], [1.0, 1.0])
    path = tmp_path / "empty.zip"
    S.save(path)
    T = HalfspaceSet.load(path)
    assert T.n_constraints == 0
    assert T.certify(np.zeros(2)).certified


# ---------------------------------------------------------------- guards: what held
def _halfspace_inputs(rng, n, k):
    A = rng.standard_normal((k, n))
    b = rng.standard_normal(k)
    w = rng.random(k)
    M = A.copy()
    M[0] *= 1e-300
    S = A.copy()
    S[0, 0], S[0, 1:] = 5e-324, 0.0
    bb, ww, AA = b.copy(), w.copy(), A.copy()
    bb[-1], ww[-1], AA[-1, -1] = np.nan, np.inf, np.inf
    big = rng.standard_normal((k, 2 * n))
    ro = A.copy()
    ro.flags.writeable = False
    return {
        "plain": (A, b, w, {}), "fortran": (np.asfortranarray(A), b, w, {}),
        "strided": (big[:, ::2], b, w, {}), "read-only": (ro, b, w, {}),
        "tiny": (A * 1e-300, b * 1e-300, w * 1e-300, {}),
        "huge": (A * 1e300, b * 1e300, w * 1e300, {}), "mixed": (M, b, w, {}),
        "subnormal": (S, b, w, {}), "float32": (A.astype(np.float32), b, w, {}),
        "int": (np.ones((k, n), dtype=np.int64), b, w, {}),
        "uint8 tags": (A, b, w, {"t": 1.5, "tag": np.arange(k, dtype=np.uint8)}),
        "np.float64 t": (A, b, w, {"t": np.float64(2.0), "tag": 3}),
        "NaN t": (A, b, w, {"t": float("nan")}), "inf t": (A, b, w, {"t": float("inf")}),
        "negative width": (A, b, -w - 1.0, {}), "NaN b": (A, bb, w, {}),
        "inf width": (A, b, ww, {}), "inf A": (AA, b, w, {}),
        "tag 2**53": (A, b, w, {"tag": 2**53}), "bool tag": (A, b, w, {"tag": True}),
        "tag 2**53-1": (A, b, w, {"tag": np.full(k, 2**53 - 1, dtype=np.int64)}),
        "uint64 tag 2**63": (A, b, w, {"tag": np.full(k, 2**63, dtype=np.uint64)}),
        "rhs overflow": (A, b * 1e308, w * 1e308, {}),
        "norm underflow": (A * 1e-160, b, w, {}), "0 rows": (A[:0], b[:0], w[:0], {}),
        "1-d row": (A[0], b[:1], w[:1], {}), "scalar b": (A, 0.5, w, {}),
    }


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("n", [1, 3, 33])
def test_lean_halfspace_appends_match_the_validating_ones_bit_for_bit(n):
    rng = np.random.default_rng(n)
    for k in (1, 5, 40):
        for label, (A, b, w, kw) in _halfspace_inputs(rng, n, k).items():
            if label in ("subnormal", "1-d row") and n == 1 and k == 1:
                continue
            for full, lean, args in (("add_slabs", "add_slabs_lean", (A, b, w)),
                                     ("add_halfspaces", "add_halfspaces_lean", (A, b))):
                s1 = HalfspaceSet.box(-np.ones(n), np.ones(n))
                s2 = s1.copy()
                t = kw.get("t")
                e1 = _outcome(getattr(s1, full), *args, t, tag=kw.get("tag"))
                e2 = _outcome(getattr(s2, lean), *args, t, tag=kw.get("tag"))
                assert e1 == e2, (label, lean)
                assert _same_rows(s1, s2), (label, lean)


def test_the_cached_rounding_bound_survives_growth_forgetting_copies_and_levels(tmp_path):
    rng = np.random.default_rng(11)
    n = 3
    for trial in range(40):
        S = HalfspaceSet.box(-np.ones(n), np.ones(n), capacity=16)
        t = 0.0
        for step in range(40):
            op = int(rng.integers(9))
            if op <= 3:
                k = int(rng.integers(1, 6))
                S.add_slabs_lean(rng.standard_normal((k, n)), rng.standard_normal(k),
                                 rng.random(k) * 3, t)
                t += 1.0
            elif op == 4:
                k = int(rng.integers(1, 6))
                S.add_halfspaces_lean(rng.standard_normal((k, n)), rng.random(k) + 1, t)
                t += 1.0
            elif op == 5:
                S.set_level(float(rng.choice([0.0, 0.5, 2.0, 1.0])))
            elif op == 6:
                S.forget_before(t - float(rng.integers(1, 10)))
            elif op == 7:
                S = S.copy()
            elif rng.random() < 0.3:
                S.reset()
            elif S.n_constraints:
                path = tmp_path / f"{trial}_{step}.zip"
                S.save(path)
                S = HalfspaceSet.load(path)
            S.certify(rng.uniform(-1, 1, n))
            cached = S._rounding_up_to(S.n_constraints)
            assert _bits(cached) == _bits(S._rhs_size() * S._rounding_factor), (trial, step)


def _exact_quadratic_worst(S: QuadraticSet, theta) -> object:
    from fractions import Fraction as F

    o, d = S.origin, S.scale
    x = [(F(float(theta[j])) - F(float(o[j]))) / F(float(d[j])) for j in range(S.n)] + [F(1)]
    return max(sum(F(float(q[i, j])) * x[i] * x[j] for i in range(len(x)) for j in range(len(x)))
               for q in S._rows.live("Q"))


def test_deepest_points_of_badly_scaled_convex_sets_hold_exactly():
    """Certified deepest points of convex sets (ellipsoids, rank-one rows, half-spaces; boxes of
    size 1e-3..1e3 at offsets up to 1e6) satisfy every stored row in exact arithmetic."""
    from fractions import Fraction

    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(60):
        n = int(rng.integers(1, 4))
        scale = 10.0 ** int(rng.integers(-3, 4))
        off = float(rng.choice([0.0, 1e3, -1e6])) * scale
        S = QuadraticSet.box(off - scale * np.ones(n), off + scale * np.ones(n))
        for j in range(int(rng.integers(1, 8))):
            u = rng.random()
            c = off + rng.uniform(-1, 1, n) * scale
            if u < 0.5:
                L = rng.standard_normal((n, n))
                A = (L @ L.T + float(rng.choice([1e-9, 0.3])) * np.eye(n)) / scale**2
                S.add_quadratic(A, A @ c, c @ A @ c - rng.uniform(0.05, 2.0), float(j))
            elif u < 0.8:
                g = rng.standard_normal(n)
                h = g @ np.full(n, off) + rng.uniform(-0.5, 2) * scale * np.abs(g).sum()
                S.add_halfspaces(g[None], [h], float(j))
            else:
                g = rng.standard_normal(n) / scale
                A = np.outer(g, g)
                S.add_quadratic(A, A @ c, c @ A @ c - rng.uniform(0.01, 1), float(j))
        sol = S.deepest_point()
        if sol.certified:
            checked += 1
            assert _exact_quadratic_worst(S, sol.theta) <= Fraction(1e-8)
    assert checked >= 20


def test_lean_quadratic_appends_match_the_validating_ones():
    rng = np.random.default_rng(2)
    for n in (1, 2, 3):
        M = rng.standard_normal((3, n, n))
        A, B, C = M + M.transpose(0, 2, 1), rng.standard_normal((3, n)), rng.standard_normal(3)
        asym = A.copy()
        if n > 1:
            asym[0, 0, 1] += 1e-3
        cases = [(A, B, C, {}), (np.asfortranarray(A), B, C, {}), (A * 1e-300, B, C, {}),
                 (A, B, C, {"t": 1.0, "tag": np.arange(3)}), (A, B, C, {"t": float("inf")}),
                 (A, B, C, {"tag": np.full(3, 2**53, dtype=np.int64)}), (asym, B, C, {}),
                 (A, B, np.array([1.0, np.nan, 0.0]), {}), (A, B, C, {"tag": 3})]
        for A_, B_, C_, kw in cases:
            q1 = QuadraticSet.box(1e6 - np.ones(n) * 1e3, 1e6 + np.ones(n) * 1e3)
            q2 = q1.copy()
            e1 = _outcome(q1.add_quadratic, A_, B_, C_, kw.get("t"), tag=kw.get("tag"))
            e2 = _outcome(q2.add_quadratic_lean, A_, B_, C_, kw.get("t"), tag=kw.get("tag"))
            assert e1 == e2
            for f in ("Q", "rho", "kind", "t", "tag"):
                assert _bits(q1._rows.live(f)) == _bits(q2._rows.live(f))


def test_refused_lean_appends_store_nothing():
    S = HalfspaceSet.box(-np.ones(2), np.ones(2))
    S.add_slabs_lean(np.eye(2), np.zeros(2), np.ones(2), 0.0)
    before = S.rows()
    with pytest.raises(InvalidInputError):
        S.add_slabs_lean(np.eye(2), np.array([0.0, np.nan]), np.ones(2), 1.0)
    with pytest.raises(InvalidInputError):
        S.add_halfspaces_lean(np.eye(2) * 1e-160, np.array([1.0, 1e300]), 1.0)
    after = S.rows()
    assert all(_bits(getattr(before, f)) == _bits(getattr(after, f)) for f in FIELDS)
