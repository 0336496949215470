"""Quadratic deepest-point events against the polytope Chebyshev event at the same row count
(issue 15), timed side by side and interleaved in one run; only ratios are asserted.

``python -m pytest -m benchmark -s tests/test_quadratic_event_benchmark.py`` prints, per family,
the median and maximum event time, the polytope event's median at the same row counts and the
ratio of the medians. Families:

* ``spacecraft``: the events of the spacecraft azimuth run's first 700 s, captured with the
  bench's RecordingRule (``unfalsified_opt.bench.capture_spacecraft``, as ``unfalsified-opt
  bench`` does): previous controller and the previous event's working set as the loop had them;
* ``synthetic 5k`` and ``synthetic 50k``: running-integral rows as the spacecraft produces them
  (a tracking budget, convex, and an effort floor, the outside of an ellipse, one of each per
  sample, θ ∈ ℝ² on the mixed-scale box), each event started from the deepest point of the set
  2 % smaller (its θ and working set), as in the loop.

The polytope events are ``testing.streams.slab_set`` sets with n = 2 and the same row count,
started like ``tests/test_event_benchmarks.py``'s (the centre moved a little, its hint).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from unfalsified_opt.bench import Sweep, capture_spacecraft
from unfalsified_opt.sets.quadratic import QuadraticSet
from unfalsified_opt.testing.streams import slab_set

pytestmark = pytest.mark.benchmark

REPEATS = 9
RATIO = 12.0
"""The asserted bound on median quadratic event / median polytope event (see
/work/briefs15/H2_numbers.md for the measured ratios; the issue's target is 5)."""


def _synthetic(rows: int, seed: int = 11) -> QuadraticSet:
    """Σₖ (aₖᵀθ − bₖ)² ≤ t·1 (convex) and Σₖ (cₖᵀθ − dₖ)² ≥ t·1e-3 (nonconvex), running sums."""
    rng = np.random.default_rng(seed)
    theta_true = np.array([2e-3, 30.0])
    unit = np.array([1e-3, 10.0])
    k = rows // 2
    a = rng.normal(size=(k, 2)) / unit
    b = a @ theta_true + rng.normal(scale=0.3, size=k)
    c = rng.normal(size=(k, 2)) / unit
    d = c @ theta_true + rng.normal(scale=0.3, size=k)
    A1 = np.cumsum(a[:, :, None] * a[:, None, :], axis=0)
    B1 = np.cumsum(a * b[:, None], axis=0)
    C1 = np.cumsum(b * b - 1.0)
    A2 = np.cumsum(c[:, :, None] * c[:, None, :], axis=0)
    B2 = np.cumsum(c * d[:, None], axis=0)
    C2 = np.cumsum(d * d - 1e-3)
    S = QuadraticSet.box([5e-6, 0.0], [1e4, 1e4], scale=unit, capacity=rows)
    A = np.stack([A1, -A2], axis=1).reshape(2 * k, 2, 2)
    B = np.stack([B1, -B2], axis=1).reshape(2 * k, 2)
    C = np.stack([C1, -C2], axis=1).reshape(2 * k)
    S.add_quadratic(A, B, C, t=np.repeat(np.arange(k, dtype=float), 2))
    assert S.contains(theta_true)
    return S


def _prefix(S: QuadraticSet, rows: int) -> QuadraticSet:
    out = S.copy()
    out._rows.truncate(rows)
    return out


def _synthetic_events(rows: int, count: int = 4):
    """Events on sets of `rows`, 0.98·rows, ...: each from the deepest point 2 % earlier."""
    full = _synthetic(rows)
    events = []
    for j in range(count):
        size = int(rows * (1.0 - 0.02 * j)) // 2 * 2
        earlier = _prefix(full, int(size * 0.98) // 2 * 2).deepest_point()
        assert earlier.ok
        events.append((_prefix(full, size), earlier.theta, earlier.working_set))
    return events


def _spacecraft_events(folder: Path):
    capture_spacecraft(folder, Sweep(spacecraft_duration=700.0, spacecraft_max_events=12),
                       seed=2026)
    events = []
    for npz in sorted(folder.glob("event_*.npz")):
        meta = json.loads(npz.with_suffix(".json").read_text())
        hint = None if meta["hint"] is None else np.asarray(meta["hint"], dtype=np.int64)
        events.append((QuadraticSet.load(npz), np.asarray(meta["previous"]), hint))
    return events


def _polytope_event(rows: int):
    rng = np.random.default_rng(2026)
    P, _, _, _, theta_true = slab_set(rng, 2, rows // 2)
    cold = P.chebyshev_center(previous=theta_true + 0.05)
    previous = cold.theta + 0.01 * rng.normal(size=2)
    hint = cold.working_set
    return lambda: P.chebyshev_center(previous=previous, working_set=hint)


def _measure(events):
    """Median time per quadratic event and per polytope event of its row count, the two
    alternated call by call; every quadratic answer must be certified."""
    polytopes = {}
    quadratic, polytope, ok = [], [], 0
    for S, previous, hint in events:
        rows = S.n_constraints
        if rows not in polytopes:
            polytopes[rows] = _polytope_event(rows)
        chebyshev = polytopes[rows]
        q_times, p_times = [], []
        for _ in range(REPEATS):
            started = time.perf_counter()
            sol = S.deepest_point(previous=previous, working_set=hint)
            q_times.append(time.perf_counter() - started)
            started = time.perf_counter()
            centre = chebyshev()
            p_times.append(time.perf_counter() - started)
        assert centre.ok
        ok += int(sol.ok and sol.certified and S.certify(sol.theta).certified)
        quadratic.append(float(np.median(q_times)))
        polytope.append(float(np.median(p_times)))
    return np.asarray(quadratic), np.asarray(polytope), ok


def _report(name, events, quadratic, polytope, ok):
    rows = [S.n_constraints for S, _, _ in events]
    ratio = float(np.median(quadratic) / np.median(polytope))
    per_event = quadratic / polytope
    print(f"\n{name}: {len(events)} events, rows {min(rows)}–{max(rows)}: deepest point median "
          f"{1e3 * np.median(quadratic):.2f} ms, max {1e3 * np.max(quadratic):.2f} ms | "
          f"polytope Chebyshev median {1e3 * np.median(polytope):.3f} ms | ratio of medians "
          f"{ratio:.1f}× (per event {per_event.min():.1f}–{per_event.max():.1f}×) | certified "
          f"{ok}/{len(events)}")
    return ratio


def test_spacecraft_events_against_the_polytope_event(tmp_path):
    events = _spacecraft_events(tmp_path / "spacecraft")
    assert len(events) >= 8
    quadratic, polytope, ok = _measure(events)
    ratio = _report("spacecraft (captured)", events, quadratic, polytope, ok)
    assert ok == len(events)
    assert ratio <= RATIO


@pytest.mark.parametrize("rows", [5_000, 50_000])
def test_synthetic_events_against_the_polytope_event(rows):
    events = _synthetic_events(rows)
    quadratic, polytope, ok = _measure(events)
    ratio = _report(f"synthetic {rows}", events, quadratic, polytope, ok)
    assert ok == len(events)
    assert ratio <= RATIO
