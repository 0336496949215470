"""Per-sample append + check (issue 15, item 1) against its NumPy floor, measured in one run.

Not part of the default test run:
`python -m pytest -m benchmark -s tests/test_lean_path_benchmark.py`.
The floor (``bench.PerSampleFloor``) normalises one sample's slabs into preallocated arrays of
ĝ and ĥ and checks θ against the new rows, nothing else; the supervisor's ``observe_slabs``
also validates the sample, keeps widths, norms, time stamps and tags, and decides whether the
controller is falsified. Every call is timed, the variants interleaved sample by sample, so the
machine's noise falls on all alike; only ratios of medians are asserted.
"""

from __future__ import annotations

import pytest

from unfalsified_opt.bench import per_sample_figures

pytestmark = pytest.mark.benchmark


def test_per_sample_append_and_check_within_twice_the_numpy_floor():
    r = per_sample_figures(samples=20_000, seed=2026)
    us = 1e6
    print(f"\nper sample ({r['rows_per_sample']} rows, {r['samples']} samples, medians): "
          f"floor {r['floor_s'] * us:.1f} µs | Supervisor.observe_slabs "
          f"{r['observe_slabs_s'] * us:.1f} µs = {r['observe_slabs_over_floor']:.2f}× | "
          f"add_slabs_lean + check {r['lean_s'] * us:.1f} µs = {r['lean_over_floor']:.2f}× | "
          f"add_slabs (validating) + check {r['validating_s'] * us:.1f} µs = "
          f"{r['validating_over_floor']:.2f}×")
    print(f"check θ against all {r['check_rows']} rows: worst_violation "
          f"{r['check_all_s'] * us:.1f} µs, floor {r['check_all_floor_s'] * us:.1f} µs "
          f"= {r['check_all_over_floor']:.2f}×")
    assert r["observe_slabs_over_floor"] <= 2.0
    assert r["lean_s"] < r["validating_s"]
    assert r["check_all_over_floor"] <= 2.0
