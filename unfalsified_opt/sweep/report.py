"""The lines ``unfalsified-opt sweep`` prints after a run."""

from __future__ import annotations

from ..scenarios.base import significant
from .outputs import statistics


def describe_statistics(stats: dict) -> str:
    if stats.get("kind") == "fraction":
        low, high = stats["ci95"]
        return (f"{stats['true']} of {stats['n']} = {stats['fraction']:.1%} "
                f"(95 % CI {low:.1%}–{high:.1%})")
    if stats.get("kind") == "number":
        return (f"mean {significant(stats['mean'])}, median {significant(stats['median'])}, "
                f"range {significant(stats['min'])}–{significant(stats['max'])} "
                f"(n = {stats['n']})")
    if stats.get("kind") == "other":
        return ", ".join(f"{k}: {v}" for k, v in stats["counts"].items())
    return f"no values (n = {stats['n']})"


def report(sweep, table) -> str:
    outcome = table.attrs["outcome"]
    status = table["status"].value_counts().to_dict()
    lines = [f"sweep {sweep.scenario_id}: {len(table)} tasks, {status.get('ok', 0)} ok, "
             f"{status.get('error', 0)} failed, {status.get('missing', 0)} missing; computed "
             f"{outcome.computed} now, {outcome.reused} found in {sweep.out} "
             f"({outcome.wall_time_s:.1f} s)"]
    ok = table[table["status"] == "ok"]
    for metric in sweep.metrics:
        lines.append(f"  {metric}: {describe_statistics(statistics(ok[metric].tolist()))}")
    failed = table[table["status"] == "error"]
    for _, row in failed.head(5).iterrows():
        lines.append(f"  failed {row['task']} (seed {row['seed']}): {row['error']}")
    if len(failed) > 5:
        lines.append(f"  ... and {len(failed) - 5} more failed tasks (table.csv)")
    if outcome.lost:
        lines.append(f"  {len(outcome.lost)} tasks lost with their workers more often than "
                     "Dask retries; run the same command again to compute them")
    lines.append(f"wrote {sweep.out}/table.parquet, table.csv, summary.json"
                 + (", figures/*.png" if (sweep.out / "figures").exists() else ""))
    return "\n".join(lines)
