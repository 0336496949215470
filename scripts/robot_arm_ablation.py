"""Ablation and sensitivity of the robot-arm remedies for actuator lag → docs/robot-arm-ablation.md.

    python scripts/robot_arm_ablation.py             # the committed page, on every core
    python scripts/robot_arm_ablation.py --spread 0  # nominal tables only
    python scripts/robot_arm_ablation.py --workers 1 --perturbation 1e-15 --out /tmp/ablation.md

Every row is a variant (a list of ``section.key=value`` overrides) of a sweep of the robot-arm
scenario (``unfalsified_opt.sweep``): one task per row, a full 5 s ``unfalsified-opt run
robot-arm`` of the unfalsified controller for the three actuator cases (of Slotine–Li for the
baseline row); rows whose overrides make the same configuration share one task. Nothing
here is tuned after the fact: the tables are what the listed configurations measure.

The nominal tables are one sweep without draws. With ``--spread N`` (default 5) a second sweep
runs every row N more times, draw k from q(0)·(1 + ε·z), z ~ N(0, I) from
``SeedSequence(seed, spawn_key=(k, 0))`` (the sweep's ``relative_normal`` on ``plant.q0``, the
same draws for every row), and a second pair of tables gives the nominal value with the range
over the perturbed runs and how many of them took a different sequence of events (read from
each kept run's events.csv). The lag cases switch between qualitatively different event
histories under perturbations far below any physical tolerance, so a single run is not a
reproducible number there; the spread is.

Both sweeps keep their records under ``--sweep-dir`` (default runs/robot-arm-ablation/), each in
a folder named by a digest of the sources of the installed package (and the versions of its
dependencies) and of the sweep: a re-run resumes what an interrupted one left, a larger
``--spread`` computes only the new draws, and code that changed starts a new folder instead of
reusing runs of other code (the engine would refuse to resume on it). Once the page is written
the folders of other sources are removed (``--keep-stale`` keeps them).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import itertools
import json
import math
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

import unfalsified_opt
from unfalsified_opt.cluster import default_workers
from unfalsified_opt.config import apply_overrides, load_config
from unfalsified_opt.errors import InvalidInputError, UnknownOptionError
from unfalsified_opt.outputs import versions
from unfalsified_opt.sweep import Sweep
from unfalsified_opt.sweep.records import LOCK

LITERAL = ["unfalsified.prior=none", "unfalsified.selection=chebyshev",
           "unfalsified.empty_policy=relax", "unfalsified.relax_margin=0.1"]
ABLATION = [
    ("literal (monograph: no prior, Chebyshev, relax to 1.1 γ*)", LITERAL),
    ("+ inertia prior H(θ) ≻ 0", ["unfalsified.relax_margin=0.1"]),
    ("+ relax to 2 γ* (hysteresis margin 1) = **default**", []),
    ("default without the prior", ["unfalsified.prior=none"]),
    ("default with the window policy (0.25 s)", ["unfalsified.empty_policy=window"]),
    ("default with deep projection (depth 0.7)", ["unfalsified.selection=deep_projection"]),
    ("default with deep projection and the window policy",
     ["unfalsified.selection=deep_projection", "unfalsified.empty_policy=window"]),
    ("default with plain projection", ["unfalsified.selection=projection"]),
    ("default with the least-level point (Thm 2.4) on relaxation",
     ["unfalsified.relax_selection=least_level"]),
    ("default with reset on emptiness", ["unfalsified.empty_policy=reset"]),
]
MARGINS = [(f"{selection}, {margin}",
            [f"unfalsified.selection={selection}", f"unfalsified.relax_margin={margin}"])
           for selection, margin in itertools.product(("chebyshev", "deep_projection"),
                                                      (0.25, 0.5, 1.0, 2.0, 4.0))]
BASELINE = ("Slotine–Li baseline", ['run.controllers=["slotine_li"]'])
UNFALSIFIED = 'run.controllers=["unfalsified"]'
SPREAD = 5
PERTURBATION = 1e-6
SWEEP_DIR = Path("runs/robot-arm-ablation")
FOLDER = re.compile(r"(?P<kind>nominal|spread)-(?P<code>[0-9a-f]{12})-[0-9a-f]{12}")
"""A sweep folder of this script: its kind, the sources' digest, the sweep's identity."""

EXPLANATION = """\
## Reproducibility

Some lag cells are not robust numbers. A falsification event replaces θ̂, the torque steps, the
lagging actuator cannot follow it, and the next samples decide whether the set is falsified
again, emptied (a relaxation to a new level) or left alone; one event that goes the other way
changes every later set, level and θ̂. Measured on the "+ inertia prior" 5 Hz cell at commit
520ad35 (the issue-9 engine) with `python scripts/robot_arm_drift.py` (`--perturbation`,
`--perturb d_bar`, `--solver` as named; five seeded runs each):

- A relative 1e-15 perturbation of q(0) (a few ulps) or of d̄ changes no event: the joint angles
  of the perturbed and the nominal run differ by 3e-11–6e-10 rad at 1 s, 1e-8–1e-7 at 3 s and
  2e-6–3e-5 at 5 s, and the table's digits do not move. With 1e-9 two of five runs shift one
  event by 1 ms near 4.57 s and one takes another event history from 3.50 s (an emptying becomes
  a data reset); the RMS error moves by up to 2.3 % and the RMS torque by up to 15 %. With 1e-6
  (the ε of the spread below, with the drift script's own draws) all five runs take another
  event history, from 2.52 s (three runs) or 3.50 s (two), and the RMS error of q1 ranges over
  0.37–0.63 rad against 0.42 nominal.
- A different but equally valid answer of the event solve has the same effect: the Clarabel-only
  chain (`--solver clarabel`) gives 0.474, 0.439 rad; 3143, 3002 N·m for that cell, the default
  DAQP→Clarabel chain 0.419, 0.373 rad; 1803, 1015 N·m. So does a code change that moves the
  selected θ̂ within the solver's tolerance, which is what made the first committed table stale
  and moves this cell from commit to commit: the first table was generated with the code of
  a6e63a3 (that cell 0.419, 0.373 rad; 1803, 1015 N·m, which that code still reproduces
  exactly); 0445ef7 (no QP polishing of active-set answers) moved four other cells, and b534269
  (iterative refinement in the working-set loop) moved this one to 0.633, 0.588 rad; 4806,
  2956 N·m, the figures another 2-core machine reported and the table of a0fe2b5 showed. The
  issue-9 certification changes (certifying θ̂ itself with a rounding bound, relative
  tolerances) moved it back to 0.419, 0.373 rad; 1803, 1015 N·m, the digits of a6e63a3.
- The run does not depend on the BLAS kernel or thread count: OpenBLAS with the SkylakeX,
  Haswell or Sandybridge kernel (`OPENBLAS_CORETYPE`) and `OPENBLAS_NUM_THREADS=1`, or 2
  threads with `OPENBLAS_L2_SIZE` unset, gives the same digits (the Sandybridge kernel changes
  the last bits of θ̂, not the table). The drift script prints the kernel in use when
  threadpoolctl is installed; it was not installed for the measurement at 520ad35, where the
  kernels were selected by `OPENBLAS_CORETYPE` only (at a0fe2b5 threadpoolctl confirmed them).

The old table and the kernel comparison, by command:

```bash
git worktree add /tmp/a6e a6e63a3
git show 0be19d2:scripts/robot_arm_ablation.py > /tmp/ablation_0be19d2.py
PYTHONPATH=/tmp/a6e python /tmp/ablation_0be19d2.py --out /tmp/a6e.md   # = the table of 0be19d2
git show 0be19d2:docs/robot-arm-ablation.md | diff - /tmp/a6e.md
OPENBLAS_CORETYPE=Haswell OPENBLAS_NUM_THREADS=1 python scripts/robot_arm_drift.py --runs 1
```

For the cells listed below the spread, quote the spread, not the single number; the
qualitative findings (which configurations stay bounded, which remedy helps) hold across it.
"""


def _code_version() -> str:
    """The last commit that changed the package or the scenarios (and whether the sources
    differed from it): a table is stale when this differs from the code it is read against,
    and commits that touch only docs or tests do not make it so."""
    package = Path(unfalsified_opt.__file__).resolve().parent

    def git(*command: str) -> str:
        done = subprocess.run(["git", "-C", str(package), *command], capture_output=True,
                              text=True, check=False)
        return done.stdout.strip() if done.returncode == 0 else ""

    commit = git("log", "-1", "--format=%h", "--", str(package), str(package.parent / "scenarios"))
    if not commit:
        return "the installed package (no git checkout)"
    dirty = git("status", "--porcelain", "--", str(package), str(package.parent / "scenarios"))
    return f"commit {commit}" + (" with uncommitted changes" if dirty else "")


def _sources_digest(package: Path | None = None) -> str:
    """A digest of the package's sources (``package``: the installed unfalsified_opt), of the
    scenario files beside it and of the dependencies' versions: what decides a run besides the
    configuration, which the sweep's identity already covers. Content, not git, so uncommitted
    edits count too. It covers at least what the sweep engine's own check of the code reads, so
    a folder this names is never one the engine refuses as other code's."""
    package = package or Path(unfalsified_opt.__file__).resolve().parent
    digest = hashlib.sha256(json.dumps(versions(), sort_keys=True).encode("utf-8"))
    files = [p for p in package.rglob("*") if p.is_file() and p.suffix in (".py", ".toml")
             and "__pycache__" not in p.parts] + sorted(
        (package.parent / "scenarios").glob("*.toml"))
    for path in sorted(files):
        digest.update(path.relative_to(package.parent).as_posix().encode("utf-8") + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


def _sweep(kind: str, base: dict, variants: dict, draws: int, args, code: str) -> Sweep:
    """The sweep of ``kind`` (nominal or spread) in its folder under --sweep-dir, named by
    ``code`` (the sources' digest) and the sweep's identity."""
    distributions = {"plant.q0": {"distribution": "relative_normal",
                                  "std": args.perturbation}} if draws else {}
    seed = args.seed if draws else 0  # the nominal runs draw nothing: one folder for any seed

    def make(out: Path) -> Sweep:
        return Sweep(base, out=out, variants=variants, draws=draws, seed=seed,
                     distributions=distributions, solver=args.solver, keep_runs=True)

    # Constructing a Sweep touches no file: the first gives the identity that names the folder.
    key = hashlib.sha256(make(args.sweep_dir).identity.encode("utf-8")).hexdigest()
    return make(args.sweep_dir / f"{kind}-{code[:12]}-{key[:12]}")


def _distinct(base: dict, rows: list[tuple[str, list[str]]]) -> tuple[dict, dict]:
    """The sweep's variants, one per distinct configuration, and each row's variant: rows
    whose overrides make the same configuration (the default and "chebyshev, 1.0") share a
    run instead of computing it twice."""
    variants, same_as, first = {}, {}, {}
    for label, overrides in rows:
        try:
            config = apply_overrides(base, overrides)
        except (InvalidInputError, UnknownOptionError) as exc:
            raise type(exc)(f"row {label!r}: {exc}") from exc
        same_as[label] = first.setdefault(json.dumps(config, sort_keys=True), label)
        if same_as[label] == label:
            variants[label] = overrides
    return variants, same_as


def _prune(sweep_dir: Path, code: str) -> list[str]:
    """Remove this script's sweep folders that other sources wrote (they cannot be reused,
    and each holds ≈ 80 MB of kept runs), except one a sweep is running on (its lock is
    held); returns the names removed."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no way to tell a running sweep's folder, so keep them all
        return []

    removed = []
    for folder in sorted(sweep_dir.iterdir()):
        named = FOLDER.fullmatch(folder.name)
        if not (named and named["code"] != code[:12] and (folder / "sweep.json").is_file()):
            continue
        with open(folder / LOCK, "a+", encoding="utf-8") as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                print(f"kept {folder} (a sweep is running on it)")
                continue
            shutil.rmtree(folder)
        removed.append(folder.name)
    return removed


def _run(sweep: Sweep, kind: str, workers: int, outcomes: dict) -> dict:
    """Run (or resume) ``sweep`` (its outcome into ``outcomes[kind]``); its kept runs by
    variant, in draw order, each a list of (column, case metrics, events) over the actuator
    cases. SystemExit if any task did not finish: a page with a hole would look like a
    measurement."""
    table = sweep.run(workers=workers, plot=False, progress=True)
    outcome = outcomes[kind] = table.attrs["outcome"]
    print(f"{kind}: {len(table)} runs, {outcome.computed} computed, {outcome.reused} from "
          f"{sweep.out}, {outcome.wall_time_s:.0f} s", flush=True)
    bad = table[table["status"] != "ok"]
    if len(bad):
        lines = [f"  {row.task} ({row.variant}"
                 + ("" if pd.isna(row.draw) else f", draw {row.draw}") + f"): {row.status}"
                 + ("" if pd.isna(row.error) else f" — {row.error}")
                 for row in bad.itertuples()]
        raise SystemExit(f"{len(bad)} of the {kind} runs did not finish (re-run to retry "
                         "the missing ones):\n" + "\n".join(lines))
    runs: dict[str, list] = {}
    for row in table.sort_values(["point", "draw"], na_position="first").itertuples():
        runs.setdefault(row.variant, []).append(_kept_run(sweep.out / "runs" / row.task))
    return runs


def _kept_run(folder: Path) -> list[tuple[str, dict, tuple]]:
    cases = json.loads((folder / "summary.json").read_text(encoding="utf-8"))["cases"]
    events: dict[str, list] = {}
    with open(folder / "events.csv", newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            # samples in µs, as integers: the comparison is of samples, not of float text
            events.setdefault(row["case"], []).append((row["kind"], round(float(row["t"]) * 1e6)))
    return [(_column(m["actuator_bandwidth_hz"]), m, tuple(events.get(label, ())))
            for label, m in cases.items()]


def _column(bandwidth) -> str:
    bandwidth = float(bandwidth)  # summary.json writes an ideal actuator's as "inf"
    return "ideal" if math.isinf(bandwidth) else f"{bandwidth:g} Hz"


def _cell(m: dict) -> str:
    if not m["bounded"]:
        return f"diverged {m['diverged_at_s']:.2f} s"
    e, u = m["rms_error_rad"], m["rms_torque_nm"]
    f = m.get("falsifications_per_interval")
    falsified = "" if f is None else f"; {f['median']:g}/int"
    return f"{e[0]:.3f}, {e[1]:.3f} rad; {u[0]:.0f}, {u[1]:.0f} N·m{falsified}"


def _value(nominal: float, values: list[float], digits: int) -> str:
    """The nominal value, with [min–max] over every run when the printed digits differ."""
    low, high = f"{min(values):.{digits}f}", f"{max(values):.{digits}f}"
    return f"{nominal:.{digits}f}" + ("" if low == high else f" [{low}–{high}]")


def _spread_cell(nominal: dict, nominal_events: tuple,
                 runs: list[tuple[dict, tuple]]) -> tuple[str, int]:
    """The cell over the nominal and the perturbed runs, and how many changed their events."""
    every = [nominal] + [m for m, _ in runs]
    bounded = [m for m in every if m["bounded"]]
    diverged = [m["diverged_at_s"] for m in every if not m["bounded"]]
    parts = []
    if bounded and nominal["bounded"]:
        for key, digits, unit in (("rms_error_rad", 3, "rad"), ("rms_torque_nm", 0, "N·m")):
            parts.append(", ".join(_value(nominal[key][j], [m[key][j] for m in bounded], digits)
                                   for j in range(2)) + f" {unit}")
    elif bounded:
        errors = [m["rms_error_rad"][0] for m in bounded]
        parts.append(f"bounded in {len(bounded)}/{len(every)}: q1 {min(errors):.3f}–"
                     f"{max(errors):.3f} rad")
    if diverged:
        when = (f"{diverged[0]:.2f} s" if f"{min(diverged):.2f}" == f"{max(diverged):.2f}"
                else f"{min(diverged):.2f}–{max(diverged):.2f} s")
        parts.append(f"diverged {when} in {len(diverged)}/{len(every)}")
    changed = [t for t in (_first_difference(nominal_events, events) for _, events in runs)
               if t is not None]
    if changed:
        parts.append(f"events differ in {len(changed)}/{len(runs)} from {min(changed):.3f} s")
    elif nominal_events:
        parts.append("same events in every run")
    return "; ".join(parts), len(changed)


def _first_difference(a: tuple, b: tuple) -> float | None:
    """Time (s) of the first event that differs in kind or sample between two runs."""
    for (kind_a, t_a), (kind_b, t_b) in zip(a, b, strict=False):
        if kind_a != kind_b or t_a != t_b:
            return min(t_a, t_b) * 1e-6
    if len(a) != len(b):
        return (a[len(b)][1] if len(a) > len(b) else b[len(a)][1]) * 1e-6
    return None


def _row(nominal: list, perturbed: list[list]) -> tuple[list[str], list[str], list[str]]:
    """Nominal cells, spread cells (with draws) and the actuators whose events changed."""
    nominal_cells, spread_cells, changed = [], [], []
    for j, (column, metrics, events) in enumerate(nominal):
        nominal_cells.append(_cell(metrics))
        if perturbed:
            cell, n_changed = _spread_cell(metrics, events,
                                           [(run[j][1], run[j][2]) for run in perturbed])
            spread_cells.append(cell)
            if n_changed:
                changed.append(column)
    return nominal_cells, spread_cells, changed


def _changed_sentence(rows: list, spread: int) -> str:
    changed = [f"{label} at {column}" for label, (_, _, columns) in rows for column in columns]
    if not changed:
        return f"No cell changed its sequence of events in any of the {spread} perturbed runs."
    return ("Cells whose sequence of events changed in at least one perturbed run (the others "
            "are the same in every run): " + "; ".join(changed) + ".")


def _table(title: str, columns: list[str], rows: list[tuple[str, list[str]]]) -> list[str]:
    head = [f"| {title} | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    return head + [f"| {label} | " + " | ".join(cells) + " |" for label, cells in rows]


def _arguments(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/robot-arm-ablation.md"))
    parser.add_argument("--spread", type=int, default=SPREAD,
                        help="perturbed runs per cell (0: nominal tables only)")
    parser.add_argument("--perturbation", type=float, default=PERTURBATION,
                        help="relative size ε of the perturbation of q(0)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--solver", default=None,
                        help="backend chain of the selection (default: the scenario's)")
    parser.add_argument("--workers", type=int, default=None,
                        help="Dask worker processes (1: this process; default: the cores)")
    parser.add_argument("--sweep-dir", type=Path, default=SWEEP_DIR,
                        help=f"where the sweeps keep their records (default {SWEEP_DIR}/)")
    parser.add_argument("--keep-stale", action="store_true",
                        help="keep the sweep folders of other sources (removed by default "
                             "once the page is written)")
    args = parser.parse_args(argv)
    if args.spread < 0 or not (math.isfinite(args.perturbation) and args.perturbation > 0):
        parser.error("--spread must be ≥ 0 and --perturbation a positive number")
    if args.seed < 0:
        parser.error("--seed must be ≥ 0")
    if args.workers is None:
        args.workers = default_workers()
    elif args.workers < 1:
        parser.error("--workers must be ≥ 1")
    return args


def _command(args) -> str:
    """The command that regenerates the page: the options that change what it says (where the
    records are and how many workers compute them do not)."""
    options = [f"--spread {args.spread}"] if args.spread != SPREAD else []
    if args.spread and args.perturbation != PERTURBATION:
        options.append(f"--perturbation {args.perturbation:g}")
    if args.spread and args.seed != 0:
        options.append(f"--seed {args.seed}")
    if args.solver is not None:
        options.append(f"--solver {args.solver}")
    return " ".join(["python scripts/robot_arm_ablation.py", *options])


def main(argv: list[str] | None = None) -> dict:
    """Write the page; returns each sweep's ``SweepOutcome`` by kind (nominal, spread)."""
    args = _arguments(argv)
    outcomes: dict = {}
    started = time.perf_counter()
    base = load_config("robot-arm")
    rows = [BASELINE] + [(label, [UNFALSIFIED, *overrides])
                         for label, overrides in ABLATION + MARGINS]
    if len(dict(rows)) != len(rows):
        raise SystemExit("two rows of the ablation have the same label")
    try:
        variants, same_as = _distinct(base, rows)
        code = _sources_digest()
        sweeps = {"nominal": _sweep("nominal", base, variants, 0, args, code)}
        if args.spread:
            sweeps["spread"] = _sweep("spread", base, variants, args.spread, args, code)
        print(f"{len(rows)} rows ({len(variants)} distinct configurations) on {args.workers} "
              f"worker(s), records under {args.sweep_dir}/", flush=True)
        nominal = _run(sweeps["nominal"], "nominal", args.workers, outcomes)
        perturbed = _run(sweeps["spread"], "spread", args.workers, outcomes) if args.spread else {}
    except (InvalidInputError, UnknownOptionError) as exc:
        raise SystemExit(f"robot_arm_ablation: {exc}") from exc
    columns = [column for column, _, _ in nominal[BASELINE[0]][0]]
    cells = {}
    for label, _ in rows:
        run = same_as[label]
        if [column for column, _, _ in nominal[run][0]] != columns:
            raise SystemExit(f"{label}: its run has other actuator cases than the baseline's")
        cells[label] = _row(nominal[run][0], perturbed.get(run, []))
        print(f"| {label} | " + " | ".join(cells[label][0]) + " |", flush=True)
    ablation = [(label, cells[label]) for label, _ in [BASELINE, *ABLATION]]
    margins = [(label, cells[label]) for label, _ in MARGINS]
    lines = ["# Robot arm: what each remedy for actuator lag contributes", "",
             f"Generated by `{_command(args)}` from the code of {_code_version()} (it prints its "
             "running time). Each cell: RMS "
             "tracking error q1, q2; RMS torque u1, u2; median falsifications per 0.5 s "
             f"interval. {float(base['simulation']['duration']):g} s runs, scenario defaults of "
             "`scenarios/robot-arm.toml` unless listed.",
             "", "## Ablation", ""]
    lines += _table("configuration", columns, [(label, c[0]) for label, c in ablation])
    lines += ["", "## Sensitivity to the relax margin (the one number chosen by measurement)", ""]
    lines += _table("selection, relax margin", columns, [(label, c[0]) for label, c in margins])
    if args.spread:
        lines += ["", EXPLANATION,
                  f"## Spread over {args.spread} seeded perturbations of q(0) (relative "
                  f"ε = {args.perturbation:g}, seed {args.seed})", "",
                  "Each cell: the nominal RMS errors and torques, with [min–max] over the "
                  "nominal and the perturbed runs where their printed digits differ; diverged "
                  "runs; and in how many perturbed runs the sequence of events (kind and "
                  "sample) differs from the nominal one, from the earliest such time. "
                  "Perturbed run k starts from q(0)·(1 + ε z) with z ~ N(0, I) drawn from "
                  "`SeedSequence(seed, spawn_key=(k, 0))`, the sweep engine's "
                  "`relative_normal` draws (the same for every row). Up to the page generated "
                  "from the code of 520ad35, z came from `numpy.random.default_rng(seed)`, so "
                  "the ranges of earlier versions of this page are over other perturbed runs.",
                  "", _changed_sentence(ablation + margins, args.spread), ""]
        lines += _table("configuration", columns, [(label, c[1]) for label, c in ablation])
        lines += [""]
        lines += _table("selection, relax margin", columns,
                        [(label, c[1]) for label, c in margins])
    args.out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {args.out} in {time.perf_counter() - started:.0f} s on {args.workers} "
          "worker(s)")
    if not args.keep_stale:
        for name in _prune(args.sweep_dir, code):
            print(f"removed {args.sweep_dir / name} (runs of other sources)")
    return outcomes


if __name__ == "__main__":
    main(sys.argv[1:])
