"""Issue 15 on quadratic sets: the lean append stores what the validating one stores and refuses
what it refuses; pruning never changes a membership answer."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from unfalsified_opt.errors import InvalidInputError
from unfalsified_opt.sets.quadratic import QuadraticSet

BOX = ([5e-6, 0.0], [1e4, 1e4])
SCALE = [1.0, 10.0]


@pytest.fixture(scope="module")
def recorded_stream():
    """The rows the spacecraft azimuth channel streams in its first 150 s (its safe-mode
    controller is falsified at about 106 s), as the loop passed them."""
    from unfalsified_opt.config import apply_overrides, load_config
    from unfalsified_opt.scenarios import spacecraft

    calls, depth = [], [0]
    full, lean = QuadraticSet.add_quadratic, QuadraticSet.add_quadratic_lean

    def recording(method):
        # whichever append the loop uses; the outermost call only (lean may delegate)
        def record(self, A, B, C, t=None, **kwargs):
            if depth[0] == 0:
                calls.append((np.array(A), np.array(B), np.array(C), t,
                              None if kwargs.get("tag") is None else np.array(kwargs["tag"])))
            depth[0] += 1
            try:
                return method(self, A, B, C, t, **kwargs)
            finally:
                depth[0] -= 1
        return record

    config = apply_overrides(load_config("spacecraft"), ["simulation.duration=150"])
    mp = pytest.MonkeyPatch()
    mp.setattr(QuadraticSet, "add_quadratic", recording(full))
    mp.setattr(QuadraticSet, "add_quadratic_lean", recording(lean))
    try:
        spacecraft.simulate_channel(config, "azimuth", rng=np.random.default_rng(1))
    finally:
        mp.undo()
    assert len(calls) == 150
    return calls


def _pair():
    return (QuadraticSet.box(*BOX, scale=SCALE), QuadraticSet.box(*BOX, scale=SCALE))


def _same_rows(a: QuadraticSet, b: QuadraticSet) -> None:
    ra, rb = a.rows(), b.rows()
    for name in ("Q", "rho", "kind", "t", "tag"):
        x, y = getattr(ra, name), getattr(rb, name)
        assert x.dtype == y.dtype and x.shape == y.shape
        assert np.array_equal(x, y, equal_nan=True), name


def test_lean_append_stores_the_same_rows_and_gives_the_same_events(recorded_stream):
    full, lean = _pair()
    previous = np.array([10.0, 30.0])
    events = 0
    for A, B, C, t, tag in recorded_stream:
        got_full = full.add_quadratic(A, B, C, t, tag=tag)
        got_lean = lean.add_quadratic_lean(A, B, C, t, tag=tag)
        assert got_full == got_lean
        if full.worst_violation(previous, got_full.start)[0] > 0:
            a = full.deepest_point(previous=previous)
            b = lean.deepest_point(previous=previous)
            assert a.status == b.status and a.certified and b.certified
            assert np.array_equal(a.theta, b.theta) and a.figure == b.figure
            previous = a.theta
            events += 1
    _same_rows(full, lean)
    assert full.n_constraints == 150 * 38 and events >= 1


def test_lean_append_takes_unstamped_untagged_and_plain_inputs(recorded_stream):
    A, B, C, _, _ = recorded_stream[-1]
    full, lean = _pair()
    full.add_quadratic(A, B, C)
    lean.add_quadratic_lean(A, B, C)
    full.add_quadratic(A[0].tolist(), B[0].tolist(), float(C[0]), 3, tag=7)  # general path
    lean.add_quadratic_lean(A[0].tolist(), B[0].tolist(), float(C[0]), 3, tag=7)
    _same_rows(full, lean)


@pytest.mark.parametrize("bad", ["nan_A", "inf_B", "nan_C", "shape_A", "shape_B", "shape_C",
                                 "asymmetric", "nan_t", "inf_t", "huge_tag", "float_tag",
                                 "complex_A"])
def test_lean_append_refuses_what_add_quadratic_refuses(recorded_stream, bad):
    A, B, C, t, tag = (x.copy() if isinstance(x, np.ndarray) else x
                       for x in recorded_stream[-1])
    if bad == "nan_A":
        A[3, 0, 1] = A[3, 1, 0] = np.nan
    elif bad == "inf_B":
        B[5, 1] = np.inf
    elif bad == "nan_C":
        C[0] = np.nan
    elif bad == "shape_A":
        A = A[:, :1]
    elif bad == "shape_B":
        B = B[:-1]
    elif bad == "shape_C":
        C = C[:, None]
    elif bad == "asymmetric":
        A[2, 0, 1] += 1e-3 * np.abs(A[2]).max()
    elif bad == "nan_t":
        t = float("nan")
    elif bad == "inf_t":
        t = float("inf")
    elif bad == "huge_tag":
        tag[4] = 2**60
    elif bad == "float_tag":
        tag = tag + 0.5
    elif bad == "complex_A":
        A = A + 1e-3j
    full, lean = _pair()
    full.add_quadratic(*recorded_stream[0][:3], recorded_stream[0][3], tag=recorded_stream[0][4])
    lean.add_quadratic_lean(*recorded_stream[0][:3], recorded_stream[0][3],
                            tag=recorded_stream[0][4])
    with pytest.raises(InvalidInputError) as expected:
        full.add_quadratic(A, B, C, t, tag=tag)
    with pytest.raises(InvalidInputError) as got:
        lean.add_quadratic_lean(A, B, C, t, tag=tag)
    assert str(got.value) == str(expected.value)
    _same_rows(full, lean)  # the rejected update left both sets as they were
    assert lean.n_constraints == 38


# ---------------------------------------------------------------------- pruning (SPEC §2.4)
@st.composite
def prunable_sets(draw):
    """A box and stamped rows: ellipses around a hidden centre (some large ones, implied by
    newer small ones), holes (the outside of small ellipses: nonconvex), rows far outside the
    box, in units of mixed size; and points on the rows' boundaries to probe near them."""
    n = draw(st.integers(1, 3))
    seed = draw(st.integers(0, 2**32 - 1))
    n_rows = draw(st.integers(2, 12))
    mixed = draw(st.booleans())
    rng = np.random.default_rng(seed)
    unit = 10.0 ** rng.uniform(-3, 3, n) if mixed else np.ones(n)
    centre = rng.uniform(-1, 1, n) * unit
    lower, upper = centre - 5 * unit, centre + 5 * unit
    rows, edge = [], []
    for _ in range(n_rows):
        kind = rng.choice(["ellipse", "big", "hole", "far"])
        L = rng.normal(size=(n, n))
        M = (L @ L.T + 0.2 * np.eye(n)) / unit[:, None] / unit[None, :]
        c = centre + rng.uniform(-1, 1, n) * unit
        r2 = {"ellipse": rng.uniform(0.3, 3.0), "big": rng.uniform(20.0, 200.0),
              "hole": rng.uniform(0.01, 0.2), "far": rng.uniform(0.3, 3.0)}[kind]
        if kind == "far":
            c = centre + rng.choice([-1, 1], n) * unit * rng.uniform(20, 60, n)
        sign = -1.0 if kind == "hole" else 1.0
        rows.append((sign * M, sign * (M @ c), sign * (float(c @ M @ c) - r2)))
        u = rng.normal(size=n)
        edge.append(c + u * np.sqrt(r2 / float(u @ M @ u)))  # on the row's boundary
    stamps = rng.permutation(n_rows).astype(float)
    if draw(st.booleans()):
        stamps[rng.integers(n_rows)] = np.nan  # an unstamped row: never forgotten
    return lower, upper, rows, stamps, np.array(edge), rng


def _build(lower, upper, rows, stamps):
    S = QuadraticSet.box(lower, upper)
    for (A, B, C), t in zip(rows, stamps, strict=True):
        S.add_quadratic(A, B, C, t=None if np.isnan(t) else float(t))
    return S


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(prunable_sets(), st.sampled_from([None, 2.5, 6.0]))
def test_box_pruning_never_changes_a_membership_answer(drawn, forget):
    """prune(method="box") alone and then forget_before(t): every contains(θ, tol′), tol′ ∈
    {0, 1e-8}, as without pruning, at random points, at points on and within 1e-12–1e-2 of
    the rows' boundaries, and near the deepest point."""
    lower, upper, rows, stamps, edge, rng = drawn
    S, original = _build(lower, upper, rows, stamps), _build(lower, upper, rows, stamps)
    dropped = S.prune(method="box")
    event("rows pruned" if dropped else "nothing pruned")
    assert S.n_constraints == original.n_constraints - dropped
    span = upper - lower
    points = [rng.uniform(lower - 0.1 * span, upper + 0.1 * span, size=(300, lower.size)), edge]
    for _ in range(4):
        step = 10.0 ** rng.uniform(-12, -2, size=(edge.shape[0], 1))
        points.append(edge + rng.choice([-1, 1], size=edge.shape) * step * span)
    deep = original.deepest_point()
    if deep.ok:
        points.append(deep.theta + rng.normal(size=(50, lower.size)) * span * 1e-4)
    if forget is not None:
        S.forget_before(forget)
        original.forget_before(forget)
    compared = 0
    for p in np.vstack(points):
        kept = S.values(p)
        for tol in (0.0, 1e-8):
            # Where a kept row's computed value lies within the rounding bound of tol,
            # contains(θ, tol) is ambiguous whether or not anything was pruned: the same
            # stored row evaluates an ulp differently as the matrix holding it changes size
            # (BLAS kernels), e.g. 0.0 against 1.7e-18 on a boundary point. Those points
            # say nothing about pruning; points near the *dropped* rows' boundaries do.
            if np.any(np.abs(kept - tol) <= S.rounding_bound(p)) or \
                    abs(S.box_violation(p) - tol) <= 1e-15 * (1 + np.max(np.abs(p))):
                continue
            compared += 1
            assert S.contains(p, tol) == original.contains(p, tol), (p.tolist(), tol, forget)
    assert compared >= 600


def test_box_pruning_drops_what_the_newer_rows_imply_and_keeps_the_rest():
    S = QuadraticSet.box([-10.0, -10.0], [10.0, 10.0])
    S.add_quadratic(np.eye(2), [0.0, 0.0], -100.0, t=0.0)  # |θ| ≤ 10: implied by the next
    S.add_quadratic(np.eye(2), [0.0, 0.0], -1.0, t=1.0)  # |θ| ≤ 1
    S.add_quadratic(-np.eye(2), [-5.0, 5.0], -49.0, t=0.5)  # outside |θ − (5, −5)| ≤ 1
    S.add_quadratic(np.eye(2), [0.0, 0.0], -4.0, t=0.2)  # |θ| ≤ 2
    S.add_quadratic(-np.eye(2), [0.0, 0.0], 0.01, t=2.0)  # the hole |θ| ≥ 0.1: kept
    older = S.copy()
    assert S.prune(method="box") == 3
    assert S.rows().t.tolist() == [1.0, 2.0]
    # implied only by an older row: forgetting that row would need this one back
    older._drop(np.array([False, True, False, False, False]))
    assert older.prune(method="box") == 1  # the hole far outside |θ| ≤ 2 goes
    with pytest.raises(InvalidInputError):
        S.prune(method="lp")


@pytest.mark.parametrize("name", ["event_0000", "event_0011"])
def test_box_pruning_on_spacecraft_events_keeps_the_answers(recorded_stream, name):
    """On the recorded stream's set (5,700 rows) box pruning drops rows and changes neither
    membership on a grid nor the certification of the deepest point."""
    S, _ = _pair()
    for A, B, C, t, tag in recorded_stream:
        S.add_quadratic_lean(A, B, C, t, tag=tag)
    original = S.copy()
    dropped = S.prune(method="box")
    assert 0 < dropped < original.n_constraints
    grid = np.stack(np.meshgrid(np.geomspace(1e-2, 1e2, 60), np.geomspace(1e-1, 1e3, 60)),
                    -1).reshape(-1, 2)
    assert [S.contains(p) for p in grid] == [original.contains(p) for p in grid]
    deep = S.deepest_point(previous=[1.0, 20.0])
    assert deep.ok and original.certify(deep.theta).certified
