"""The one scenario protocol: config → run → a result record, written by ``outputs``.

A scenario module defines ``SCENARIO = Scenario(check_config=..., simulate=...)``.
``simulate(config, context)`` does only what differs between systems: it simulates and returns a
``ScenarioResult``. Everything the scenarios share lives in ``run_scenario``: it checks the
configuration, creates the folder, drives the progress bars, adds the common summary fields and
writes the outputs of SPEC §4.3. The CLI finds the modules through the registry in
``scenarios/__init__.py``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..cluster import Placement, run_tasks
from ..outputs import EventTable
from ..progress import progress_meter, run_with_progress


@dataclass
class RunContext:
    """What a run was asked for, plus the shared progress bars (silent when ``quiet``) and where
    its independent parts run (``placement``: this process unless the caller says otherwise)."""

    name: str
    solver: str | None
    seed: int | None
    quiet: bool
    placement: Placement = field(default_factory=Placement)

    def map(self, function: Callable, args: Sequence[tuple], label: str) -> list:
        """``[function(*a) for a in args]``, run where ``placement`` says (a Dask cluster for
        more than one worker), under one bar; ``function`` must be a module-level function.
        An exception in any call propagates; so does the loss of a call with its workers
        (``cluster.TasksLostError``): the list never has a hole."""
        results: list = [None] * len(args)
        run = run_tasks(function, list(enumerate(args)), placement=self.placement,
                        on_result=results.__setitem__, progress=not self.quiet,
                        description=f"{self.name} {label}")
        run.require_complete(f"{self.name} {label}")
        return results

    def each(self, items: Sequence, steps_per_item: int, simulate: Callable, label: str = ""):
        """``[simulate(item, tick) for item in items]`` under one bar; ``tick(k)`` reports k steps
        of the current item done."""
        return run_with_progress(items, steps_per_item, f"{self.name}{label}", not self.quiet,
                                 simulate)

    def meter(self, total: int, label: str):
        """A bar with ``update(n)`` and ``close()`` for loops that are not per-sample."""
        return progress_meter(total, f"{self.name} {label}", not self.quiet)


@dataclass
class ScenarioResult:
    """What a scenario run produced; ``run_scenario`` writes it.

    ``summary`` holds the scenario's own headline metrics (the common fields are added when it is
    written); ``trajectories`` the arrays of trajectory.npz (``t`` first) and ``trajectory_keys``
    their documentation; ``events`` the rows of events.csv; ``figures(folder)`` writes the PNGs
    (called only when figures are asked for); ``report`` is printed unless the run is quiet.
    """

    summary: dict
    trajectories: dict[str, np.ndarray]
    trajectory_keys: list[str]
    events: EventTable
    report: str
    solvers_answered: list[str] = field(default_factory=list)
    figures: Callable[[Path], object] | None = None


@dataclass(frozen=True)
class Scenario:
    """A scenario's two entry points: ``check_config(config)`` refuses a configuration the run
    cannot use (InvalidInputError naming the key); ``simulate(config, context)`` runs it."""

    check_config: Callable[[dict], None]
    simulate: Callable[[dict, RunContext], ScenarioResult]


def run_scenario(name: str, scenario: Scenario, config: dict, out_dir, *,
                 solver: str | None = None, seed: int | None = None, plot: bool = True,
                 quiet: bool = False, placement: Placement | None = None) -> dict:
    """Run ``scenario`` on ``config``, write summary.json, trajectory.npz, events.csv and
    figures/*.png into ``out_dir``; return the summary as written. ``placement``: where the
    scenario's independent parts (the spacecraft Monte Carlo draws) run; this process by
    default."""
    from ..outputs import write_events, write_summary, write_trajectory

    started = time.perf_counter()
    scenario.check_config(config)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    result = simulate_checked(name, scenario, config, RunContext(
        name, solver, seed, quiet, placement if placement is not None else Placement()))
    write_trajectory(out_dir, result.trajectories)
    write_events(out_dir, result.events)
    written = ["summary.json", "trajectory.npz", "events.csv"]
    if plot and result.figures is not None:
        result.figures(out_dir / "figures")
        written.append("figures/*.png")
    summary = common_summary(name, config, seed, solver, result, time.perf_counter() - started)
    write_summary(out_dir, summary)
    if not quiet:
        print(result.report)
        print(f"\nwrote {out_dir}/" + ", ".join(written))
    return summary


def simulate_checked(name: str, scenario: Scenario, config: dict,
                     context: RunContext) -> ScenarioResult:
    """``scenario.simulate`` (the configuration already checked), with the protocol's own check
    of what it returned."""
    result = scenario.simulate(config, context)
    if "t" not in result.trajectories:
        raise RuntimeError(f"scenario {name!r} returned trajectories without 't'")
    return result


def common_summary(name: str, config: dict, seed, solver, result: ScenarioResult,
                   wall_time_s: float) -> dict:
    """summary.json as SPEC §4.3 has it: the common fields, then the scenario's own."""
    from ..outputs import versions

    return {"scenario": name, "parameters": config, "seed": seed, "solver": solver,
            "solvers_answered": sorted(set(result.solvers_answered)),
            "versions": versions(), "wall_time_s": wall_time_s, **result.summary,
            "outputs": {"trajectory_keys": result.trajectory_keys}}


def significant(value, digits: int = 4) -> str:
    """``value`` to ``digits`` significant digits for printing (450.90000000000003 → 450.9);
    None and non-finite values print as words."""
    if value is None:
        return "none"
    value = float(value)
    if not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return f"{value:.{digits}g}"


def seconds(t, dt: float) -> str:
    """A time on the sample grid of step ``dt``, printed with the decimals the step has
    (t = 450.90000000000003 with dt = 0.1 prints as "450.9 s")."""
    if t is None:
        return "never"
    decimals = max(0, -math.floor(math.log10(dt) + 1e-9)) if dt < 1 else 0
    return f"{float(t):.{decimals}f} s"

