"""Side-by-side benchmark of two source trees: `unfalsified-opt bench` of each, interleaved.

    python scripts/bench_compare.py OLD_TREE NEW_TREE [--rounds 5] [--out DIR] [--full]

Each round runs the benchmark once per tree (alternating which goes first), in a subprocess
with that tree first on PYTHONPATH, with the same seed, so both measure the same problems on the
same machine within seconds of each other. For every benchmark cell (family, n, rows, strategy,
backend) the per-round ratio new/old of the median solve time is taken, and the median of those
ratios over the rounds is reported: a ratio, never an absolute time, because this machine is
shared and noisy. The "certified event path" is the default strategy (the loop's own: working
set, default chain, tie-break, certification) and the quadratic deepest-point events. Exit code 1
when its geometric-mean ratio exceeds --limit (default 1.10).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from statistics import median


def run_once(tree: Path, out: Path, full: bool) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [sys.executable, "-m", "unfalsified_opt", "bench", "--out", str(out), "--seed", "2026"]
    if not full:
        cmd.append("--quick")
    subprocess.run(cmd, env=env, check=True, cwd=tree, stdout=subprocess.DEVNULL)
    return json.loads((out / "results.json").read_text())


def cell_times(result: dict) -> dict[tuple, float]:
    times = {(c["family"], c["n"], c["rows"], c["strategy"], c["backend"]): c["median_s"]
             for c in result["cells"] if c.get("median_s")}
    for q in result.get("quadratic", []):
        if q.get("median_s"):
            times[(q["family"], 2, q.get("rows_median"), q["strategy"], q["backend"])] = \
                q["median_s"]
    return times


def is_event_path(key: tuple) -> bool:
    _, _, _, strategy, _ = key
    return strategy in ("default", "deepest", "projection")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path)
    parser.add_argument("new", type=Path)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--limit", type=float, default=1.10)
    parser.add_argument("--full", action="store_true", help="the full sweep, not --quick")
    parser.add_argument("--out", type=Path, default=None, help="write comparison.json here")
    args = parser.parse_args(argv)
    ratios: dict[tuple, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.rounds):
            order = [("old", args.old), ("new", args.new)]
            if k % 2:
                order.reverse()
            times = {label: cell_times(run_once(tree.resolve(), Path(tmp) / f"{label}{k}",
                                                args.full))
                     for label, tree in order}
            for key in times["old"].keys() & times["new"].keys():
                ratios.setdefault(key, []).append(times["new"][key] / times["old"][key])
    rows = sorted((key, median(r)) for key, r in ratios.items())
    print(f"{'family':<22} {'n':>2} {'rows':>6} {'strategy':<14} {'backend':<16} new/old")
    for key, ratio in rows:
        family, n, m, strategy, backend = key
        mark = "  <- event path" if is_event_path(key) else ""
        print(f"{family:<22} {n!s:>2} {m!s:>6} {strategy:<14} {backend:<16} {ratio:6.3f}{mark}")
    event = [r for key, r in rows if is_event_path(key)]
    overall = math.exp(sum(math.log(r) for _, r in rows) / len(rows))
    event_gm = math.exp(sum(math.log(r) for r in event) / len(event))
    print(f"\ngeometric mean new/old over {len(rows)} cells: {overall:.3f}")
    print(f"certified event path ({len(event)} cells): {event_gm:.3f} (limit {args.limit})")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "comparison.json").write_text(json.dumps(
            {"rounds": args.rounds, "full": args.full, "event_path_geomean": event_gm,
             "overall_geomean": overall,
             "cells": [{"key": list(map(str, key)), "new_over_old": r} for key, r in rows]},
            indent=1))
    return 0 if event_gm <= args.limit else 1


if __name__ == "__main__":
    raise SystemExit(main())
