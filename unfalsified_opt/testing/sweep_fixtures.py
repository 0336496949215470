"""A toy scenario for testing sweeps on real Dask workers (which import it from the package).

``TOY`` follows the scenario protocol: ``toy.x`` is squared plus seeded noise; ``toy.delay``
seconds of sleep make a task long enough to kill its worker; ``toy.fail_at`` lists values of x
whose run raises (a draw that crashes); ``toy.calls`` names a file that gets one
line per started run: x, seed and the pid of the process running it (counting runs
across worker processes). Nothing here is used by the
library itself.
"""

from __future__ import annotations

import os
import time

import numpy as np

from ..errors import InvalidInputError
from ..outputs import EventTable
from ..scenarios.base import RunContext, Scenario, ScenarioResult


def toy_config(**toy) -> dict:
    """The toy's configuration with ``toy`` entries replaced."""
    base = {"x": 1.0, "noise": 0.0, "delay": 0.0, "fail_at": [], "calls": ""}
    unknown = set(toy) - set(base)
    if unknown:
        raise InvalidInputError(f"toy has no {', '.join(sorted(unknown))}")
    base.update(toy)
    return {"scenario": "toy", "toy": base}


def _check(config: dict) -> None:
    toy = config.get("toy")
    if not isinstance(toy, dict) or not isinstance(toy.get("x"), int | float):
        raise InvalidInputError("toy.x must be a number")
    if toy["delay"] < 0:
        raise InvalidInputError("toy.delay must be ≥ 0")


def _simulate(config: dict, context: RunContext) -> ScenarioResult:
    toy = config["toy"]
    if toy["calls"]:
        fd = os.open(toy["calls"], os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, f"{toy['x']!r} {context.seed} {os.getpid()}\n".encode())
        finally:
            os.close(fd)
    if toy["delay"]:
        time.sleep(toy["delay"])
    if toy["x"] in toy["fail_at"]:
        raise RuntimeError(f"toy failure at x = {toy['x']!r}")
    rng = np.random.default_rng(context.seed)
    value = float(toy["x"]) ** 2 + float(toy["noise"]) * float(rng.normal())
    return ScenarioResult(
        summary={"toy": {"value": value, "positive": value > 0, "label": f"x={toy['x']}"}},
        trajectories={"t": np.zeros(1)}, trajectory_keys=["t"],
        events=EventTable(("t",)), report=f"value {value}")


TOY = Scenario(check_config=_check, simulate=_simulate)
