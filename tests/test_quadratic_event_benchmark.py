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

import functools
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
RATIO = {"spacecraft": 30.0, 5_000: 55.0, 50_000: 25.0, ("convex", 5_000): 9.0,
         ("convex", 50_000): 7.0}
"""Asserted bounds on (median quadratic event) / (median polytope event), in CPU time (see
``_measure``). The issue's target is 5; it is met only for convex sets. Measured on 2 shared
cores at load average ≈ 2 (2026-12-16, two runs, after the polytope event's own speed-up,
which raised every ratio): spacecraft 17.5–18.3×, synthetic 5k 34×, synthetic 50k 14×,
convex 5k 5.3–5.5×, convex 50k 3.7–3.8×. The bounds are about 1.6 times those."""


def _synthetic(rows: int, seed: int = 11, convex: bool = False) -> QuadraticSet:
    """Σₖ (aₖᵀθ − bₖ)² ≤ t·1 (convex) and Σₖ (cₖᵀθ − dₖ)² ≥ t·1e-3 (nonconvex), running sums,
    one of each per sample. ``convex``: the second is a budget Σₖ (cₖᵀθ − dₖ)² ≤ t·1 as well:
    the sets the SQP fast path serves (``select/quadratic_sqp.py``; nonconvex sets keep the
    convex–concave procedure)."""
    rng = np.random.default_rng(seed)
    theta_true = np.array([2e-3, 30.0])
    unit = np.array([1e-3, 10.0])
    k = rows // 2

    def running(level):  # Σₖ (aₖᵀθ − bₖ)² − t·level as (A, B, C) per k
        a = rng.normal(size=(k, 2)) / unit
        b = a @ theta_true + rng.normal(scale=0.3, size=k)
        return (np.cumsum(a[:, :, None] * a[:, None, :], axis=0),
                np.cumsum(a * b[:, None], axis=0), np.cumsum(b * b - level))

    first = running(1.0)
    sign, second = (1.0, running(1.0)) if convex else (-1.0, running(1e-3))
    S = QuadraticSet.box([5e-6, 0.0], [1e4, 1e4], scale=unit, capacity=rows)
    A, B, C = (np.stack([f, sign * g], axis=1).reshape(2 * k, *f.shape[1:])
               for f, g in zip(first, second, strict=True))
    S.add_quadratic(A, B, C, t=np.repeat(np.arange(k, dtype=float), 2))
    assert S.contains(theta_true) and (("nonconvex" in S.kinds()) != convex)
    return S


def _synthetic_convex(rows: int) -> QuadraticSet:
    return _synthetic(rows, seed=12, convex=True)


def _prefix(S: QuadraticSet, rows: int) -> QuadraticSet:
    out = S.copy()
    out._rows.truncate(rows)
    return out


def _synthetic_events(rows: int, count: int = 4, build=None):
    """Events on sets of `rows`, 0.98·rows, ...: each from the deepest point 2 % earlier."""
    full = (build or _synthetic)(rows)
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


def _timed(fn):
    """(result, wall seconds, CPU seconds of this process)."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = fn()
    return result, time.perf_counter() - wall, time.process_time() - cpu


def _measure(events):
    """Per event, the median wall and CPU time of the quadratic event and of the polytope
    event of its row count, the two alternated call by call; every quadratic answer must be
    certified. The ratio is asserted on CPU time: on 2 cores shared with other jobs the wall
    time of the quadratic event (many small NumPy calls) grows with the load average much
    more than the polytope event's (measured 12× at load 3 and 80× at load 5 in wall time)."""
    polytopes = {}
    wall, cpu, ok = {"q": [], "p": []}, {"q": [], "p": []}, 0
    for S, previous, hint in events:
        rows = S.n_constraints
        if rows not in polytopes:
            polytopes[rows] = _polytope_event(rows)
        chebyshev = polytopes[rows]
        event = functools.partial(S.deepest_point, previous=previous, working_set=hint)
        samples = {"q": [], "p": []}
        for _ in range(REPEATS):
            sol, w_q, c_q = _timed(event)
            centre, w_p, c_p = _timed(chebyshev)
            samples["q"].append((w_q, c_q))
            samples["p"].append((w_p, c_p))
        assert centre.ok
        ok += int(sol.ok and sol.certified and S.certify(sol.theta).certified)
        for key, values in samples.items():
            values = np.asarray(values)
            wall[key].append(float(np.median(values[:, 0])))
            cpu[key].append(float(np.median(values[:, 1])))
    return ({k: np.asarray(v) for k, v in wall.items()},
            {k: np.asarray(v) for k, v in cpu.items()}, ok)


def _report(name, events, wall, cpu, ok):
    rows = [S.n_constraints for S, _, _ in events]
    ratio = float(np.median(cpu["q"]) / np.median(cpu["p"]))
    per_event = cpu["q"] / cpu["p"]
    print(f"\n{name}: {len(events)} events, rows {min(rows)}–{max(rows)}, certified {ok}/"
          f"{len(events)} | deepest point wall median {1e3 * np.median(wall['q']):.2f} ms, max "
          f"{1e3 * np.max(wall['q']):.2f} ms (CPU {1e3 * np.median(cpu['q']):.2f}, max "
          f"{1e3 * np.max(cpu['q']):.2f}) | polytope Chebyshev wall median "
          f"{1e3 * np.median(wall['p']):.3f} ms (CPU {1e3 * np.median(cpu['p']):.3f}) | ratio of "
          f"medians: CPU {ratio:.1f}× (per event {per_event.min():.1f}–{per_event.max():.1f}×), "
          f"wall {np.median(wall['q']) / np.median(wall['p']):.1f}×")
    return ratio


def test_spacecraft_events_against_the_polytope_event(tmp_path):
    events = _spacecraft_events(tmp_path / "spacecraft")
    assert len(events) >= 8
    wall, cpu, ok = _measure(events)
    ratio = _report("spacecraft (captured)", events, wall, cpu, ok)
    assert ok == len(events)
    assert ratio <= RATIO["spacecraft"]


@pytest.mark.parametrize("rows", [5_000, 50_000])
def test_synthetic_events_against_the_polytope_event(rows):
    events = _synthetic_events(rows)
    wall, cpu, ok = _measure(events)
    ratio = _report(f"synthetic {rows}", events, wall, cpu, ok)
    assert ok == len(events)
    assert ratio <= RATIO[rows]


@pytest.mark.parametrize("rows", [5_000, 50_000])
def test_convex_events_against_the_polytope_event(rows):
    events = _synthetic_events(rows, build=_synthetic_convex)
    wall, cpu, ok = _measure(events)
    ratio = _report(f"synthetic convex {rows}", events, wall, cpu, ok)
    assert ok == len(events)
    assert ratio <= RATIO[("convex", rows)]

