"""Command line: ``unfalsified-opt list | run NAME|FILE.toml [options] | bench [options] |
falsify DATA --bank BANK.toml [options] | sweep NAME|FILE.toml --out DIR [options]``."""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from .errors import InvalidInputError, UnknownOptionError, UnknownSolverError


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="unfalsified-opt",
        description="Data-driven unfalsified adaptive control over continuum controller sets.")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list the scenarios and solvers available")
    run = sub.add_parser("run", help="run a scenario (a name from `list`, or a TOML file)")
    run.add_argument("scenario", help="scenario name (e.g. robot-arm) or path to a .toml file")
    run.add_argument("--out", type=Path, default=None,
                     help="output folder (default: runs/<scenario>)")
    run.add_argument("--set", dest="overrides", action="append", default=[],
                     metavar="KEY=VALUE", help="override a configuration value, e.g. "
                     "--set unfalsified.selection=chebyshev (repeatable)")
    run.add_argument("--solver", default=None, help="solver backend for the selection rules")
    run.add_argument("--seed", type=int, default=None, help="seed for random elements")
    run.add_argument("--no-plot", action="store_true", help="do not write figures")
    run.add_argument("--quiet", action="store_true", help="no table, no progress bar")
    _placement_arguments(run, "the scenario's independent parts (the spacecraft Monte Carlo "
                         "draws)")
    falsify = sub.add_parser(
        "falsify", help="screen a controller bank on logged data (no closed loop): which "
        "candidates the data falsify, when and by how much")
    falsify.add_argument("data", type=Path, help="logged u, y (and t) as .csv or .npz")
    falsify.add_argument("--bank", type=Path, required=True,
                         help="the bank: candidates, cost and hysteresis (.toml)")
    falsify.add_argument("--out", type=Path, default=None,
                         help="output folder (default: runs/falsify-<data name>)")
    falsify.add_argument("--no-plot", action="store_true", help="do not write figures")
    falsify.add_argument("--quiet", action="store_true", help="print nothing on success")
    sweep = sub.add_parser(
        "sweep", help="run a scenario over a grid of values and/or seeded random draws, on "
        "Dask; resumable (records per task under --out)")
    sweep.add_argument("scenario", help="scenario name or .toml file (its [sweep] table "
                       "declares the distributions of the draws)")
    sweep.add_argument("--vary", action="append", default=[], metavar="KEY=VALUES",
                       help="an axis: KEY=1,2,3 or KEY=[1,2,3] or KEY=lo:hi:n or "
                       "KEY=lo:hi:n:log (repeatable: a full grid)")
    sweep.add_argument("--draws", type=int, default=0, metavar="N",
                       help="seeded random draws per grid point (default 0)")
    sweep.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    sweep.add_argument("--metric", dest="metrics", action="append", default=[],
                       metavar="PATH", help="a path into summary.json to tabulate, e.g. "
                       "channels.elevation.final_meets_spec_on_true_plant (repeatable)")
    sweep.add_argument("--set", dest="overrides", action="append", default=[],
                       metavar="KEY=VALUE", help="override a configuration value of every run")
    sweep.add_argument("--solver", default=None, help="solver backend for the selection rules")
    sweep.add_argument("--out", type=Path, required=True,
                       help="the sweep's folder (records, table, figures); the same --out "
                       "resumes")
    sweep.add_argument("--retry-failed", action="store_true",
                       help="recompute the tasks whose record is an error")
    sweep.add_argument("--allow-code-change", action="store_true",
                       help="resume on records that another version of the code computed")
    sweep.add_argument("--no-plot", action="store_true", help="do not write figures")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    _placement_arguments(sweep, "the tasks")
    bench = sub.add_parser("bench", help="benchmark every solver backend and engine strategy "
                           "on synthetic and captured robot-arm event problems")
    bench.add_argument("--out", type=Path, default=Path("runs") / "bench",
                       help="output folder (default: runs/bench)")
    bench.add_argument("--quick", action="store_true", help="a small sweep (under a minute)")
    bench.add_argument("--seed", type=int, default=2026, help="seed of the synthetic problems")
    bench.add_argument("--quiet", action="store_true", help="no summary, no progress bar")
    return parser


def _placement_arguments(parser, what: str) -> None:
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="K",
                       help=f"run {what} on a local Dask cluster of K worker processes; 1 runs "
                       "them in this process, without Dask (default: one per core)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help=f"run {what} on the existing Dask cluster at ADDRESS "
                       "(tcp://HOST:PORT)")


def _placement(args):
    from .cluster import Placement, default_workers

    if args.scheduler is not None:
        return Placement(scheduler=args.scheduler)
    if args.workers is not None and args.workers < 1:
        raise InvalidInputError(f"--workers must be at least 1, got {args.workers}")
    return Placement(workers=args.workers if args.workers is not None else default_workers())


def _bench(args) -> int:
    from .bench import run_bench

    if args.seed < 0:
        raise InvalidInputError(f"--seed must be a non-negative integer, got {args.seed}")
    result = run_bench(_output_folder(args.out), quick=args.quick, seed=args.seed,
                       progress=not args.quiet)
    if not args.quiet:
        for h in result["headline"]:
            print(f"n={h['n']} rows={h['rows']}: engine {h['engine_default_s'] * 1e3:.3f} ms, "
                  f"{h['naive_over_engine']:.0f}× faster than naive cvxpy, "
                  f"{h['engine_over_floor']:.2f}× the NumPy floor")
        print(f"wrote {args.out}/report.md ({result['wall_time_s']:.0f} s)")
    return 0


def _list() -> int:
    from .config import load_config, scenario_names
    from .scenarios import REGISTRY
    from .solvers import available_solvers

    print("scenarios:")
    configured = {name: load_config(name)["scenario"] for name in scenario_names()}
    width = max(len(name) for name in configured)
    for name, scenario_id in configured.items():
        entry = REGISTRY.get(scenario_id)
        what = (f"{entry.section:<8} {entry.description}" if entry is not None
                else "(configuration only; no runner yet)")
        print(f"  {name:<{width}}  {what}")
    print("solvers: " + ", ".join(available_solvers()))
    return 0


def _output_folder(out: Path) -> Path:
    """``out`` as an existing, writable folder (created if need be), or InvalidInputError."""
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"--out {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        raise InvalidInputError(f"--out {out}: cannot write there ({exc.strerror or exc})") from exc
    return out


def _run(args) -> int:
    from .config import apply_overrides, load_config, without_sweep
    from .scenarios import check_config, run
    from .solvers import get_backend

    if args.solver is not None:
        get_backend(args.solver)  # fail fast on an unknown name
    if args.seed is not None and args.seed < 0:
        raise InvalidInputError(f"--seed must be a non-negative integer, got {args.seed}")
    config = apply_overrides(without_sweep(load_config(args.scenario)), args.overrides)
    scenario_id = config["scenario"]
    check_config(scenario_id, config)
    out = _output_folder(args.out if args.out is not None else Path("runs") / scenario_id)
    run(config, out, solver=args.solver, seed=args.seed, plot=not args.no_plot, quiet=args.quiet,
        placement=_placement(args))
    return 0


def _sweep(args) -> int:
    from .sweep import Sweep
    from .sweep.report import report

    vary = {}
    for item in args.vary:
        key, sep, spec = item.partition("=")
        if not sep or not key.strip():
            raise InvalidInputError(f"--vary expects KEY=VALUES, got {item!r}")
        if key.strip() in vary:
            raise InvalidInputError(f"--vary {key.strip()}: given twice")
        vary[key.strip()] = spec
    sweep = Sweep(args.scenario, out=args.out, vary=vary, draws=args.draws, seed=args.seed,
                  metrics=args.metrics, overrides=args.overrides, solver=args.solver,
                  retry_failed=args.retry_failed, allow_code_change=args.allow_code_change)
    placement = _placement(args)
    try:
        table = sweep.run(workers=None if placement.scheduler else placement.workers,
                          scheduler=placement.scheduler, progress=not args.quiet,
                          plot=not args.no_plot)
    except KeyboardInterrupt:
        done = sweep.table()
        print(f"unfalsified-opt: interrupted: {int((done['status'] != 'missing').sum())} of "
              f"{len(done)} tasks have records in {args.out}; run the same command again to "
              "compute the rest", file=sys.stderr)
        return 130
    if not args.quiet:
        print(report(sweep, table))
    outcome = table.attrs["outcome"]
    return 1 if outcome.lost else 0


def _falsify(args) -> int:
    from .bank.screening import run_falsify

    out = args.out if args.out is not None else Path("runs") / f"falsify-{args.data.stem}"
    run_falsify(args.data, args.bank, _output_folder(out), plot=not args.no_plot,
                quiet=args.quiet)
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "list":
            return _list()
        if args.command == "bench":
            return _bench(args)
        if args.command == "falsify":
            return _falsify(args)
        if args.command == "sweep":
            return _sweep(args)
        return _run(args)
    except (InvalidInputError, UnknownOptionError, UnknownSolverError) as exc:
        print(f"unfalsified-opt: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
