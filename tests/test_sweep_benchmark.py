"""Sweep benchmarks (issue 14), as ratios measured side by side in one run.

Not part of the default test run: ``python -m pytest -m benchmark -s tests/test_sweep_benchmark.py``
prints the figures docs/sweeps.md quotes. The machine has 2 cores; a speed-up on 2 workers can
only be measured against serial on the same, otherwise idle, cores.
"""

from __future__ import annotations

import json
import os
import time

import numpy as np
import pytest

from unfalsified_opt.cluster import Placement, connect, overhead_per_task, run_tasks
from unfalsified_opt.config import load_config
from unfalsified_opt.scenarios.spacecraft import monte_carlo, monte_carlo_draw

pytestmark = pytest.mark.benchmark


def test_spacecraft_monte_carlo_on_two_workers_against_serial():
    """The default 20 draws (seed 0): the same per-draw results on 1 and 2 workers, and the
    wall-time ratios: a fresh cluster (its start and the workers' imports included, as a run
    pays them) and warm workers (what a long Monte Carlo tends to). Issue 14's target is 1.7×."""
    config = load_config("spacecraft")
    draws = int(config["monte_carlo"]["draws"])
    started = time.perf_counter()
    serial = monte_carlo(config, draws, seed=0)
    serial_s = time.perf_counter() - started
    started = time.perf_counter()
    parallel = monte_carlo(config, draws, seed=0, placement=Placement(workers=2))
    cold_s = time.perf_counter() - started
    shifts = np.random.default_rng([0, 1]).uniform(-0.25, 0.25, size=draws)
    tasks = [(i, (config, float(s), 0, i, None)) for i, s in enumerate(shifts)]
    client, cluster = connect(Placement(workers=2))
    try:
        run_tasks(monte_carlo_draw, tasks[:2], client=client, on_result=lambda *_: None)
        started = time.perf_counter()
        warm = {}
        run_tasks(monte_carlo_draw, tasks, client=client, on_result=warm.__setitem__)
        warm_s = time.perf_counter() - started
    finally:
        client.close()
        cluster.close()
    trivial = overhead_per_task(Placement(workers=2))
    in_process = overhead_per_task(Placement(workers=1))
    per_draw = serial_s / draws
    print(f"\nspacecraft Monte Carlo, {draws} draws: serial {serial_s:.1f} s; 2 workers, fresh "
          f"cluster {cold_s:.1f} s = {serial_s / cold_s:.2f}×; warm workers {warm_s:.1f} s = "
          f"{serial_s / warm_s:.2f}×; load average {os.getloadavg()[0]:.1f}")
    print(f"per trivial task: Dask LocalCluster {trivial['per_task_s'] * 1e3:.2f} ms, in "
          f"process {in_process['per_task_s'] * 1e6:.1f} µs; cluster start "
          f"{trivial['startup_s']:.2f} s; one draw {per_draw:.2f} s (overhead "
          f"{trivial['per_task_s'] / per_draw:.2%} of a draw)")
    assert json.dumps(serial, sort_keys=True) == json.dumps(parallel, sort_keys=True)
    assert json.dumps(serial["runs"], sort_keys=True) == json.dumps(
        [warm[i] for i in range(draws)], sort_keys=True)
    assert trivial["per_task_s"] < 0.01 * per_draw
    # measured 1.25-1.34x fresh and 1.66x warm on idle cores (docs/sweeps.md): the floors
    # say that 2 workers pay off at all, not that the 1.7x is met
    assert serial_s / cold_s >= 1.1
    assert serial_s / warm_s >= 1.4
