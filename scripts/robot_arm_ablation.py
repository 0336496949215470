"""Ablation and sensitivity of the robot-arm remedies for actuator lag → docs/robot-arm-ablation.md.

    python scripts/robot_arm_ablation.py             # the committed page, ≈ 3 min idle, 7 loaded
    python scripts/robot_arm_ablation.py --spread 0  # nominal tables only, ≈ 30 s
    python scripts/robot_arm_ablation.py --perturbation 1e-15 --out /tmp/ablation.md

Every row is a full 5 s run of the unfalsified controller for the three actuator cases; the
Slotine–Li row is the baseline. Nothing here is tuned after the fact: the tables are what the
listed configurations measure.

With ``--spread N`` (default 5) every cell is run N more times from an initial state
q(0)·(1 + ε·z), z ~ N(0, I) drawn from ``numpy.random.default_rng(seed)`` (the same N draws for
every cell), and a second pair of tables gives the nominal value with the range over the
perturbed runs and how many of them took a different sequence of events. The lag cases switch
between qualitatively different event histories under perturbations far below any physical
tolerance, so a single run is not a reproducible number there; the spread is.
"""

from __future__ import annotations

import argparse
import copy
import itertools
import math
import subprocess
import time
from pathlib import Path

import numpy as np

import unfalsified_opt
from unfalsified_opt.config import apply_overrides, load_config
from unfalsified_opt.scenarios.robot_arm import ArmCase, case_metrics, simulate_case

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
BANDWIDTHS = (math.inf, 20.0, 5.0)
COLUMNS = ("ideal", "20 Hz", "5 Hz")
SPREAD = 5
PERTURBATION = 1e-6
HEAD = "| {} | ideal | 20 Hz | 5 Hz |\n|---|---|---|---|"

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
  (the spread below) all five runs take another event history, from 2.52 s (three runs) or
  3.50 s (two), and the RMS error of q1 ranges over 0.37–0.63 rad against 0.42 nominal.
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


def _metrics(config: dict, bandwidth: float, controller: str, solver: str | None):
    result = simulate_case(config, ArmCase(controller, bandwidth), solver=solver)
    events = tuple((e.kind, round(e.t * 1e6)) for e in result.events)
    return case_metrics(result, config), events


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


def _perturbed(config: dict, z: np.ndarray, eps: float) -> dict:
    config = copy.deepcopy(config)
    q0 = np.asarray(config["plant"]["q0"], dtype=float)
    config["plant"]["q0"] = (q0 * (1.0 + eps * z)).tolist()
    return config


def run_row(base: dict, overrides: list[str], args, draws: np.ndarray,
            controller: str = "unfalsified") -> tuple[list[str], list[str], list[str]]:
    """Nominal cells, spread cells (with draws) and the actuators whose events changed."""
    config = apply_overrides(base, overrides)
    nominal_cells, spread_cells, changed = [], [], []
    for bandwidth, column in zip(BANDWIDTHS, COLUMNS, strict=True):
        nominal, events = _metrics(config, bandwidth, controller, args.solver)
        nominal_cells.append(_cell(nominal))
        if draws.size:
            runs = [_metrics(_perturbed(config, z, args.perturbation), bandwidth, controller,
                             args.solver) for z in draws]
            cell, n_changed = _spread_cell(nominal, events, runs)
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


def _table(title: str, rows: list[tuple[str, list[str]]]) -> list[str]:
    return [HEAD.format(title)] + [f"| {label} | " + " | ".join(cells) + " |"
                                   for label, cells in rows]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/robot-arm-ablation.md"))
    parser.add_argument("--spread", type=int, default=SPREAD,
                        help="perturbed runs per cell (0: nominal tables only)")
    parser.add_argument("--perturbation", type=float, default=PERTURBATION,
                        help="relative size ε of the perturbation of q(0)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--solver", default=None,
                        help="backend chain of the selection (default: the scenario's)")
    args = parser.parse_args()
    if args.spread < 0 or not (math.isfinite(args.perturbation) and args.perturbation > 0):
        parser.error("--spread must be ≥ 0 and --perturbation a positive number")
    started = time.perf_counter()
    draws = np.random.default_rng(args.seed).standard_normal((args.spread, 2))
    base = load_config("robot-arm")
    options = [f"--spread {args.spread}"] if args.spread != SPREAD else []
    if args.spread and args.perturbation != PERTURBATION:
        options.append(f"--perturbation {args.perturbation:g}")
    if args.spread and args.seed != 0:
        options.append(f"--seed {args.seed}")
    if args.solver is not None:
        options.append(f"--solver {args.solver}")
    command = " ".join(["python scripts/robot_arm_ablation.py", *options])
    ablation, margins = [], []
    for label, overrides, controller, into in (
            [("Slotine–Li baseline", [], "slotine_li", ablation)]
            + [(label, overrides, "unfalsified", ablation) for label, overrides in ABLATION]
            + [(label, overrides, "unfalsified", margins) for label, overrides in MARGINS]):
        into.append((label, run_row(base, overrides, args, draws, controller)))
        print(f"| {label} | " + " | ".join(into[-1][1][0]) + " |", flush=True)
    lines = ["# Robot arm: what each remedy for actuator lag contributes", "",
             f"Generated by `{command}` from the code of {_code_version()} (it prints its "
             "running time). Each cell: RMS "
             "tracking error q1, q2; RMS torque u1, u2; median falsifications per 0.5 s "
             f"interval. {float(base['simulation']['duration']):g} s runs, scenario defaults of "
             "`scenarios/robot-arm.toml` unless listed.",
             "", "## Ablation", ""]
    lines += _table("configuration", [(label, cells[0]) for label, cells in ablation])
    lines += ["", "## Sensitivity to the relax margin (the one number chosen by measurement)", ""]
    lines += _table("selection, relax margin", [(label, cells[0]) for label, cells in margins])
    if args.spread:
        lines += ["", EXPLANATION,
                  f"## Spread over {args.spread} seeded perturbations of q(0) (relative "
                  f"ε = {args.perturbation:g}, seed {args.seed})", "",
                  "Each cell: the nominal RMS errors and torques, with [min–max] over the "
                  "nominal and the perturbed runs where their printed digits differ; diverged "
                  "runs; and in how many perturbed runs the sequence of events (kind and "
                  "sample) differs from the nominal one, from the earliest such time.", "",
                  _changed_sentence(ablation + margins, args.spread), ""]
        lines += _table("configuration", [(label, cells[1]) for label, cells in ablation])
        lines += [""]
        lines += _table("selection, relax margin",
                        [(label, cells[1]) for label, cells in margins])
    args.out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {args.out} in {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
