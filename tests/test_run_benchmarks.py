"""Whole-run benchmarks (issue 15, "Must show"): the robot arm against real time, the spacecraft
default CLI run against the issue's 60 s and against one of its own channel runs.

Not part of the default test run: `python -m pytest -m benchmark -s tests/test_run_benchmarks.py`
prints the figures. `python scripts/profile_runs.py robot-arm|spacecraft` gives the shares of
each run (engine, constraint data, plant, controller, loop, outputs).
"""

from __future__ import annotations

import json
import math
import statistics
import time

import numpy as np
import pytest

from unfalsified_opt.config import load_config
from unfalsified_opt.scenarios.robot_arm import ArmCase, simulate_case

pytestmark = pytest.mark.benchmark


def test_robot_arm_five_second_ideal_run_is_ten_times_faster_than_real_time():
    """Simulated time over wall time is itself a ratio to real time, the loop's own budget:
    the issue's target is 10× on 2 cores. Median of 7 runs, the range printed."""
    config = load_config("robot-arm")
    simulated = float(config["simulation"]["duration"])
    simulate_case(config, ArmCase("unfalsified", math.inf))  # warm imports and caches
    walls = []
    for _ in range(7):
        started = time.perf_counter()
        simulate_case(config, ArmCase("unfalsified", math.inf))
        walls.append(time.perf_counter() - started)
    wall = statistics.median(walls)
    print(f"\nrobot arm, 5 s ideal actuator: {wall:.3f} s wall median "
          f"({min(walls):.3f}–{max(walls):.3f}) = {simulated / wall:.1f}× real time "
          f"({simulated / max(walls):.1f}–{simulated / min(walls):.1f}×)")
    assert simulated / wall >= 10.0


def test_spacecraft_default_cli_run_with_its_monte_carlo(tmp_path):
    """The issue's target is absolute: the default CLI run (both channels, the nominal
    fixed-controller runs, the 20-draw Monte Carlo on a Dask cluster of one worker per core,
    the safety grids and the figures) in at most 60 s on 2 cores. An absolute time depends on
    the machine, so it is printed against 60 s and asserted only within a generous 2×.

    What the code controls is asserted as a ratio to a floor measured in the same run: one
    elevation channel simulation (1,500 s, the unit of work the run repeats 24 times: 2
    adaptive and 2 fixed runs here, 20 draws on the workers). On 2 cores the 24 runs alone
    take at least 4 + 20/2 = 14 such units; the run may spend 6 more on its outputs,
    Dask's start and the machine's noise, so at most 20."""
    from unfalsified_opt.cli import main
    from unfalsified_opt.cluster import default_workers
    from unfalsified_opt.scenarios import spacecraft

    config = load_config("spacecraft")
    unit_walls = []
    for seed in range(2):
        started = time.perf_counter()
        spacecraft.simulate_channel(config, "elevation", rng=np.random.default_rng(seed))
        unit_walls.append(time.perf_counter() - started)
    unit = min(unit_walls)
    started = time.perf_counter()
    assert main(["run", "spacecraft", "--out", str(tmp_path), "--quiet"]) == 0
    wall = time.perf_counter() - started
    print(f"\nspacecraft default CLI run ({default_workers()} workers): {wall:.1f} s wall "
          f"(issue's target 60 s: {wall / 60.0:.2f}×); one elevation channel run "
          f"{unit:.2f} s; run / channel run = {wall / unit:.1f} (at most 20)")
    assert wall / unit <= 20.0
    assert wall <= 120.0
    summary = json.loads((tmp_path / "summary.json").read_text())
    cfg = config["unfalsified"]
    checks = int(round(config["simulation"]["duration"] / config["simulation"]["dt"])) // cfg[
        "check_every"]
    rows = 2 * (len(cfg["bands_hz"]) + 1) * checks + 2  # two rows per test per check + prior
    assert all(c["constraints_stored"] == rows for c in summary["channels"].values())
    assert summary["monte_carlo"]["draws"] == config["monte_carlo"]["draws"]
