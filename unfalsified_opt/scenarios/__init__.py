"""Scenarios: one registry of every system the CLI can run, each behind the protocol of
``scenarios/base.py`` (configuration in scenarios/<name>.toml, plant models in the package)."""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from ..errors import InvalidInputError
from .base import Scenario, run_scenario


@dataclass(frozen=True)
class Entry:
    """What ``unfalsified-opt list`` shows without importing the scenario's module."""

    module: str
    section: str
    description: str


REGISTRY: dict[str, Entry] = {
    "benchmark-mismatch": Entry(
        "unfalsified_opt.scenarios.benchmark_mismatch", "§3.1",
        "P = (s−1)/(s(s+1)), C₁..C₃: cost 3.1 latches onto a destabilising C; cost 3.3 keeps C₁"),
    "narendra": Entry(
        "unfalsified_opt.scenarios.narendra", "§3.2",
        "G = 0.5/(s²+0.05s+1), MRAC K₁, K₂ (eq. 3.8): costs 3.9/3.10 prefer K₂; cost 3.11 K₁"),
    "robot-arm": Entry(
        "unfalsified_opt.scenarios.robot_arm", "§3.4.5",
        "two-link arm, computed torque, θ ∈ ℝ⁴ from polytope slabs (Chebyshev LP) vs Slotine–Li"),
    "spacecraft": Entry(
        "unfalsified_opt.scenarios.spacecraft", "§3.4.2",
        "antenna-mapping attitude PD, θ ∈ ℝ² from quadratic L2 constraints, with Monte Carlo"),
    "dehghani-filters": Entry(
        "unfalsified_opt.scenarios.dehghani_filters", "§3.3.3",
        "P = 1/(s−1), C ∈ {2, 0.5}: unfiltered cost 3.3 vs filtered 3.39 (banks 3.49, 3.50)"),
    "pid-tuning": Entry(
        "unfalsified_opt.scenarios.pid_tuning", "§3.4.1",
        "30 PIDs with cost 3.53 (with and without reset) vs the continuum PID set (deepest point)"),
    "time-varying": Entry(
        "unfalsified_opt.scenarios.time_varying", "§2.6",
        "P = ±1/(s−1) flipping: monotone 3.3 vs forgetting 2.11 + hierarchical hysteresis"),
    "bumpless": Entry(
        "unfalsified_opt.scenarios.bumpless", "§3.3.2",
        "G = (s²+s+10)/(s³+s²+98s−100), PIDs K₂→K₁ at 2 s: no transfer, common C/D, slow–fast"),
    "missile": Entry(
        "unfalsified_opt.scenarios.missile", "§3.4.3",
        "Mach-3 pitch autopilot (nonlinear), 3,125 candidates of Fig. 3.48, bound specification"),
    "pid-bank-rbf": Entry(
        "unfalsified_opt.scenarios.pid_bank_rbf", "§3.3.1",
        "Gₚ = a/(s²+bs+c), 150/18-PID banks: cost 3.3 vs Γ_spec 3.24; RBF-tuned active PID"),
    "tcp-aqm": Entry(
        "unfalsified_opt.scenarios.tcp_aqm", "§3.4.4",
        "delayed TCP fluid model: RED, adaptive RED, PI vs switching PIDs (costs 3.83/3.82/3.87)"),
}
"""scenario id (the TOML's ``scenario`` key) → where it lives and what it is."""


def scenario(scenario_id: str) -> Scenario:
    """The ``SCENARIO`` of a registered scenario, or InvalidInputError naming those there are."""
    if scenario_id not in REGISTRY:
        raise InvalidInputError(f"no runner for scenario {scenario_id!r}; "
                                f"implemented: {', '.join(sorted(REGISTRY))}")
    return importlib.import_module(REGISTRY[scenario_id].module).SCENARIO


def check_config(scenario_id: str, config: dict) -> None:
    """The scenario's own checks of every value (InvalidInputError naming the key), so that a
    zero step or a vector of the wrong length is refused before any output is written."""
    scenario(scenario_id).check_config(config)


def run(config: dict, out_dir, *, solver: str | None = None, seed: int | None = None,
        plot: bool = True, quiet: bool = False, placement=None) -> dict:
    """Run the scenario named by ``config["scenario"]``, write its outputs (SPEC §4.3) into
    ``out_dir`` and return the summary. ``placement`` (a ``cluster.Placement``): where its
    independent parts run, this process by default."""
    name = config["scenario"]
    return run_scenario(name, scenario(name), config, out_dir, solver=solver, seed=seed,
                        plot=plot, quiet=quiet, placement=placement)


__all__ = ["REGISTRY", "Entry", "Scenario", "check_config", "run", "scenario"]
