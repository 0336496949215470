"""The SQP fast path against the convex–concave procedure on convex quadratic events.

    python scripts/quadratic_fast_path.py

The benchmark's convex families (tests/test_quadratic_event_benchmark.py: two running tracking
budgets per sample on the spacecraft's mixed-scale box, 5,000 and 50,000 rows, four events
each from the deepest point of the set 2 % smaller), each event solved with the fast path and
with it switched off (the procedure alone), alternately, seven times; CPU-time medians, the
polytope event of the same row count for scale, and the largest relative difference of the
figures (docs/engine.md §6).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_quadratic_event_benchmark import (  # noqa: E402
    _polytope_event,
    _synthetic_convex,
    _synthetic_events,
)

import unfalsified_opt.select.quadratic as quadratic  # noqa: E402


def _off(geo, x0, hint, stats, tol):
    """The fast path reporting no convergence at once: the procedure answers alone."""
    return x0, geo.values(x0), np.zeros(0, dtype=np.int64), False


def main(repeats: int = 7) -> None:
    fast = quadratic.deepest_sqp
    try:
        for rows in (5_000, 50_000):
            _compare(rows, repeats, fast)
    finally:
        quadratic.deepest_sqp = fast


def _compare(rows: int, repeats: int, fast) -> None:
    events = _synthetic_events(rows, build=_synthetic_convex)
    polytope = _polytope_event(rows)
    times = {"sqp": [], "procedure": [], "polytope": []}
    figures = {"sqp": [], "procedure": []}
    for _ in range(repeats):
        for S, previous, hint in events:
            for name, path in (("sqp", fast), ("procedure", _off)):
                quadratic.deepest_sqp = path
                started = time.process_time()
                sol = S.deepest_point(previous=previous, working_set=hint)
                times[name].append(time.process_time() - started)
                figures[name].append(sol.figure)
                if not sol.certified:
                    raise SystemExit(f"uncertified answer ({name}, {rows} rows)")
            started = time.process_time()
            polytope()
            times["polytope"].append(time.process_time() - started)
    med = {k: float(np.median(v)) for k, v in times.items()}
    diff = max(abs(a - b) / abs(b) for a, b in zip(figures["sqp"], figures["procedure"],
                                                      strict=True))
    print(f"{rows} rows: SQP {med['sqp'] * 1e3:.3f} ms ({med['sqp'] / med['polytope']:.1f}× "
          f"the polytope event), procedure {med['procedure'] * 1e3:.3f} ms "
          f"({med['procedure'] / med['polytope']:.1f}×), polytope "
          f"{med['polytope'] * 1e3:.3f} ms; procedure ÷ SQP "
          f"{med['procedure'] / med['sqp']:.2f}; largest figure difference {diff:.1e}")


if __name__ == "__main__":
    main()
