"""Issue 15 on quadratic sets: the lean append stores what the validating one stores and refuses
what it refuses; pruning never changes a membership answer."""

from __future__ import annotations

import numpy as np
import pytest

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

    calls = []
    original = QuadraticSet.add_quadratic

    def record(self, A, B, C, t=None, *, tag=None, prior=False):
        calls.append((np.array(A), np.array(B), np.array(C), t,
                      None if tag is None else np.array(tag)))
        return original(self, A, B, C, t, tag=tag, prior=prior)

    config = apply_overrides(load_config("spacecraft"), ["simulation.duration=150"])
    mp = pytest.MonkeyPatch()
    mp.setattr(QuadraticSet, "add_quadratic", record)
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
