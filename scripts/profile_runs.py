"""Where a whole run's time goes: engine, constraint data, plant, controller, outputs (issue 15).

    python scripts/profile_runs.py robot-arm                 # the 5 s ideal-actuator run, 10 times
    python scripts/profile_runs.py spacecraft                # the default CLI run, Monte Carlo on
    python scripts/profile_runs.py spacecraft --set monte_carlo.draws=0
    python scripts/profile_runs.py robot-arm --repeat 20 --interval 0.002

A statistical profiler: every ``--interval`` seconds of wall time a SIGALRM handler takes the
stack it interrupted and charges the sample to one share, so the shares are of wall time and
cost no instrumentation in the loops. The run is first timed
without the sampler; the sampled run is reported with its own wall time (the sampler slows it
a few per cent). The spacecraft run's Monte Carlo draws run in this process here
(``--workers 1``), so that their time is seen; the default CLI run spreads them over a Dask
cluster, whose worker processes a sampler in this process cannot see.

A sample is charged, in this order:

1. outputs: any frame of the stack is a metric, safety grid, report, figure or file writer
   (the frequency checks, and the set's ``contains`` called from the safety grids, count here);
2. the innermost frame of this package, by module: ``sets``, ``select``, ``solvers``,
   ``loop.py``, ``_validate.py``: engine (the Supervisor and its set, selection, solvers);
   ``signals``, the regressors and ``spec_constraints``: constraint data (measurements turned
   into rows: the robot arm's regressor, the spacecraft's filters and running Gram matrices);
   ``plants``, ``sim.py``, a right-hand side: plant; ``controllers``: controller;
3. a line of a scenario's per-sample loop is charged by what it does (the spacecraft's PD law
   is a line of its loop: controller; its ZOH state update and sensor lines: plant); the rest
   of the loop (logs, divergence checks, progress) is "loop";
4. anything else (imports, configuration, Dask, the progress bar): other.
"""

from __future__ import annotations

import argparse
import functools
import linecache
import math
import os
import signal
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "unfalsified_opt"
SHARES = ("engine", "constraint data", "plant", "controller", "loop", "outputs", "other")

OUTPUT_FUNCTIONS = {
    "case_metrics", "event_metrics", "theta_settle_time", "format_table", "trajectory_arrays",
    "channel_metrics", "safety_grid", "zoom_safety", "fixed_metrics", "rms_error", "report",
    "write_figures", "write_summary", "write_trajectory", "write_events", "common_summary",
    "figures", "from_loop",
}
OUTPUT_MODULES = ("outputs.py", "_figures.py", "robot_arm_figures.py", "spacecraft_figures.py")
ENGINE_PARTS = ("sets", "select", "solvers", "loop.py", "_validate.py")
DATA_FUNCTIONS = {"regressor", "slotine_li_regressor", "spec_constraints"}
LOOP_FUNCTIONS = {"simulate_case", "simulate_channel"}
# substrings of a per-sample loop's lines that are the plant or the controller
LINE_SHARES = (
    ("Ad @ x", "plant"), ("angle, rate = C @ x", "plant"), ("noise_y[k]", "plant"),
    ("np.round(y / quantum)", "plant"), ("noise_v[k]", "plant"),
    ("u = (r[k] - y) / theta[0]", "controller"),
    ("bank.step", "constraint data"), ("w1.step", "constraint data"),
    ("w2.step", "constraint data"), ("gram.add", "constraint data"),
)


def _parts(code) -> tuple[str, ...] | None:
    """The path of ``code``'s file inside this package, as parts (None: outside it)."""
    path = Path(os.path.realpath(code.co_filename))
    return path.relative_to(PACKAGE).parts if path.is_relative_to(PACKAGE) else None


@functools.cache
def _code_share(code) -> str | None:
    """The share of a frame running ``code``, "loop" for a scenario's per-sample loop (whose
    lines are told apart by ``_line_share``), None outside this package."""
    parts = _parts(code)
    if parts is None:
        return None
    name = code.co_name
    if name in DATA_FUNCTIONS or parts[0] == "signals":
        return "constraint data"
    if parts[0] in ENGINE_PARTS:
        return "engine"
    if parts[0] in ("plants", "sim.py") or name == "rhs":
        return "plant"
    if parts[0] == "controllers":
        return "controller"
    if name in LOOP_FUNCTIONS:
        return "loop"
    return "other"


@functools.cache
def _line_share(filename: str, lineno: int | None) -> str:
    line = linecache.getline(filename, lineno) if lineno is not None else ""
    for text, share in LINE_SHARES:
        if text in line:
            return share
    return "loop"


@functools.cache
def _is_output(code) -> bool:
    return _parts(code) is not None and (code.co_name in OUTPUT_FUNCTIONS
                                         or code.co_filename.endswith(OUTPUT_MODULES))


def classify(frame) -> str:
    stack = []
    while frame is not None:
        stack.append(frame)
        frame = frame.f_back
    if any(_is_output(f.f_code) for f in stack):
        return "outputs"
    for f in stack:
        share = _code_share(f.f_code)
        if share == "loop":
            return _line_share(f.f_code.co_filename, f.f_lineno)
        if share is not None:
            return share
    return "other"


class Sampler:
    """Counts samples per share while active (a context manager): SIGALRM every ``interval``
    seconds of wall time, whose handler runs in the main thread between two bytecodes and
    classifies the frame it interrupted. A sample that falls inside a C call (a BLAS product,
    a solver) is taken when the call returns, in the frame that made it, so it is charged to
    the right share. (A sampling thread was tried first: it wins the GIL mostly when the main
    thread releases it itself, in BLAS calls, which charged nearly every sample to the code
    around them.)"""

    def __init__(self, interval: float):
        self.interval = interval
        self.counts: Counter = Counter()
        self._busy = False

    def _sample(self, signum, frame):
        if self._busy:  # a signal that arrived while the last sample was being classified
            return
        self._busy = True
        try:
            self.counts[classify(frame)] += 1
        finally:
            self._busy = False

    def __enter__(self):
        self._previous = signal.signal(signal.SIGALRM, self._sample)
        signal.setitimer(signal.ITIMER_REAL, self.interval, self.interval)
        return self

    def __exit__(self, *exc):
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, self._previous)


def robot_arm_run(overrides):
    from unfalsified_opt.config import apply_overrides, load_config
    from unfalsified_opt.scenarios.robot_arm import ArmCase, simulate_case

    config = apply_overrides(load_config("robot-arm"), overrides)
    simulated = float(config["simulation"]["duration"])
    return (lambda: simulate_case(config, ArmCase("unfalsified", math.inf))), simulated


def spacecraft_run(overrides):
    from unfalsified_opt.cli import main

    folder = tempfile.mkdtemp(prefix="profile_spacecraft_")
    args = ["run", "spacecraft", "--out", folder, "--quiet", "--workers", "1"]
    for item in overrides:
        args += ["--set", item]
    return (lambda: main(args)), None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", choices=("robot-arm", "spacecraft"))
    parser.add_argument("--repeat", type=int, default=None,
                        help="sampled runs (default: 10 robot-arm, 1 spacecraft)")
    parser.add_argument("--interval", type=float, default=0.001, help="sampling period (s)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    make = robot_arm_run if args.run == "robot-arm" else spacecraft_run
    once, simulated = make(args.set)
    repeat = args.repeat or (10 if args.run == "robot-arm" else 1)
    if args.run == "robot-arm":
        once()  # imports, caches: a 0.3 s run would be dominated by them
    walls = []
    for _ in range(repeat):
        started = time.perf_counter()
        once()
        walls.append(time.perf_counter() - started)
    walls.sort()
    median = walls[len(walls) // 2]
    line = f"{args.run}: {repeat} runs without the sampler, wall median {median:.3f} s " \
           f"(range {walls[0]:.3f}–{walls[-1]:.3f} s)"
    if simulated:
        line += f", {simulated / median:.1f}× real time (range " \
                f"{simulated / walls[-1]:.1f}–{simulated / walls[0]:.1f}×)"
    print(line)
    with Sampler(args.interval) as sampler:
        started = time.perf_counter()
        for _ in range(repeat):
            once()
        sampled = time.perf_counter() - started
    total = sum(sampler.counts.values())
    print(f"sampled: {repeat} runs in {sampled:.2f} s wall, {total} samples")
    for share in SHARES:
        n = sampler.counts.get(share, 0)
        print(f"  {share:16s} {100.0 * n / max(total, 1):5.1f} %  "
              f"({n / max(total, 1) * sampled / repeat:.3f} s per run)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
