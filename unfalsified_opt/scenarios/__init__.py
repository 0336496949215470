"""Scenario runners: configuration (scenarios/*.toml) plus a plant model, driving the loop."""

from __future__ import annotations

import importlib

RUNNERS = {"robot-arm": "unfalsified_opt.scenarios.robot_arm",
           "spacecraft": "unfalsified_opt.scenarios.spacecraft"}
"""scenario id (the TOML's ``scenario`` key) -> module with ``run(config, out_dir, ...)``."""


def runner(scenario_id: str):
    from ..errors import InvalidInputError

    if scenario_id not in RUNNERS:
        raise InvalidInputError(f"no runner for scenario {scenario_id!r}; "
                                f"implemented: {', '.join(sorted(RUNNERS))}")
    return importlib.import_module(RUNNERS[scenario_id]).run


def check_config(scenario_id: str, config: dict) -> None:
    """The scenario's own checks of every value (InvalidInputError naming the key), so that a
    zero step or a vector of the wrong length is refused before any output is written."""
    runner(scenario_id)  # an unknown scenario id is refused first
    importlib.import_module(RUNNERS[scenario_id]).check_config(config)
