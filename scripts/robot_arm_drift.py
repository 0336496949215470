"""How far two robot-arm runs that differ by rounding drift apart (docs/robot-arm-ablation.md).

    python scripts/robot_arm_drift.py                                   # "+ inertia prior", 5 Hz
    python scripts/robot_arm_drift.py --perturbation 1e-9
    python scripts/robot_arm_drift.py --perturb d_bar
    python scripts/robot_arm_drift.py --bandwidth 20 --set unfalsified.empty_policy=reset

Runs one unfalsified case nominally and ``--runs`` times with q(0) (or d̄) scaled by
(1 + ε·z), z ~ N(0, I) from ``numpy.random.default_rng(seed)``. For each perturbed run it prints
the RMS numbers, the first sample at which θ̂ differs, the first event that differs in kind or
sample, and the largest joint-angle difference at 1, 2, 3, 4 and 5 s. It also prints the BLAS
kernel in use (threadpoolctl, if installed), so runs under different ``OPENBLAS_*`` settings
can be compared. Each run takes about a second.
"""

from __future__ import annotations

import argparse
import copy
import math

import numpy as np

from unfalsified_opt.config import apply_overrides, load_config
from unfalsified_opt.scenarios.robot_arm import ArmCase, case_metrics, simulate_case

CHECK_TIMES_S = (1.0, 2.0, 3.0, 4.0, 5.0)


def _blas() -> str:
    try:
        import threadpoolctl
    except ImportError:
        return "BLAS kernel: unknown (pip install threadpoolctl to see it)"
    return "BLAS: " + ", ".join(f"{i['internal_api']} {i.get('version')} "
                                f"{i.get('architecture')} threads={i['num_threads']}"
                                for i in threadpoolctl.threadpool_info())


def _run(config: dict, bandwidth: float, solver: str | None):
    result = simulate_case(config, ArmCase("unfalsified", bandwidth), solver=solver)
    return result, case_metrics(result, config)


def _numbers(m: dict) -> str:
    if not m["bounded"]:
        return f"diverged {m['diverged_at_s']:.3f} s"
    e, u = m["rms_error_rad"], m["rms_torque_nm"]
    return f"{e[0]:.4f}, {e[1]:.4f} rad; {u[0]:.0f}, {u[1]:.0f} N·m"


def _first_event_difference(a, b) -> str:
    for x, y in zip(a, b, strict=False):
        if x.kind != y.kind or round(x.t * 1e6) != round(y.t * 1e6):
            return f"{y.t:.3f} s {y.kind} → {x.t:.3f} s {x.kind}"
    if len(a) != len(b):
        return f"event count {len(b)} → {len(a)}"
    return "none"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bandwidth", type=float, default=5.0, help="Hz; inf = ideal")
    parser.add_argument("--set", action="append", dest="overrides", metavar="KEY=VALUE",
                        help="scenario override (default: unfalsified.relax_margin=0.1)")
    parser.add_argument("--perturb", choices=("q0", "d_bar"), default="q0")
    parser.add_argument("--perturbation", type=float, default=1e-15, help="relative ε")
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--solver", default=None)
    args = parser.parse_args()
    if args.runs < 1 or not (math.isfinite(args.perturbation) and args.perturbation > 0):
        parser.error("--runs must be ≥ 1 and --perturbation a positive number")
    overrides = ["unfalsified.relax_margin=0.1"] if args.overrides is None else args.overrides
    config = apply_overrides(load_config("robot-arm"), overrides)
    section = "plant" if args.perturb == "q0" else "unfalsified"
    print(_blas())
    print(f"case: {args.bandwidth:g} Hz, {' '.join(overrides) or 'defaults'}; perturb "
          f"{args.perturb} by ε = {args.perturbation:g}, seed {args.seed}")
    nominal, m0 = _run(config, args.bandwidth, args.solver)
    print(f"nominal: {_numbers(m0)}; {len(nominal.events)} events")
    draws = np.random.default_rng(args.seed).standard_normal((args.runs, 2))
    dt = float(config["simulation"]["dt"])
    for i, z in enumerate(draws):
        perturbed = copy.deepcopy(config)
        value = np.asarray(perturbed[section][args.perturb], dtype=float)
        perturbed[section][args.perturb] = (value * (1.0 + args.perturbation * z)).tolist()
        result, m = _run(perturbed, args.bandwidth, args.solver)
        k = min(np.count_nonzero(np.isfinite(result.q[:, 0])),
                np.count_nonzero(np.isfinite(nominal.q[:, 0])))
        d_theta = np.max(np.abs(result.theta_hat[:k] - nominal.theta_hat[:k]), axis=1)
        d_q = np.max(np.abs(result.q[:k] - nominal.q[:k]), axis=1)
        theta_from = (f"{result.t[np.argmax(d_theta > 0)]:.3f} s" if np.any(d_theta > 0)
                      else "never")
        drift = ", ".join(f"{t:g} s {d_q[int(round(t / dt)) - 1]:.1e}" for t in CHECK_TIMES_S
                          if int(round(t / dt)) <= k)
        print(f"run {i}: {_numbers(m)}; {len(result.events)} events; θ̂ differs from "
              f"{theta_from}; first different event: "
              f"{_first_event_difference(result.events, nominal.events)}; "
              f"max |Δq| (rad): {drift}", flush=True)


if __name__ == "__main__":
    main()
