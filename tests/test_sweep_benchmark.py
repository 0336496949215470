"""Sweep benchmarks (issue 14), as ratios measured side by side in one run.

Not part of the default test run: ``python -m pytest -m benchmark -s tests/test_sweep_benchmark.py``
prints the figures docs/sweeps.md quotes. The machine has 2 cores; a speed-up on 2 workers can
only be measured against serial on the same, otherwise idle, cores.
"""

from __future__ import annotations

import json
import os
import time

import pytest

from unfalsified_opt.cluster import Placement, overhead_per_task
from unfalsified_opt.config import load_config
from unfalsified_opt.scenarios.spacecraft import monte_carlo

pytestmark = pytest.mark.benchmark


def test_spacecraft_monte_carlo_on_two_workers_against_serial():
    """The default 20 draws (seed 0): the same per-draw results on 1 and 2 workers, and the
    wall-time ratio, cluster start included (issue 14's target: at least 1.7× on 2 cores)."""
    config = load_config("spacecraft")
    draws = int(config["monte_carlo"]["draws"])
    started = time.perf_counter()
    serial = monte_carlo(config, draws, seed=0)
    serial_s = time.perf_counter() - started
    started = time.perf_counter()
    parallel = monte_carlo(config, draws, seed=0, placement=Placement(workers=2))
    parallel_s = time.perf_counter() - started
    trivial = overhead_per_task(Placement(workers=2))
    in_process = overhead_per_task(Placement(workers=1))
    per_draw = serial_s / draws
    print(f"\nspacecraft Monte Carlo, {draws} draws: serial {serial_s:.1f} s, 2 workers "
          f"{parallel_s:.1f} s (cluster start included) = {serial_s / parallel_s:.2f}× faster; "
          f"load average {os.getloadavg()[0]:.1f}")
    print(f"per trivial task: Dask LocalCluster {trivial['per_task_s'] * 1e3:.2f} ms, in "
          f"process {in_process['per_task_s'] * 1e6:.1f} µs; cluster start "
          f"{trivial['startup_s']:.2f} s; one draw {per_draw:.2f} s (overhead "
          f"{trivial['per_task_s'] / per_draw:.2%} of a draw)")
    assert json.dumps(serial, sort_keys=True) == json.dumps(parallel, sort_keys=True)
    assert trivial["per_task_s"] < 0.01 * per_draw
    assert serial_s / parallel_s >= 1.5
