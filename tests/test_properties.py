"""Set invariants as Hypothesis properties (STYLE.md §5): monotone shrinking, certified centres,
pruning never changes membership (also followed by forget_before or set_level), exact
persistence and refused corrupt files, forgetting equals never having seen.

Hypothesis draws the structure and a seed; the numbers come from
``numpy.random.default_rng(seed)``. Nothing hard is ``assume``d away: the strategy includes
slabs of zero width (sets without interior), rows scaled by 10**U(−150, 150), boxes up to 1e10
from the origin and 1e-6 wide (relative), duplicated and nearly parallel rows, and sets that
are empty. Every answer is checked by the independent oracle (``unfalsified_opt.testing.oracle``:
exact rational arithmetic on the raw rows, HiGHS for points), never through the set itself.
What each check demands depends on the regime, decided on the raw rows: a set with a clear
interior must yield a certified point, a clearly empty one a proof; in between, any answer
that the oracle cannot refute is allowed. ``derandomize=True`` makes every run draw the same
examples, so a failure reproduces.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog, nnls

from unfalsified_opt import (
    HalfspaceSet,
    InvalidInputError,
    PruningError,
    SolverBackendError,
    Status,
    available_solvers,
)
from unfalsified_opt.testing import fuzz
from unfalsified_opt.testing.oracle import RawPolytope

TOL = 1e-8  # relative: a row may be exceeded by TOL·L·‖g‖
CLEAR = 1e-6  # a radius beyond ±CLEAR·L is a clear interior / a clear gap
RHO = 1e-3  # documented tie-break loss of the Chebyshev centre
COMMON = dict(deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def slab_batches(draw, max_batches=3, max_rows=25, max_dim=3):
    """Batches of slabs around a hidden θ, stamped t = 0, 1, 2, ... (a streamed data record)."""
    n = draw(st.integers(1, max_dim))
    n_batches = draw(st.integers(1, max_batches))
    sizes = [draw(st.integers(1, max_rows)) for _ in range(n_batches)]
    seed = draw(st.integers(0, 2**32 - 1))
    spread = draw(st.sampled_from([0.5, 0.95, 1.5]))  # offset / width; above 1 may empty the set
    exponent = draw(st.sampled_from([0.0, 2.0, 150.0]))  # each row × 10**U(−e, e)
    loose = draw(st.sampled_from([0.0, 0.5]))          # share of very wide (redundant) slabs
    zero = draw(st.sampled_from([0.0, 0.0, 0.15]))     # share of zero-width slabs (no interior)
    box = draw(st.sampled_from(["small", "small", "large", "far"]))
    copies = draw(st.integers(0, 3))                   # duplicated / nearly parallel rows
    rng = np.random.default_rng(seed)
    if box == "far":
        centre = rng.choice([-1.0, 1.0], n) * 10 ** rng.uniform(3, 10, n)
        half = np.abs(centre) * 10 ** rng.uniform(-6, -1, n)
    else:
        centre, half = np.zeros(n), np.full(n, 3.0 if box == "small" else 1e4)
    reach = float(np.min(half)) / 3.0 if box == "far" else 1.0
    theta_true = centre + rng.uniform(-1.0, 1.0, n) * reach
    batches = []
    for k, m in enumerate(sizes):
        A = rng.normal(size=(m, n)) * rng.uniform(0.1, 10.0, size=(m, 1))
        width = rng.uniform(0.2, 1.0, m) * np.linalg.norm(A, axis=1) * reach
        width[rng.random(m) < loose] *= 50.0
        offset = rng.uniform(-spread, spread, m) * width
        flat = rng.random(m) < zero
        width[flat], offset[flat] = 0.0, 0.0
        if copies:
            pick = rng.integers(0, m, copies)
            factor = rng.uniform(0.1, 10.0, copies)
            near = A[pick] * factor[:, None]
            near += 1e-12 * np.linalg.norm(near, axis=1, keepdims=True) \
                * rng.normal(size=near.shape) * (rng.random((copies, 1)) < 0.5)
            A = np.vstack([A, near])
            width = np.r_[width, width[pick] * factor]
            offset = np.r_[offset, offset[pick] * factor]
        scale = 10 ** rng.uniform(-exponent, exponent, A.shape[0])
        A, width = A * scale[:, None], width * scale
        b = A @ theta_true + offset * scale
        batches.append(dict(A=A, b=b, width=width, t=float(k)))
    return dict(n=n, batches=batches, seed=seed, theta_true=theta_true,
                lower=centre - half, upper=centre + half)


def build(data, batches=None, capacity=16) -> HalfspaceSet:
    S = HalfspaceSet.box(data["lower"], data["upper"], capacity=capacity)
    for batch in data["batches"] if batches is None else batches:
        S.add_slabs(batch["A"], batch["b"], batch["width"], t=batch["t"], tag=int(batch["t"]))
    return S


def raw(data, batches=None, lower=None, upper=None) -> RawPolytope:
    batches = data["batches"] if batches is None else batches
    n = data["n"]
    A = np.vstack([b["A"] for b in batches]) if batches else np.zeros((0, n))
    b = np.concatenate([x["b"] for x in batches]) if batches else np.zeros(0)
    w = np.concatenate([x["width"] for x in batches]) if batches else np.zeros(0)
    return RawPolytope(data["lower"] if lower is None else lower,
                       data["upper"] if upper is None else upper,
                       np.vstack([A, -A]), np.r_[b, -b], np.r_[w, w])


def raw_radius(P: RawPolytope, level=1.0) -> float:
    """Chebyshev radius of the raw rows / L by HiGHS, each row normalised here, in box
    coordinates θ = c + L·u (float: used only to tell the regime, with a margin of CLEAR)."""
    n, L = P.n, P.L
    c = 0.5 * (P.lower + P.upper)
    s = np.max(np.abs(np.hstack([P.G, P.h[:, None], P.w[:, None]])), axis=1)
    G, h, w = P.G / s[:, None], P.h / s, P.w / s
    norm = np.linalg.norm(G, axis=1)
    G, rhs = G / norm[:, None], ((h + level * w) / norm - G @ c / norm) / L
    A = np.vstack([np.hstack([G, np.ones((len(rhs), 1))]),
                   np.hstack([np.eye(n), np.ones((n, 1))]),
                   np.hstack([-np.eye(n), np.ones((n, 1))])])
    b = np.concatenate([rhs, (P.upper - c) / L, (c - P.lower) / L])
    res = linprog(np.r_[np.zeros(n), -1.0], A_ub=A, b_ub=b, bounds=[(None, None)] * (n + 1),
                  method="highs")
    assert res.status == 0, res.message
    return float(-res.fun)


def check_answer(sol, P: RawPolytope, level=1.0):
    """The oracle's verdict on one Solution: a certified θ must satisfy every raw row within
    TOL·L·‖g‖ (exactly decided); "infeasible" must survive the search for an exact point."""
    if sol.status == Status.INFEASIBLE:
        assert sol.theta is None
        assert P.exact_point(level) is None, "infeasible, but the oracle found an exact point"
    if sol.certified:
        assert sol.status.has_solution
        bad, why = P.worst_excess(sol.theta, TOL, level)
        assert not bad, why


def probe_points(data, rng, inside=None, k=40) -> np.ndarray:
    """Uniform points around the box; points on raw row boundaries through ``inside`` (or the
    hidden θ) moved by ±1e-12 to ±1e-6 of L along the row normal."""
    n = data["n"]
    lower, upper = data["lower"], data["upper"]
    span = upper - lower
    base = data["theta_true"] if inside is None else inside
    points = [rng.uniform(lower - 0.1 * span, upper + 0.1 * span, size=(k, n)), base[None, :]]
    L = 0.5 * float(np.max(span))
    for batch in data["batches"]:
        for i in rng.integers(0, batch["A"].shape[0], min(6, batch["A"].shape[0])):
            a = batch["A"][i] / np.max(np.abs(batch["A"][i]))
            for side in (1.0, -1.0):
                h = side * batch["b"][i] / np.max(np.abs(batch["A"][i])) \
                    + batch["width"][i] / np.max(np.abs(batch["A"][i]))
                g = side * a
                on = base + (h - g @ base) / (g @ g) * g
                for eps in (-1e-6, -1e-9, -1e-12, 0.0, 1e-12, 1e-9, 1e-6):
                    points.append((on + eps * L * g / np.linalg.norm(g))[None, :])
    return np.vstack(points)


def assert_same_rows(first: HalfspaceSet, second: HalfspaceSet) -> None:
    a, b = first.rows(), second.rows()
    for name in ("G", "c", "w", "norm", "t", "tag"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert x.tobytes() == y.tobytes(), name
    assert first.n_prior == second.n_prior and first.level == second.level
    assert first.lower.tobytes() == second.lower.tobytes()
    assert first.upper.tobytes() == second.upper.tobytes()


# ---------------------------------------------------------------------------- no solver
@settings(max_examples=100, **COMMON)
@given(slab_batches(max_batches=3))
def test_adding_rows_never_enlarges_the_set(data):
    rng = np.random.default_rng(data["seed"])
    S = build(data, data["batches"][:1])
    later = build(data, data["batches"][1:])  # the later batches on their own
    points = probe_points(data, rng)
    before = {tol: [S.contains(p, tol) for p in points] for tol in (0.0, TOL)}
    for batch in data["batches"][1:]:
        S.add_slabs(batch["A"], batch["b"], batch["width"], t=batch["t"])
    for tol, was_in in before.items():
        for p, was in zip(points, was_in, strict=True):
            now = S.contains(p, tol)
            assert not now or was  # nothing outside comes back in
            assert now == (was and later.contains(p, tol))  # membership of an intersection


@settings(max_examples=60, **COMMON)
@given(slab_batches(max_batches=2))
def test_contains_agrees_with_the_raw_rows(data):
    """contains(θ, tol) is exact up to the documented rounding bound: "in"/"out" verdicts of
    the oracle (decided in rational arithmetic on the rows as given) must be obeyed."""
    rng = np.random.default_rng(data["seed"])
    S, P = build(data), raw(data)
    for p in probe_points(data, rng):
        for tol in (0.0, TOL):
            verdict = P.membership(p, tol)
            if verdict != "near":
                assert S.contains(p, tol) == (verdict == "in"), (p, tol, verdict)


@settings(max_examples=60, **COMMON)
@given(slab_batches(max_batches=4), st.integers(0, 4))
def test_forgetting_equals_never_having_seen(data, cutoff):
    S = build(data)
    kept = [batch for batch in data["batches"] if batch["t"] >= cutoff]
    dropped = S.forget_before(float(cutoff))
    fresh = build(data, kept)
    assert_same_rows(S, fresh)
    assert dropped == 2 * sum(b["A"].shape[0] for b in data["batches"] if b["t"] < cutoff)
    S.reset()
    assert_same_rows(S, build(data, []))


@settings(max_examples=50, **COMMON)
@given(slab_batches(), st.sampled_from([1.0, 0.7, 2.5]), st.booleans(), st.booleans())
def test_save_load_is_exact(data, level, forget, prune):
    rng = np.random.default_rng(data["seed"])
    S = build(data, [])
    S.add_halfspaces(rng.normal(size=(2, data["n"])), [4.0, 5.0], t=-1.0, prior=True)
    for batch in data["batches"]:
        S.add_slabs(batch["A"], batch["b"], batch["width"], t=batch["t"], tag=int(batch["t"]))
    S.set_level(level)
    if forget:
        S.forget_before(1.0)
    if prune:
        S.prune()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "set.npz"
        S.save(path)
        loaded = HalfspaceSet.load(path)
    assert_same_rows(loaded, S)
    assert loaded.n_constraints == S.n_constraints
    for p in probe_points(data, rng, k=100):
        assert loaded.contains(p) == S.contains(p)
        assert loaded.slack(p).tobytes() == S.slack(p).tobytes()
    # The same stored data gives the same selection, bit for bit.
    first, second = S.chebyshev_center(), loaded.chebyshev_center()
    assert first.status == second.status
    if first.theta is not None:
        assert first.theta.tobytes() == second.theta.tobytes()


@settings(max_examples=15, **COMMON)
@given(slab_batches(max_batches=2, max_rows=6))
def test_corrupt_files_raise_invalid_input(data):
    """Truncations, NaN, wrong lengths, fractional tags and bad header fields: each must be
    InvalidInputError (never another exception, never a set silently built from them)."""
    S = build(data)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "set.npz"
        S.save(path)
        accepted = []
        for name, content in fuzz.corruptions(path):
            bad = Path(tmp) / "bad.npz"
            bad.write_bytes(content)
            try:
                HalfspaceSet.load(bad)
            except InvalidInputError:
                continue
            accepted.append(name)
    assert not accepted, f"accepted corrupt files: {accepted}"


# ---------------------------------------------------------------------------- with solvers
@settings(max_examples=150, **COMMON)
@given(slab_batches(max_batches=3, max_rows=20),
       st.sampled_from([None, *sorted(available_solvers())]),
       st.sampled_from(["working_set", "full"]),
       st.sampled_from([None, "inside", "far"]))
def test_every_centre_is_certified(data, solver, strategy, previous_kind):
    S, P = build(data), raw(data)
    r_ref = raw_radius(P)
    rng = np.random.default_rng(data["seed"])
    previous = {None: None, "inside": data["theta_true"],
                "far": rng.uniform(data["lower"], data["upper"])}[previous_kind]
    sol = S.chebyshev_center(solver, previous=previous, strategy=strategy, tol=TOL)
    event("clearly empty" if r_ref < -CLEAR else "clear interior" if r_ref > CLEAR
          else "no clear interior")
    check_answer(sol, P)
    if r_ref < -CLEAR:
        assert sol.status == Status.INFEASIBLE, sol.status  # a proof exists: find it
        return
    if r_ref <= CLEAR:
        return  # any unrefuted answer is allowed; check_answer has judged it
    assert sol.ok, (sol.status, sol.message)
    # radius in θ units: no larger than the reference, and within the tie-break loss of it
    assert sol.figure <= (r_ref + 1e-9) * P.L
    assert sol.figure >= ((1 - RHO) * r_ref - 1e-7) * P.L


@settings(max_examples=80, **COMMON)
@given(slab_batches(max_batches=2, max_rows=25),
       st.sampled_from([None, *sorted(available_solvers())]), st.floats(0.0, 8.0))
def test_projection_is_certified_and_optimal(data, solver, distance):
    S, P = build(data), raw(data)
    r_ref = raw_radius(P)
    rng = np.random.default_rng(data["seed"])
    direction = rng.normal(size=S.n)
    reach = float(np.min(data["upper"] - data["lower"])) / 6
    point = data["theta_true"] + distance * reach * direction / np.linalg.norm(direction)
    sol = S.project(point, solver, tol=TOL)
    check_answer(sol, P)
    if r_ref < -CLEAR:
        assert not sol.ok
        return
    if r_ref <= CLEAR and not sol.ok:
        return  # no interior: undecided is allowed, a wrong "infeasible" was judged above
    assert sol.ok, (sol.status, sol.message)
    assert np.isclose(sol.figure, np.linalg.norm(sol.theta - point), rtol=1e-12, atol=1e-15)
    if P.membership(point, 0.0) == "in":
        assert sol.figure <= 1e-6 * P.L
        return
    # Optimality (KKT) on the raw rows, normalised here: p − x = Σ λᵢ gᵢ over the rows (and box
    # sides) active at x within 1e-6·L, λ ≥ 0, by non-negative least squares.
    n = S.n
    s = np.max(np.abs(np.hstack([P.G, P.h[:, None]])), axis=1)
    G, h = P.G / s[:, None], (P.h + P.w) / s
    norm = np.linalg.norm(G, axis=1)
    G, h = np.vstack([G / norm[:, None], np.eye(n), -np.eye(n)]), \
        np.concatenate([h / norm, P.upper, -P.lower])
    slack = h - G @ sol.theta
    active = slack <= 1e-6 * P.L
    _, residual = nnls(G[active].T, point - sol.theta)
    assert residual <= 1e-5 * sol.figure + 1e-6 * P.L


@settings(max_examples=80, **COMMON)
@given(slab_batches(max_batches=4, max_rows=20), st.booleans())
def test_certified_radius_never_grows_as_rows_arrive(data, tie_break):
    S = build(data, [])
    radii, proven_empty = [], False
    for batch in data["batches"]:
        S.add_slabs(batch["A"], batch["b"], batch["width"], t=batch["t"])
        sol = S.chebyshev_center(tie_break=tie_break, tol=TOL)
        if sol.status == Status.INFEASIBLE:
            proven_empty = True
            continue
        assert not (proven_empty and sol.ok), "a set proven empty became non-empty by adding rows"
        if sol.ok:
            radii.append(sol.figure)
    # Without tie-break the figure is the maximal radius (to solver accuracy); with it, it is
    # between (1 − ρ) and 1 times that.
    allowance = 1.0 if not tie_break else 1.0 / (1 - RHO)
    L = 0.5 * float(np.max(data["upper"] - data["lower"]))
    for earlier, later in zip(radii, radii[1:], strict=False):
        assert later <= earlier * allowance + 1e-8 * L


@settings(max_examples=60, **COMMON)
@given(slab_batches(max_batches=3, max_rows=20), st.sampled_from([1.0, 0.8, 1.6]),
       st.sampled_from(["nothing", "forget", "set_level"]), st.integers(1, 3))
def test_prune_never_changes_membership(data, level, then, cutoff):
    """prune() alone, then forget_before(t), then set_level(γ'): every membership answer is
    the one of the same set never pruned (set_level may refuse with PruningError)."""
    S = build(data)
    S.set_level(level)
    original = build(data)
    original.set_level(level)
    dropped = S.prune()
    event("rows pruned" if dropped else "nothing pruned")
    assert S.n_constraints == original.n_constraints - dropped
    if then == "forget":
        S.forget_before(float(cutoff))
        original.forget_before(float(cutoff))
    elif then == "set_level":
        try:
            S.set_level(level * 1.5)
        except PruningError:
            assert dropped > 0  # refusing is right only when something was dropped
        else:
            original.set_level(level * 1.5)
    rng = np.random.default_rng(data["seed"])
    centre = original.chebyshev_center(tie_break=False)
    points = probe_points(data, rng, inside=centre.theta if centre.ok else None)
    for p in points:
        for tol in (0.0, 1e-9, TOL):
            assert S.contains(p, tol) == original.contains(p, tol), (p, tol, then)


@settings(max_examples=80, **COMMON)
@given(slab_batches(max_batches=2, max_rows=25))
def test_least_level_is_the_emptiness_threshold(data):
    big = np.full(data["n"], 50.0)
    wide = dict(data, lower=np.minimum(data["lower"], data["theta_true"] - big),
                upper=np.maximum(data["upper"], data["theta_true"] + big))
    S_big, P = build(wide), raw(wide)
    sol = S_big.least_level(tol=TOL)
    assert sol.ok and sol.figure >= 0, (sol.status, sol.message)
    gamma = sol.figure
    check_answer(sol, P, level=gamma)
    recomputed = max(np.max(np.abs(b["A"] @ sol.theta - b["b"]) / np.where(
        b["width"] > 0, b["width"], np.inf)) for b in data["batches"])
    assert gamma >= recomputed * (1 - 1e-9) - 1e-12
    S_big.set_level(gamma * (1 + 1e-9) + 1e-12)
    assert S_big.contains(sol.theta, TOL)
    below = gamma * (1 - 1e-3)
    S_big.set_level(below)
    try:
        empty = S_big.is_empty(tol=TOL)
    except SolverBackendError:
        empty = None  # undecided: allowed only without a clear gap (below)
    if empty:
        assert P.exact_point(below) is None, "is_empty, but the oracle found an exact point"
    if raw_radius(P, below) < -CLEAR:
        assert empty, "a clear gap below the least level, but no proof of emptiness"
