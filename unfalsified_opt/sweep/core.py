"""``Sweep``: one scenario over many configurations, each task a whole scenario run, on Dask.

Everything that can be refused is refused before the first task starts: unknown keys, malformed
ranges and distributions, a configuration a grid point or a draw makes invalid (the scenario's
own ``check_config``), an unreachable scheduler, an output folder that holds another sweep. The
metric paths are checked against a summary: a finished record of the same sweep if the folder
has one, else the first task's, which runs alone before any other task is submitted (so a
misspelt path costs one run, not the sweep; a scenario's summary structure can depend on its
configuration, so no shortened "probe" run can stand in for a real one).
"""

from __future__ import annotations

import copy
import difflib
import os
import platform
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from ..cluster import CONNECT_TIMEOUT_S, Placement, TaskRun, connect, default_workers, run_tasks
from ..config import SWEEP_TABLE, apply_overrides, load_config, without_sweep
from ..errors import InvalidInputError
from ..outputs import jsonable
from ..scenarios import scenario as registered_scenario
from ..scenarios.base import RunContext, Scenario, common_summary, simulate_checked
from .records import (
    FORMAT,
    MANIFEST,
    MISSING,
    RecordStore,
    cell,
    code_digest,
    leaf_paths,
    resolve,
)
from .spec import Task, identity, make_tasks, parse_axis, parse_distribution, parse_variants


def run_task(scenario_id: str, config: dict, seed, solver, task_id: str,
             runner: Scenario | None = None, keep_in: str | None = None) -> dict:
    """One task (runs in a worker): the scenario run, its summary, or the error it raised —
    never an exception, so that a failing draw is a record and the sweep goes on.
    ``keep_in``: a folder (seen by the worker) where the run's own outputs (summary.json,
    trajectory.npz, events.csv; no figures) go, as ``keep_in/<task>/``."""
    started = time.perf_counter()
    record = {"task": task_id, "seed": seed, "worker": f"{platform.node()}:{os.getpid()}"}
    try:
        scenario = runner if runner is not None else registered_scenario(scenario_id)
        scenario.check_config(config)
        context = RunContext(scenario_id, solver, seed, True, Placement())
        result = simulate_checked(scenario_id, scenario, config, context)
        summary = common_summary(scenario_id, config, seed, solver, result,
                                 time.perf_counter() - started)
        if keep_in is not None:
            _keep(Path(keep_in) / task_id, summary, result)
        summary.pop("parameters")  # the task's configuration is the manifest's plus its values
        record.update(status="ok", error=None, summary=summary)
    except KeyboardInterrupt:
        raise  # Ctrl-C stops the sweep; it is not this task's result
    except BaseException as exc:  # SystemExit from a library too: a record, not the sweep's end
        record.update(status="error", error=f"{type(exc).__name__}: {exc}",
                      traceback=traceback.format_exc(), summary=None)
    record["wall_time_s"] = time.perf_counter() - started
    return record


def _keep(folder: Path, summary: dict, result) -> None:
    """The run's outputs, written beside ``folder`` and renamed into place (complete or
    absent; a re-run of the task replaces them)."""
    import shutil

    from ..outputs import write_events, write_summary, write_trajectory

    staging = folder.with_name(f".{folder.name}.{os.getpid()}.tmp")
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    write_trajectory(staging, result.trajectories)
    write_events(staging, result.events)
    write_summary(staging, summary)
    shutil.rmtree(folder, ignore_errors=True)
    os.replace(staging, folder)


@dataclass
class SweepOutcome:
    """What ``Sweep.run`` did: tasks computed now, found on disk, failed, lost with workers."""

    computed: int = 0
    reused: int = 0
    failed: int = 0
    lost: list = field(default_factory=list)
    unreadable: list = field(default_factory=list)
    wall_time_s: float = 0.0


FIXED_COLUMNS = ("task", "point", "variant", "draw", "seed", "status", "error", "wall_time_s")


class Sweep:
    """``scenario`` (a name, a TOML path or a configuration dict) over ``vary`` (key → values
    or ``"lo:hi:n[:log]"``) × ``draws`` seeded draws of the ``[sweep]`` distributions, with the
    ``metrics`` (paths into each run's summary.json) as table columns; records under ``out``.

    ``overrides``: ``section.key=value`` texts applied first (like ``--set``).
    ``distributions``: key → ``{"distribution": ..., ...}``, instead of the file's ``[sweep]``.
    ``variants``: label → ``section.key=value`` texts, an outer axis of named configurations
    (the rows of an ablation); its column in the table is ``variant``.
    ``runner``: a ``Scenario`` to run instead of the registered one of the configuration's
    ``scenario`` id (it must be importable by the workers: a module-level object of an
    installed module). ``retry_failed``: recompute tasks whose record is an error.
    ``allow_code_change``: reuse records that other code computed (refused by default: the
    manifest holds a digest of the package's sources).
    ``keep_runs``: also keep each run's own outputs (summary.json, trajectory.npz, events.csv)
    in ``out/runs/<task>/``; the workers must see ``out`` (a LocalCluster does).
    """

    def __init__(self, scenario, *, out, vary: dict | None = None, draws: int = 0,
                 seed: int = 0, metrics=(), overrides=(), distributions: dict | None = None,
                 solver: str | None = None, runner: Scenario | None = None,
                 retry_failed: bool = False, variants: dict | None = None,
                 keep_runs: bool = False, allow_code_change: bool = False):
        if isinstance(scenario, dict):
            loaded = copy.deepcopy(scenario)
        else:
            loaded = load_config(str(scenario))
        if "scenario" not in loaded:
            raise InvalidInputError("the configuration has no top-level 'scenario' key")
        declared = loaded.get(SWEEP_TABLE, {}) if distributions is None else distributions
        if not isinstance(declared, dict):
            raise InvalidInputError("[sweep] must be a table of key = { distribution = ... }")
        self.config = apply_overrides(without_sweep(loaded), list(overrides))
        self.scenario_id = self.config["scenario"]
        self.runner = runner
        self._scenario = runner if runner is not None else registered_scenario(self.scenario_id)
        if isinstance(draws, bool) or not isinstance(draws, int) or draws < 0:
            raise InvalidInputError(f"draws must be a non-negative integer, got {draws!r}")
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
            raise InvalidInputError(f"seed must be an integer in [0, 2⁶³), got {seed!r}")
        self.draws, self.seed, self.solver = draws, seed, solver
        if solver is not None:
            from ..solvers import get_backend

            get_backend(solver)
        vary = dict(vary or {})
        self.axes = [parse_axis(key, spec, self.config) for key, spec in vary.items()]
        self.distributions = [parse_distribution(k, v, self.config)
                              for k, v in sorted(declared.items())]
        overlap = {a.key for a in self.axes} & {d.key for d in self.distributions}
        if overlap and draws:
            raise InvalidInputError(f"{', '.join(sorted(overlap))}: both an axis and a "
                                    "distribution; vary it or draw it")
        self.metrics = [_check_path_syntax(m) for m in metrics]
        if len(set(self.metrics)) != len(self.metrics):
            raise InvalidInputError("a metric is named twice")
        taken = set(FIXED_COLUMNS) | set(vary) | {d.key for d in self.distributions}
        clash = [m for m in self.metrics if m in taken]
        if clash:
            raise InvalidInputError(f"--metric {clash[0]}: the table already has a column of "
                                    "that name")
        self.out = Path(out)
        self.retry_failed = retry_failed
        self.keep_runs = keep_runs
        self.allow_code_change = allow_code_change
        self.variants = {k: list(v) for k, v in (variants or {}).items()}
        self.tasks = make_tasks(self.config, self.axes, self.distributions, draws, seed,
                                parse_variants(self.variants, self.config))
        for task in self.tasks:
            try:
                self._scenario.check_config(task.config)
            except InvalidInputError as exc:
                raise InvalidInputError(f"{_task_name(task)}: {exc}") from exc
        self.identity = identity(self.scenario_id, self.config, self.axes,
                                 self.distributions if draws else [], seed, solver,
                                 self.variants)

    # ------------------------------------------------------------------ running
    def manifest(self) -> dict:
        from ..outputs import versions

        return {"format": FORMAT, "identity": self.identity, "code": code_digest(),
                "scenario": self.scenario_id,
                "config": self.config, "variants": self.variants,
                "vary": {a.key: list(a.values) for a in self.axes},
                "distributions": {d.key: {"distribution": d.kind, **d.parameters}
                                  for d in self.distributions} if self.draws else {},
                "seed": self.seed, "solver": self.solver, "versions": versions()}

    def run(self, workers: int | None = None, scheduler: str | None = None, *,
            progress: bool = False, plot: bool = True,
            connect_timeout_s: float = CONNECT_TIMEOUT_S):
        """Compute what the folder does not hold yet, then rebuild and return the table (a
        pandas DataFrame, also written as table.parquet and table.csv). ``workers``: processes
        of a local Dask cluster (1: this process, without Dask; default: one per core);
        ``scheduler``: the address of an existing Dask cluster instead, refused if it does not
        answer within ``connect_timeout_s``."""
        if workers is not None and scheduler is not None:
            raise InvalidInputError("give workers or scheduler, not both")
        placement = Placement(scheduler=scheduler, timeout_s=connect_timeout_s) if (
            scheduler is not None) else Placement(
            workers=default_workers() if workers is None else workers)
        started = time.perf_counter()
        store = RecordStore(self.out, self.manifest(), allow_code_change=self.allow_code_change)
        with store.lock():
            return self._run_locked(store, placement, started, progress, plot)

    def _run_locked(self, store: RecordStore, placement: Placement, started: float,
                    progress: bool, plot: bool):
        found, unreadable = store.finished()
        outcome = SweepOutcome(unreadable=unreadable)
        todo = [t for t in self.tasks if t.task_id not in found or (
            self.retry_failed and found[t.task_id].get("status") != "ok")]
        outcome.reused = len(self.tasks) - len(todo)
        client = cluster = None
        if todo and not placement.in_process:
            client, cluster = connect(placement, n_tasks=len(todo))
        try:
            self._compute(todo, found, placement, client, store, outcome, progress)
        except KeyboardInterrupt:
            # what finished is on disk; the table says which tasks are still missing
            self._finish(found, outcome, started, plot=False)
            raise
        finally:
            if client is not None:
                client.close()
                if cluster is not None:
                    cluster.close()
        return self._finish(found, outcome, started, plot=plot)

    def _finish(self, found: dict, outcome: SweepOutcome, started: float, *, plot: bool):
        from .outputs import write_outputs

        table = self.table(found)
        outcome.wall_time_s = time.perf_counter() - started
        write_outputs(self, table, outcome, plot=plot)
        table.attrs["outcome"] = outcome
        return table

    def _compute(self, todo, found, placement, client, store, outcome, progress) -> None:
        """The missing tasks. Without a finished summary to check the metric paths against,
        tasks run one at a time until one gives a summary (a failing task gives none); the
        paths are checked on it before the others start."""
        reference = next((r for t in self.tasks if (r := found.get(t.task_id)) is not None
                          and r.get("status") == "ok"), None)
        while self.metrics and reference is None and todo:
            pilot, todo = todo[0], todo[1:]
            self._execute([pilot], placement, client, store, found, outcome, progress)
            record = found.get(pilot.task_id)
            reference = record if record is not None and record.get("status") == "ok" else None
        if self.metrics and reference is not None:
            self.check_metrics(reference["summary"])
        self._execute(todo, placement, client, store, found, outcome, progress)

    def _execute(self, tasks: list[Task], placement, client, store: RecordStore,
                 found: dict, outcome: SweepOutcome, progress: bool) -> None:
        if not tasks:
            return

        def finished(_key, record):
            task = task_of[record["task"]]
            record.update(point=task.values, variant=task.variant, draw=task.draw,
                          drawn=task.drawn, identity=self.identity)
            store.write(record)
            found[record["task"]] = jsonable(record)  # as a later run reads it from disk
            outcome.computed += 1
            outcome.failed += record["status"] != "ok"

        task_of = {t.task_id: t for t in tasks}
        keep_in = str((self.out / "runs").resolve()) if self.keep_runs else None
        run: TaskRun = run_tasks(
            run_task, [(t.task_id, (self.scenario_id, t.config, t.seed, self.solver, t.task_id,
                                    self.runner, keep_in)) for t in tasks],
            placement=placement, client=client, on_result=finished, progress=progress,
            description=f"sweep {self.scenario_id}")
        outcome.lost.extend(run.lost)

    def check_metrics(self, summary: dict) -> None:
        """InvalidInputError for the first metric path that ``summary`` does not have."""
        for path in self.metrics:
            if resolve(summary, path) is MISSING:
                known = leaf_paths(summary)
                close = difflib.get_close_matches(path, known, n=3, cutoff=0.5)
                hint = (f"; did you mean {', '.join(close)}?" if close
                        else f"; the summary has {', '.join(known[:8])}, ...")
                raise InvalidInputError(f"--metric {path}: not in the {self.scenario_id} "
                                        f"summary{hint}")

    # ------------------------------------------------------------------ the table
    def table(self, found: dict | None = None):
        """One row per task of this sweep, from the records (``found``, or those on disk):
        task, point, draw, seed, the axis values, the drawn values, status, error, the
        metrics, wall_time_s. A task without a record has status "missing"."""
        import pandas as pd

        if found is None:
            found, _ = RecordStore(self.out, self.manifest(),
                                   allow_code_change=True).finished()
        rows = []
        for t in self.tasks:
            record = found.get(t.task_id)
            row = {"task": t.task_id, "point": t.point, "draw": t.draw, "seed": t.seed}
            if self.variants:
                row["variant"] = t.variant
            row.update({a.key: cell(t.values[a.key]) for a in self.axes})
            row.update({d.key: cell(t.drawn[d.key]) for d in self.distributions if t.drawn})
            status = "missing" if record is None else record.get("status", "error")
            row.update(status=status, error=None if record is None else record.get("error"))
            summary = (record or {}).get("summary") or {}
            for path in self.metrics:
                value = resolve(summary, path) if status == "ok" else MISSING
                row[path] = None if value is MISSING else cell(value)
            row["wall_time_s"] = None if record is None else record.get("wall_time_s")
            rows.append(row)
        frame = pd.DataFrame(rows)
        frame["draw"] = frame["draw"].astype("Int64")
        for text in ("task", "status", "error"):  # the same dtype whatever the records hold
            frame[text] = frame[text].astype("string")
        return frame


def _check_path_syntax(path) -> str:
    if not isinstance(path, str) or not path or any(not p for p in path.split(".")):
        raise InvalidInputError(f"--metric {path!r}: expected a dotted path into summary.json, "
                                "e.g. channels.elevation.final_meets_spec_on_true_plant")
    return path


def _task_name(task: Task) -> str:
    where = ", ".join(([f"variant {task.variant!r}"] if task.variant else [])
                      + [f"{k}={v!r}" for k, v in task.values.items()])
    if task.draw is not None:
        drawn = ", ".join(f"{k}={v!r}" for k, v in task.drawn.items())
        where = ", ".join(p for p in (where, f"draw {task.draw} ({drawn})") if p)
    return f"task {task.task_id} ({where or 'the base configuration'})"


__all__ = ["MANIFEST", "Sweep", "SweepOutcome", "run_task"]
