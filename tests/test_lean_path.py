"""The lean per-sample path (issue 15, item 1) stores what the validating path stores, bit for bit,
and refuses what it refuses, with the same exception and message."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unfalsified_opt import HalfspaceSet
from unfalsified_opt.config import apply_overrides, load_config
from unfalsified_opt.errors import InvalidInputError
from unfalsified_opt.loop import Supervisor, SupervisorConfig
from unfalsified_opt.scenarios.robot_arm import ArmCase, simulate_case
from unfalsified_opt.sets.halfspace import Rows

ROW_FIELDS = ("G", "c", "w", "norm", "t", "tag")


def same_rows(a: Rows, b: Rows) -> bool:
    """Bit for bit (NaN time stamps compare equal)."""
    return all(np.array_equal(getattr(a, f), getattr(b, f), equal_nan=getattr(a, f).dtype.kind
                              == "f") and getattr(a, f).dtype == getattr(b, f).dtype
               for f in ROW_FIELDS)


def event_fields(event) -> tuple:
    """Everything an event says except how long its solve took."""
    return (event.t, event.kind, event.n_constraints, event.figure, event.solver, event.status,
            event.n_solves, event.level, event.violation, event.tag, event.theta.tobytes())


def same_event(a, b) -> bool:
    fa, fb = event_fields(a), event_fields(b)
    return all(x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
               for x, y in zip(fa, fb, strict=True))


def box4():
    return HalfspaceSet.box(-100.0 * np.ones(4), 100.0 * np.ones(4), capacity=16)


# ------------------------------------------------------------------ a recorded robot-arm stream
@pytest.fixture(scope="module")
def recorded_run():
    """A 1 s robot-arm run (ideal actuator, one data reset, several events) through the lean
    path, with every observe_slabs call and the stored rows at every event recorded."""
    config = apply_overrides(load_config("robot-arm"), ["simulation.duration=1.0"])
    stream, snapshots = [], []
    original = Supervisor.observe_slabs

    def recording(self, t, A, b, width, tag=None):
        stream.append((t, A.copy(), np.array(b, dtype=float), np.array(width, dtype=float),
                       np.array(tag)))
        return original(self, t, A, b, width, tag=tag)

    Supervisor.observe_slabs = recording
    try:
        result = simulate_case(config, ArmCase("unfalsified", math.inf),
                               wrap_rule=lambda rule: _Snapshots(rule, snapshots))
    finally:
        Supervisor.observe_slabs = original
    return config, stream, result, snapshots


class _Snapshots:
    """A selection rule that records the set's rows at every selection, then selects."""

    def __init__(self, inner, out: list):
        self.inner, self.out = inner, out
        self.solver = getattr(inner, "solver", None)
        self.name = getattr(inner, "name", "chebyshev")

    def select(self, S, previous, hint):
        self.out.append(S.rows())
        return self.inner.select(S, previous, hint)


def test_the_recorded_stream_gives_identical_rows_and_events_on_both_paths(recorded_run,
                                                                            monkeypatch):
    config, stream, lean_result, lean_snapshots = recorded_run
    assert len(stream) == 1000 and len(lean_result.events) >= 5
    # the same run with the loop's lean appends replaced by the validating ones
    monkeypatch.setattr(HalfspaceSet, "add_slabs_lean", HalfspaceSet.add_slabs)
    snapshots = []
    result = simulate_case(config, ArmCase("unfalsified", math.inf),
                           wrap_rule=lambda rule: _Snapshots(rule, snapshots))
    assert len(result.events) == len(lean_result.events)
    assert all(same_event(a, b) for a, b in zip(result.events, lean_result.events, strict=True))
    assert len(snapshots) == len(lean_snapshots) >= 5
    assert all(same_rows(a, b) for a, b in zip(snapshots, lean_snapshots, strict=True))
    for name in ("theta_hat", "q", "u"):  # the closed loop itself is unchanged
        assert np.array_equal(getattr(result, name), getattr(lean_result, name),
                              equal_nan=True), name


def test_the_recorded_stream_replayed_into_sets_stores_identical_rows(recorded_run):
    _, stream, _, _ = recorded_run
    lean, validating = box4(), box4()
    for k, (t, A, b, width, tag) in enumerate(stream):
        lean_slice = lean.add_slabs_lean(A, b, width, t, tag=tag)
        assert validating.add_slabs(A, b, width, t, tag=tag) == lean_slice
        if k % 97 == 0:
            assert same_rows(lean.rows(), validating.rows())
            theta = np.random.default_rng(k).normal(size=4)
            assert lean.worst_violation(theta, lean_slice.start) == \
                validating.worst_violation(theta, lean_slice.start)
    assert lean.n_constraints == 4 * len(stream)
    assert same_rows(lean.rows(), validating.rows())


def test_replayed_supervisors_log_identical_events(recorded_run, monkeypatch):
    """The stream fed to a supervisor directly (no plant in between), lean against validating."""
    _, stream, _, _ = recorded_run

    def run():
        S = box4()
        sup = Supervisor(S, np.full(4, 0.5), SupervisorConfig(empty_policy="reset"))
        for t, A, b, width, tag in stream:
            sup.observe_slabs(t, A, b, width, tag=tag)
        return sup.events, S.rows()

    lean_events, lean_rows = run()
    monkeypatch.setattr(HalfspaceSet, "add_slabs_lean", HalfspaceSet.add_slabs)
    events, rows = run()
    assert len(events) == len(lean_events) >= 3
    assert all(same_event(a, b) for a, b in zip(events, lean_events, strict=True))
    assert same_rows(rows, lean_rows)


# ------------------------------------------------------------------ awkward but valid data
@pytest.mark.parametrize("scale", [1.0, 1e-170, 1e200, 1e-150, 1e150])
def test_extreme_scales_zero_rows_and_broadcast_forms_store_the_same_rows(scale):
    rng = np.random.default_rng(7)
    lean, validating = box4(), box4()
    for k in range(40):
        A = rng.normal(size=(3, 4)) * scale
        if k % 7 == 0:
            A[1] = 0.0  # a zero row: κ = 0
        b, width = rng.normal(size=3) * scale, rng.uniform(0, 1, size=3) * scale
        tag = None if k % 3 == 0 else (k if k % 3 == 1 else np.arange(3) + k)
        t = None if k % 5 == 0 else 0.001 * k
        forms = [(A, b, width), (A.tolist(), b.tolist(), width.tolist()),
                 (A, b, float(width[0]))]
        for args in forms:
            try:
                expected = validating.add_slabs(*args, t, tag=tag)
            except InvalidInputError as exc:
                with pytest.raises(InvalidInputError) as info:
                    lean.add_slabs_lean(*args, t, tag=tag)
                assert str(info.value) == str(exc)
                continue
            assert lean.add_slabs_lean(*args, t, tag=tag) == expected
        G, h = rng.normal(size=(2, 4)) * scale, rng.normal(size=2) * scale
        assert lean.add_halfspaces_lean(G, h, t, tag=None) == \
            validating.add_halfspaces(G, h, t, tag=None)
    assert same_rows(lean.rows(), validating.rows())


# ------------------------------------------------------------------ refusals
def _good():
    A = np.array([[1.0, 2.0, 0.5, -1.0], [0.0, 1.0, 3.0, 2.0]])
    return A, np.array([0.1, -0.2]), np.array([2.0, 4.0])


def _bad_slab_calls():
    A, b, w = _good()
    nan_A, inf_A, nan_b, inf_w, neg_w = A.copy(), A.copy(), b.copy(), w.copy(), w.copy()
    nan_A[1, 2], inf_A[0, 0], nan_b[0], inf_w[1], neg_w[0] = np.nan, np.inf, np.nan, np.inf, -1.0
    return {
        "NaN in A": (nan_A, b, w, 0.1, None),
        "inf in A": (inf_A, b, w, 0.1, None),
        "-inf in A": (-inf_A, b, w, 0.1, None),
        "NaN in b": (A, nan_b, w, 0.1, None),
        "inf in width": (A, b, inf_w, 0.1, None),
        "NaN width": (A, b, np.array([np.nan, 1.0]), 0.1, None),
        "negative width": (A, b, neg_w, 0.1, None),
        "A with 5 columns": (np.ones((2, 5)), b, w, 0.1, None),
        "A 3-D": (A[None], b, w, 0.1, None),
        "b too long": (A, np.zeros(3), w, 0.1, None),
        "width too short": (A, b, np.ones(1)[:0], 0.1, None),
        "b 2-D": (A, b[:, None], w, 0.1, None),
        "complex A": (A.astype(complex), b, w, 0.1, None),
        "t NaN": (A, b, w, float("nan"), None),
        "t inf": (A, b, w, float("inf"), None),
        "tag float": (A, b, w, 0.1, np.array([0.5, 1.0])),
        "tag too large": (A, b, w, 0.1, np.array([0, 2**60])),
        "tag wrong length": (A, b, w, 0.1, np.array([0, 1, 2])),
        "tag huge int": (A, b, w, 0.1, 2**70),
        "unstorable row": (np.array([[1e-300, 0, 0, 0], [1.0, 0, 0, 0]]),
                           np.array([1e300, 0.0]), w, 0.1, None),
    }


@pytest.mark.parametrize("case", list(_bad_slab_calls()))
def test_lean_slabs_refuse_what_add_slabs_refuses_with_the_same_error(case):
    A, b, w, t, tag = _bad_slab_calls()[case]
    validating, lean = box4(), box4()
    validating.add_slabs(*_good(), 0.0)
    lean.add_slabs_lean(*_good(), 0.0)
    before = lean.rows()
    with pytest.raises(InvalidInputError) as expected:
        validating.add_slabs(A, b, w, t, tag=tag)
    with pytest.raises(InvalidInputError) as got:
        lean.add_slabs_lean(A, b, w, t, tag=tag)
    assert str(got.value) == str(expected.value)
    assert same_rows(lean.rows(), before) and lean.n_constraints == 4


@pytest.mark.parametrize("case", ["NaN in A", "inf in A", "NaN in b", "negative width",
                                  "A with 5 columns", "t NaN", "tag too large"])
def test_the_supervisor_refuses_bad_samples_and_stays_as_it_was(case):
    A, b, w, t, tag = _bad_slab_calls()[case]
    S = box4()
    sup = Supervisor(S, np.zeros(4), SupervisorConfig())
    sup.observe_slabs(0.0, *_good())
    with pytest.raises(InvalidInputError) as expected:
        box4().add_slabs(A, b, w, t, tag=tag)
    with pytest.raises(InvalidInputError) as got:
        sup.observe_slabs(t, A, b, w, tag=tag)
    assert type(got.value) is type(expected.value)
    assert S.n_constraints == 4 and len(sup.events) == 0


@pytest.mark.parametrize("case", ["NaN in G", "inf in G", "NaN in h", "inf in h", "G 3 columns",
                                  "h too long", "t NaN", "tag float", "unstorable"])
def test_lean_halfspaces_refuse_what_add_halfspaces_refuses(case):
    G, h = np.array([[1.0, 0.0, 0.0, 2.0]]), np.array([0.5])
    nan_G, inf_G = G.copy(), G.copy()
    nan_G[0, 1], inf_G[0, 3] = np.nan, -np.inf
    calls = {"NaN in G": (nan_G, h, 0.1, None), "inf in G": (inf_G, h, 0.1, None),
             "NaN in h": (G, np.array([np.nan]), 0.1, None),
             "inf in h": (G, np.array([np.inf]), 0.1, None),
             "G 3 columns": (G[:, :3], h, 0.1, None), "h too long": (G, np.zeros(2), 0.1, None),
             "t NaN": (G, h, float("nan"), None), "tag float": (G, h, 0.1, np.array([0.5])),
             "unstorable": (np.array([[1e-300, 0, 0, 0]]), np.array([1e300]), 0.1, None)}
    G_, h_, t, tag = calls[case]
    validating, lean = box4(), box4()
    with pytest.raises(InvalidInputError) as expected:
        validating.add_halfspaces(G_, h_, t, tag=tag)
    with pytest.raises(InvalidInputError) as got:
        lean.add_halfspaces_lean(G_, h_, t, tag=tag)
    assert str(got.value) == str(expected.value)
    assert lean.n_constraints == 0
    sup = Supervisor(lean, np.zeros(4), SupervisorConfig())
    with pytest.raises(InvalidInputError):
        sup.observe_halfspaces(t, G_, h_, tag=tag)
    assert lean.n_constraints == 0


def test_the_lean_check_covers_the_new_rows_only_and_never_passes_a_nan():
    S = box4()
    S.add_slabs_lean(*_good(), 0.0)
    new = S.add_slabs_lean(np.eye(4)[:1], np.array([50.0]), np.array([1.0]), 0.001)
    worst, row = S.worst_violation(np.zeros(4), new.start)
    assert row == new.start + 1 and worst == pytest.approx(49.0)  # −θ₁ ≤ −49 at θ = 0
    S._G[new.start, 0] = np.nan
    assert S.worst_violation(np.zeros(4), new.start) == (np.inf, new.start)


# ------------------------------------------------------------------ quadratic rows (spacecraft)
def same_fields(a, b) -> bool:
    """Every array field of two row records, bit for bit (NaN equal to NaN)."""
    fields = a.__dataclass_fields__
    return all(np.array_equal(getattr(a, f), getattr(b, f),
                              equal_nan=getattr(a, f).dtype.kind == "f") for f in fields)


def test_observe_quadratic_stores_and_decides_as_the_validating_path(monkeypatch):
    """A 200 s spacecraft azimuth run (7 events) through Supervisor.observe_quadratic, whose lean
    append is QuadraticSet.add_quadratic_lean, against the same run through add_quadratic."""
    from unfalsified_opt.scenarios.spacecraft import simulate_channel
    from unfalsified_opt.sets.quadratic import QuadraticSet

    config = apply_overrides(load_config("spacecraft"), ["simulation.duration=200"])

    def run():
        snapshots = []
        result = simulate_channel(config, "azimuth", rng=np.random.default_rng(0),
                                  wrap_rule=lambda rule: _Snapshots(rule, snapshots))
        return result, snapshots

    lean_result, lean_snapshots = run()
    monkeypatch.setattr(QuadraticSet, "add_quadratic_lean", QuadraticSet.add_quadratic)
    result, snapshots = run()
    assert len(result.events) == len(lean_result.events) >= 3
    assert all(same_event(a, b) for a, b in zip(result.events, lean_result.events, strict=True))
    assert len(snapshots) == len(lean_snapshots)
    assert all(same_fields(a, b) for a, b in zip(snapshots, lean_snapshots, strict=True))


@pytest.mark.parametrize("case", ["NaN in A", "inf in B", "NaN in C", "A not symmetric",
                                  "A wrong shape"])
def test_observe_quadratic_refuses_bad_rows_and_stays_as_it_was(case):
    from unfalsified_opt.select import make_rule
    from unfalsified_opt.sets.quadratic import QuadraticSet

    A, B, C = np.eye(2)[None] * 1.0, np.zeros((1, 2)), np.array([-1.0])
    bad = {"NaN in A": (A * np.nan, B, C), "inf in B": (A, B + np.inf, C),
           "NaN in C": (A, B, C * np.nan), "A not symmetric": (A + [[0.0, 1.0], [0.0, 0.0]], B, C),
           "A wrong shape": (np.ones((1, 3, 3)), B, C)}[case]
    Q = QuadraticSet.box([-2.0, -2.0], [2.0, 2.0])
    sup = Supervisor(Q, [0.0, 0.0], SupervisorConfig(rule=make_rule("deepest"),
                                                     empty_policy="keep"))
    sup.observe_quadratic(0.0, A, B, C)
    before = Q.rows()
    with pytest.raises(InvalidInputError) as expected:
        QuadraticSet.box([-2.0, -2.0], [2.0, 2.0]).add_quadratic(*bad, 0.1)
    with pytest.raises(InvalidInputError) as got:
        sup.observe_quadratic(0.1, *bad)
    assert str(got.value) == str(expected.value)
    assert same_fields(Q.rows(), before)


# ------------------------------------------------------------------ the cached rounding bound
def test_the_cached_rounding_bound_equals_a_fresh_one_after_any_sequence_of_updates():
    """certify() keeps 4(n+2)·eps·(|ĉ| + level·ŵ) per row between calls; after appends, level
    changes, forgetting, pruning and resets it must give what a fresh copy (nothing cached)
    gives, bit for bit."""
    rng = np.random.default_rng(15)
    for trial in range(30):
        S = HalfspaceSet.box(-10.0 * np.ones(3), 10.0 * np.ones(3), capacity=16)
        t = 0.0
        for _ in range(25):
            op = rng.integers(7)
            t += 0.01
            if op <= 2:
                k = int(rng.integers(1, 4))
                A = rng.normal(size=(k, 3)) * 10.0 ** rng.integers(-3, 4)
                S.add_slabs_lean(A, A @ rng.normal(size=3), np.abs(rng.normal(size=k)) + 0.1,
                                 t)
            elif op == 3:
                G = rng.normal(size=(2, 3))
                S.add_halfspaces_lean(G, np.abs(rng.normal(size=2)) * 5.0, t)
            elif op == 4 and S._pruned_level is None:
                S.set_level(float(rng.uniform(0.5, 3.0)))
            elif op == 5:
                S.forget_before(t - 0.05)
            elif op == 6 and trial % 15 == 0 and S._pruned_level is None:
                S.prune()  # a few LPs per threshold: kept rare
            if rng.random() < 0.1:
                S.reset()
            theta = rng.normal(size=3)
            got, fresh = S.certify(theta), S.copy().certify(theta)
            assert got.max_violation == fresh.max_violation, (trial, op)
            assert got.certified == fresh.certified
