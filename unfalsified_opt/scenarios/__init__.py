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
