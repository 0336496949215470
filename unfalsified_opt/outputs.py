"""Run outputs (SPEC §4.3): summary.json, trajectory.npz, events.csv, figures/*.png."""

from __future__ import annotations

import csv
import json
import math
import platform
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

from .loop import EVENT_FIELDS, Event

_PACKAGES = ("unfalsified_opt", "numpy", "scipy", "cvxpy", "clarabel", "highspy", "osqp", "daqp",
             "matplotlib", "control", "dask", "distributed", "pandas", "pyarrow")


def versions() -> dict:
    found = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            found[name] = None
    return found


def jsonable(value):
    """``value`` as plain JSON types: arrays as lists, NumPy scalars as Python ones, NaN as null
    and ±inf as the strings "inf"/"-inf" (summary.json is strict JSON)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        return jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return value


def answered_solvers(events_by_case: dict[str, list[Event]]) -> list[str]:
    """The backends named by the events of events.csv, i.e. those that actually answered the
    selections (summary.json's ``solvers_answered``; empty when no selection was needed)."""
    return sorted({e.solver for events in events_by_case.values() for e in events if e.solver})


@dataclass
class EventTable:
    """The rows of events.csv: ``columns`` after the leading ``case`` column, and per case label
    the rows in time order. Continuum scenarios log the supervisor's events
    (``from_loop``); bank scenarios log their switches with the costs that caused them."""

    columns: tuple[str, ...]
    rows_by_case: dict[str, list[tuple]] = field(default_factory=dict)

    @classmethod
    def from_loop(cls, events_by_case: dict[str, list[Event]], n_theta: int) -> EventTable:
        """The supervisor's events, θ last (theta_1 … theta_n)."""
        return cls((*EVENT_FIELDS, *(f"theta_{i + 1}" for i in range(n_theta))),
                   {label: [e.as_row() for e in events]
                    for label, events in events_by_case.items()})


def write_summary(out_dir: Path, summary: dict) -> Path:
    path = out_dir / "summary.json"
    path.write_text(json.dumps(jsonable(summary), indent=2) + "\n", encoding="utf-8")
    return path


def write_events(out_dir: Path, table: EventTable) -> Path:
    """events.csv: one row per event, the case label first."""
    path = out_dir / "events.csv"
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(["case", *table.columns])
        for label, rows in table.rows_by_case.items():
            for row in rows:
                writer.writerow([label, *(_csv_value(v) for v in row)])
    return path


def _csv_value(value):
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return value


def write_trajectory(out_dir: Path, arrays: dict[str, np.ndarray]) -> Path:
    path = out_dir / "trajectory.npz"
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    return path
