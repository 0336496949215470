"""Whole-run benchmarks: simulated time against wall time for the robot-arm and spacecraft runs.

Not part of the default test run: `python -m pytest -m benchmark -s` prints the figures.
"""

from __future__ import annotations

import math
import time

import pytest

from unfalsified_opt.bench import median_time
from unfalsified_opt.config import load_config
from unfalsified_opt.scenarios.robot_arm import ArmCase, simulate_case

pytestmark = pytest.mark.benchmark


def test_full_robot_arm_run_is_five_times_faster_than_real_time():
    config = load_config("robot-arm")
    simulated = float(config["simulation"]["duration"])
    simulate_case(config, ArmCase("unfalsified", math.inf))  # warm imports and caches
    wall = median_time(lambda: simulate_case(config, ArmCase("unfalsified", math.inf)), 3)
    print(f"\n5 s unfalsified run, ideal actuator: {wall:.3f} s wall = "
          f"{simulated / wall:.1f}× real time")
    assert simulated / wall >= 5.0


def test_full_spacecraft_run_both_channels_within_a_minute(tmp_path):
    """Issue 3 target: ≥ 1,000 s simulated, both channels, in at most 60 s wall (2 cores),
    including the frequency checks and the safety grid of the summary."""
    from unfalsified_opt.scenarios import run

    config = load_config("spacecraft")
    config["monte_carlo"]["draws"] = 0  # the target is the scenario; the Monte Carlo is extra
    simulated = float(config["simulation"]["duration"])
    started = time.perf_counter()
    summary = run(config, tmp_path, plot=False, quiet=True)
    wall = time.perf_counter() - started
    print(f"\nspacecraft, both channels, {simulated:.0f} s simulated (plus the nominal "
          f"fixed-controller runs): {wall:.1f} s wall")
    assert simulated >= 1000 and wall <= 60.0
    cfg = config["unfalsified"]
    checks = int(round(simulated / config["simulation"]["dt"])) // cfg["check_every"]
    rows = 2 * (len(cfg["bands_hz"]) + 1) * checks + 2  # two rows per test per check + prior
    assert all(c["constraints_stored"] == rows for c in summary["channels"].values())
