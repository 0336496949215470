"""Set invariants as Hypothesis properties (STYLE.md §5): monotone shrinking, certified centres,
pruning never changes membership, exact persistence, forgetting equals never having seen.

Hypothesis draws the structure (dimension, row count, how tight the slabs are, their scale) and a
seed; the numbers themselves come from ``numpy.random.default_rng(seed)``. ``derandomize=True``
makes every run draw the same examples, so a failure reproduces.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog, nnls

from unfalsified_opt import HalfspaceSet, Status, available_solvers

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
    scale = draw(st.sampled_from([1e-2, 1.0, 1e3]))    # row units must not matter
    loose = draw(st.sampled_from([0.0, 0.5]))          # share of very wide (redundant) slabs
    box = draw(st.sampled_from([3.0, 3.0, 1e4]))       # a huge prior box tests the trust region
    rng = np.random.default_rng(seed)
    theta_true = rng.uniform(-1.0, 1.0, n)
    batches = []
    for k, m in enumerate(sizes):
        A = rng.normal(size=(m, n)) * rng.uniform(0.1, 10.0, size=(m, 1)) * scale
        width = rng.uniform(0.2, 1.0, m) * np.linalg.norm(A, axis=1)
        width[rng.random(m) < loose] *= 50.0
        b = A @ theta_true + rng.uniform(-spread, spread, m) * width
        batches.append(dict(A=A, b=b, width=width, t=float(k)))
    return dict(n=n, batches=batches, seed=seed, theta_true=theta_true, box=box)


def build(data, batches=None) -> HalfspaceSet:
    S = HalfspaceSet.box(np.full(data["n"], -data["box"]), np.full(data["n"], data["box"]),
                         capacity=16)
    for batch in data["batches"] if batches is None else batches:
        S.add_slabs(batch["A"], batch["b"], batch["width"], t=batch["t"], tag=int(batch["t"]))
    return S


def independent_radius(S: HalfspaceSet, theta) -> float:
    rows = S.rows()
    slack = rows.rhs(S.level) - rows.G @ theta
    directional = np.linalg.norm(rows.G, axis=1) > 0
    box = min(np.min(theta - S.lower), np.min(S.upper - theta))
    return float(min(box, np.min(slack[directional], initial=np.inf)))


def reference_radius(S: HalfspaceSet) -> float:
    """max δ s.t. Gθ + δ ≤ ĥ and the box, by HiGHS on all rows at once (an independent path)."""
    rows, n = S.rows(), S.n
    A = np.vstack([np.hstack([rows.G, np.ones((S.n_constraints, 1))]),
                   np.hstack([np.eye(n), np.ones((n, 1))]),
                   np.hstack([-np.eye(n), np.ones((n, 1))])])
    b = np.concatenate([rows.rhs(S.level), S.upper, -S.lower])
    res = linprog(np.r_[np.zeros(n), -1.0], A_ub=A, b_ub=b, bounds=(None, None), method="highs")
    assert res.status == 0
    return float(-res.fun)


def probe_points(S: HalfspaceSet, rng, inside=None, radius=None, k=40) -> np.ndarray:
    """Uniform points around the box and around the data; points on rays from ``inside`` at
    the exit distance (computed here from ``S.rows()``) times 1 ± ε for ε from 1e-12 to 1e-2;
    and, given the Chebyshev ``radius`` of ``inside``, points at radius·(1 ± ε) in random
    directions."""
    n = S.n
    points = [rng.uniform(S.lower - 0.5, S.upper + 0.5, size=(k, n)),
              rng.uniform(-2.0, 2.0, size=(k, n))]
    if inside is not None and radius is not None:
        directions = rng.normal(size=(k, n))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        for eps in (-1e-6, -1e-9, 0.0, 1e-9, 1e-6):
            points.append(inside + directions * radius * (1 + eps))
    if inside is not None:
        rows = S.rows()
        slack = rows.rhs(S.level) - rows.G @ inside
        G = np.vstack([rows.G, np.eye(n), -np.eye(n)])
        slack = np.concatenate([slack, S.upper - inside, inside - S.lower])
        directions = rng.normal(size=(k, n))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        for d in directions:
            rate = G @ d
            exit_distance = np.min(slack[rate > 0] / rate[rate > 0])
            for eps in (1e-12, 1e-9, 3e-9, 1e-8, 2e-8, 1e-6, 1e-2):
                points.append([inside + d * exit_distance * (1 + eps),
                               inside + d * exit_distance * (1 - eps)])
    return np.vstack([np.reshape(p, (-1, n)) for p in points])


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
@settings(max_examples=120, **COMMON)
@given(slab_batches(max_batches=3))
def test_adding_rows_never_enlarges_the_set(data):
    rng = np.random.default_rng(data["seed"])
    S = build(data, data["batches"][:1])
    later = build(data, data["batches"][1:])  # the later batches on their own
    points = probe_points(S, rng, inside=data["theta_true"])
    before = {tol: [S.contains(p, tol) for p in points] for tol in (0.0, 1e-8)}
    for batch in data["batches"][1:]:
        S.add_slabs(batch["A"], batch["b"], batch["width"], t=batch["t"])
    for tol, was_in in before.items():
        for p, was in zip(points, was_in, strict=True):
            now = S.contains(p, tol)
            assert not now or was  # nothing outside comes back in
            assert now == (was and later.contains(p, tol))  # membership of an intersection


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


@settings(max_examples=60, **COMMON)
@given(slab_batches(), st.sampled_from([1.0, 0.7, 2.5]), st.booleans(), st.booleans())
def test_save_load_is_exact(data, level, forget, prune):
    rng = np.random.default_rng(data["seed"])
    S = build(data, [])
    S.add_halfspaces(rng.normal(size=(2, data["n"])), [4.0, 5.0], t=-1.0, prior=True)
    for batch in data["batches"]:
        S.add_slabs(batch["A"], batch["b"], batch["width"], t=batch["t"], tag=int(batch["t"]))
    S.add_halfspaces(np.zeros((1, data["n"])), [1.0])  # a zero row, unstamped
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
    for p in probe_points(S, rng, inside=None, k=200):
        assert loaded.contains(p) == S.contains(p)
        assert loaded.slack(p).tobytes() == S.slack(p).tobytes()
    # The same stored data gives the same selection, bit for bit.
    first, second = S.chebyshev_center(), loaded.chebyshev_center()
    assert first.status == second.status
    if first.theta is not None:
        assert first.theta.tobytes() == second.theta.tobytes()


# ---------------------------------------------------------------------------- with solvers
@settings(max_examples=150, **COMMON)
@given(slab_batches(max_batches=3, max_rows=20),
       st.sampled_from(sorted(available_solvers())),
       st.sampled_from(["working_set", "full"]),
       st.sampled_from([None, "inside", "far"]))
def test_every_centre_is_certified(data, solver, strategy, previous_kind):
    S = build(data)
    r_ref = reference_radius(S)
    assume(abs(r_ref) > 1e-6)  # a set of radius ~0 is legitimately either answer
    rng = np.random.default_rng(data["seed"])
    previous = {None: None, "inside": data["theta_true"],
                "far": rng.uniform(-6.0, 6.0, data["n"])}[previous_kind]
    sol = S.chebyshev_center(solver, previous=previous, strategy=strategy)
    event("empty" if r_ref < 0 else "non-empty")
    if r_ref < 0:
        assert sol.status == Status.INFEASIBLE and sol.theta is None
        assert sol.figure >= r_ref - 1e-7  # an upper bound on the signed radius
        return
    assert sol.ok and sol.certified and sol.status.has_solution
    assert sol.max_violation <= 1e-8
    assert S.contains(sol.theta)
    assert abs(sol.figure - independent_radius(S, sol.theta)) <= 1e-12
    assert sol.figure <= r_ref + 1e-9 * (1 + r_ref)
    assert sol.figure >= (1 - RHO) * r_ref - 1e-7


@settings(max_examples=80, **COMMON)
@given(slab_batches(max_batches=2, max_rows=25), st.sampled_from(sorted(available_solvers())),
       st.floats(0.0, 8.0))
def test_projection_is_certified_and_optimal(data, solver, distance):
    S = build(data)
    assume(reference_radius(S) > 1e-6)
    rng = np.random.default_rng(data["seed"])
    direction = rng.normal(size=S.n)
    point = data["theta_true"] + distance * direction / np.linalg.norm(direction)
    margin = 1e-7
    sol = S.project(point, solver, margin=margin)
    assert sol.ok and sol.certified and S.contains(sol.theta)
    assert np.isclose(sol.figure, np.linalg.norm(sol.theta - point), rtol=1e-12, atol=1e-15)
    if S.contains(point, tol=0.0):
        assert sol.figure == 0.0
        return
    # Optimality (KKT) for the set shrunk by the margin: p − x = Σ λᵢ gᵢ over the rows active at
    # x, with λ ≥ 0. Checked with non-negative least squares on rows from S.rows() and the box.
    rows, n = S.rows(), S.n
    G = np.vstack([rows.G, np.eye(n), -np.eye(n)])
    h = np.concatenate([rows.rhs(S.level) - margin * (np.linalg.norm(rows.G, axis=1) > 0),
                        S.upper - margin, margin - S.lower])
    slack = h - G @ sol.theta
    assert slack.min() >= -1e-8
    active = slack <= 1e-6 * max(1.0, sol.figure)
    _, residual = nnls(G[active].T, point - sol.theta)
    assert residual <= 1e-6 * sol.figure


@settings(max_examples=100, **COMMON)
@given(slab_batches(max_batches=4, max_rows=20), st.booleans())
def test_certified_radius_never_grows_as_rows_arrive(data, tie_break):
    S = build(data, [])
    radii, empty_seen = [], False
    for batch in data["batches"]:
        S.add_slabs(batch["A"], batch["b"], batch["width"], t=batch["t"])
        sol = S.chebyshev_center(tie_break=tie_break)
        if sol.status == Status.INFEASIBLE:
            empty_seen = True
            continue
        assert not empty_seen, "an empty set became non-empty by adding rows"
        assert sol.ok
        radii.append(sol.figure)
    # Without tie-break the figure is the maximal radius (to solver accuracy); with it, it is
    # between (1 − ρ) and 1 times that.
    allowance = 1.0 if not tie_break else 1.0 / (1 - RHO)
    for earlier, later in zip(radii, radii[1:], strict=False):
        assert later <= earlier * allowance + 1e-8


@settings(max_examples=80, **COMMON)
@given(slab_batches(max_batches=2, max_rows=25), st.sampled_from([1.0, 0.8, 1.6]))
def test_prune_never_changes_membership(data, level):
    S = build(data)
    S.set_level(level)
    original = S.copy()
    dropped = S.prune()
    event("rows pruned" if dropped else "nothing pruned")
    assert S.n_constraints == original.n_constraints - dropped
    rng = np.random.default_rng(data["seed"])
    centre = original.chebyshev_center(tie_break=False)
    inside, radius = (centre.theta, centre.figure) if centre.ok else (None, None)
    points = probe_points(original, rng, inside=inside, radius=radius)
    if inside is not None:  # the boundary of the pruned set too: where a missing row would show
        points = np.vstack([points, probe_points(S, rng, inside=inside)])
    for p in points:
        for tol in (0.0, 1e-9, 1e-8):
            assert S.contains(p, tol) == original.contains(p, tol), (p, tol)


@settings(max_examples=100, **COMMON)
@given(slab_batches(max_batches=2, max_rows=25))
def test_least_level_is_the_emptiness_threshold(data):
    S = build(data)
    S_big = HalfspaceSet.box(np.full(S.n, -50.0), np.full(S.n, 50.0))
    for batch in data["batches"]:
        S_big.add_slabs(batch["A"], batch["b"], batch["width"])
    sol = S_big.least_level()
    assert sol.certified and sol.figure >= 0
    gamma = sol.figure
    recomputed = max(np.max(np.abs(b["A"] @ sol.theta - b["b"]) / b["width"])
                     for b in data["batches"])
    assert np.isclose(gamma, recomputed, rtol=1e-9, atol=1e-12)
    S_big.set_level(gamma * (1 + 1e-9) + 1e-12)
    assert S_big.contains(sol.theta)
    assume(gamma > 0.05)
    S_big.set_level(gamma * (1 - 1e-3))
    assert S_big.is_empty()
