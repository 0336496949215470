"""What a sweep writes after each run: the table (Parquet and CSV), the per-metric statistics
(summary.json) and the figures, all rebuilt from the records."""

from __future__ import annotations

import math

import numpy as np

from .records import write_json_atomic

CONFIDENCE = 0.95


def write_outputs(sweep, table, outcome, *, plot: bool = True) -> None:
    """The table, summary.json and figures of ``sweep`` (a ``core.Sweep``) after a run."""
    folder = sweep.out
    _write_table(table, folder)
    summary = {
        "scenario": sweep.scenario_id, "identity": sweep.identity,
        "tasks": len(sweep.tasks),
        "status": {s: int((table["status"] == s).sum()) for s in ("ok", "error", "missing")},
        "computed_this_run": outcome.computed, "found_on_disk": outcome.reused,
        "lost_with_workers": list(outcome.lost), "unreadable_records": list(outcome.unreadable),
        "wall_time_s": outcome.wall_time_s,
        "metrics": {m: statistics(table.loc[table["status"] == "ok", m].tolist())
                    for m in sweep.metrics},
    }
    if sweep.axes or sweep.variants:
        summary["by_point"] = [
            {"point": int(p), "variant": group["variant"].iloc[0] if sweep.variants else None,
             "values": {a.key: group[a.key].iloc[0] for a in sweep.axes},
             "metrics": {m: statistics(group.loc[group["status"] == "ok", m].tolist())
                         for m in sweep.metrics}}
            for p, group in table.groupby("point", sort=True)]
    write_json_atomic(folder / "summary.json", summary)
    if plot and sweep.metrics:
        from .figures import write_figures

        write_figures(sweep, table, folder / "figures")


def _write_table(table, folder) -> None:
    """table.parquet and table.csv, each written beside its final name and renamed over it."""
    import os

    parquet, csv = folder / "table.parquet", folder / "table.csv"
    tmp = parquet.with_name(f".{parquet.name}.{os.getpid()}.tmp")
    _parquet_safe(table).to_parquet(tmp, index=False)
    os.replace(tmp, parquet)
    tmp = csv.with_name(f".{csv.name}.{os.getpid()}.tmp")
    table.to_csv(tmp, index=False)
    os.replace(tmp, csv)


def _parquet_safe(table):
    """Columns of mixed types (a metric that is a number in one run and text in another) as text,
    which Parquet can store; uniform columns keep their type."""
    out = table.copy()
    for name in out.columns:
        kinds = {type(v) for v in out[name] if v is not None and not (
            isinstance(v, float) and math.isnan(v))}
        if len(kinds - {int, float}) > 0 and len(kinds) > 1:
            out[name] = [None if v is None else str(v) for v in out[name]]
    return out


def statistics(values: list) -> dict:
    """Booleans: the fraction that are true with its exact (Clopper–Pearson) 95 % interval;
    numbers: mean, standard deviation, min, median, max; anything else: the count. None and NaN
    (a metric a run did not produce) are left out and counted."""
    present = [v for v in values if v is not None and not (isinstance(v, float)
                                                            and math.isnan(v))]
    out = {"n": len(present), "absent": len(values) - len(present)}
    if not present:
        return out
    if all(isinstance(v, bool | np.bool_) for v in present):
        from scipy.stats import binomtest

        k = int(sum(bool(v) for v in present))
        ci = binomtest(k, len(present)).proportion_ci(confidence_level=CONFIDENCE,
                                                      method="exact")
        out.update(kind="fraction", true=k, fraction=k / len(present),
                   ci95=[float(ci.low), float(ci.high)])
    elif all(isinstance(v, int | float) and not isinstance(v, bool) for v in present):
        x = np.asarray(present, float)
        finite = x[np.isfinite(x)]
        out.update(kind="number", mean=float(np.mean(x)), std=float(np.std(x)),
                   min=float(np.min(x)), median=float(np.median(x)), max=float(np.max(x)),
                   non_finite=int(x.size - finite.size))
    else:
        counts: dict[str, int] = {}
        for v in present:
            counts[str(v)] = counts.get(str(v), 0) + 1
        out.update(kind="other", counts=dict(sorted(counts.items())))
    return out
