"""Scenario configuration: TOML files with every number of a scenario, and ``--set`` overrides."""

from __future__ import annotations

import copy
import difflib
import importlib.resources
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from .errors import InvalidInputError, UnknownOptionError


def scenario_names() -> list[str]:
    files = importlib.resources.files("unfalsified_opt.scenario_configs")
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def load_config(name_or_path: str) -> dict:
    """A scenario by name (``robot-arm``) or a path to a TOML file."""
    path = Path(name_or_path)
    if path.suffix == ".toml":
        if not path.is_file():
            raise InvalidInputError(f"no such scenario file: {path}")
        text = path.read_text(encoding="utf-8")
    else:
        resource = importlib.resources.files("unfalsified_opt.scenario_configs") / (
            f"{name_or_path}.toml")
        if not resource.is_file():
            raise InvalidInputError(
                f"unknown scenario {name_or_path!r}; available: {', '.join(scenario_names())}")
        text = resource.read_text(encoding="utf-8")
    try:
        config = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError(f"{name_or_path}: invalid TOML: {exc}") from exc
    if "scenario" not in config:
        raise InvalidInputError(f"{name_or_path}: missing the top-level 'scenario' key")
    if path.suffix == ".toml" and config["scenario"] in scenario_names():
        _check_against_packaged(config, path)
    return config


def _check_against_packaged(config: dict, path: Path) -> None:
    """A scenario file of a packaged scenario has exactly the packaged file's keys: a missing
    key would fail deep inside the run, and a misspelt one would be silently ignored."""
    packaged = load_config(config["scenario"])
    have, want = (set(_keys(without_sweep(c))) for c in (config, packaged))
    unknown = sorted(have - want)
    if unknown:
        close = difflib.get_close_matches(unknown[0], sorted(want), n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise UnknownOptionError(f"{path}: unknown option {unknown[0]!r}{hint}")
    missing = sorted(want - have)
    if missing:
        raise InvalidInputError(
            f"{path}: missing {', '.join(missing)} (a {config['scenario']!r} file needs every "
            f"key of the packaged scenarios/{config['scenario']}.toml)")


SWEEP_TABLE = "sweep"
"""The optional table of a scenario file that declares the distributions of a sweep's random
draws (``unfalsified_opt.sweep``); it is not part of the scenario's configuration."""


def without_sweep(config: dict) -> dict:
    """``config`` without its ``[sweep]`` table (a shallow copy)."""
    return {k: v for k, v in config.items() if k != SWEEP_TABLE}


def _keys(config: dict, prefix: str = "") -> list[str]:
    out = []
    for key, value in config.items():
        full = f"{prefix}{key}"
        out.extend(_keys(value, full + ".") if isinstance(value, dict) else [full])
    return out


def _coerce(key: str, text: str, current):
    """Parse ``text`` as a TOML value and check it has the type of the current value."""
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text  # a bare word is a string (e.g. --set unfalsified.prior=inertia)
    return coerce_value(key, value, current, shown=repr(text), source="--set")


def coerce_value(key: str, value, current, *, shown: str | None = None, source: str = "--set"):
    """``value`` in the type of the current value of ``key`` (an int where a float is is a
    float; a list of ints where a list of floats is, floats), or InvalidInputError naming
    ``source`` and the key."""
    shown = repr(value) if shown is None else shown
    if isinstance(current, bool) != isinstance(value, bool):
        raise InvalidInputError(f"{source} {key}: expected a boolean, got {shown}")
    if isinstance(current, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if isinstance(current, list) and isinstance(value, list):
        if current and all(isinstance(c, float) for c in current):
            value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                     for v in value]
        return value
    if type(value) is not type(current):
        raise InvalidInputError(
            f"{source} {key}: expected {type(current).__name__} like {current!r}, got {shown}")
    return value


def config_keys(config: dict) -> list[str]:
    """Every leaf key of ``config`` as ``section.key``."""
    return _keys(config)


def check_known(key: str, known: list[str], source: str = "option") -> None:
    """UnknownOptionError for a key that ``config`` does not have, with the closest names."""
    if key not in known:
        close = difflib.get_close_matches(key, known, n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise UnknownOptionError(f"unknown {source} {key!r}{hint}")


def get_value(config: dict, key: str):
    node = config
    for part in key.split("."):
        node = node[part]
    return node


def set_value(config: dict, key: str, value) -> None:
    """Set the (known, already coerced) leaf ``key`` of ``config`` in place."""
    *sections, leaf = key.split(".")
    node = config
    for section in sections:
        node = node[section]
    node[leaf] = value


def apply_overrides(config: dict, overrides: list[str]) -> dict:
    """A copy of ``config`` with each ``section.key=value`` applied; unknown keys are errors."""
    config = copy.deepcopy(config)
    known = _keys(config)
    for item in overrides:
        if "=" not in item:
            raise InvalidInputError(f"--set expects key=value, got {item!r}")
        key, text = item.split("=", 1)
        key = key.strip()
        check_known(key, known)
        set_value(config, key, _coerce(key, text.strip(), get_value(config, key)))
    return config


# ---------------------------------------------------------------------- value checks
@dataclass(frozen=True)
class Number:
    """A real number (a boolean is not one) within bounds; NaN never, ±inf only if allowed."""

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False
    allow_inf: bool = False
    integer: bool = False

    def accepts(self, value) -> bool:
        if isinstance(value, bool) or not isinstance(value, int | float):
            return False
        if self.integer and not isinstance(value, int):
            return False
        if math.isnan(value) or (math.isinf(value) and not self.allow_inf):
            return False
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def describe(self) -> str:
        bounds = []
        if self.low > -math.inf:
            bounds.append(f"{'>' if self.low_open else '≥'} {self.low:g}")
        if self.high < math.inf:
            bounds.append(f"{'<' if self.high_open else '≤'} {self.high:g}")
        kind = "an integer" if self.integer else (
            "a number" if self.allow_inf else "a finite number")
        text = " ".join([kind, " and ".join(bounds)]).strip()
        return text + (" (inf allowed)" if self.allow_inf else "")


@dataclass(frozen=True)
class Vector:
    """A list of ``length`` numbers (any length ≥ ``min_length`` when ``length`` is None)."""

    element: Number = Number()
    length: int | None = None
    min_length: int = 1

    def accepts(self, value) -> bool:
        if not isinstance(value, list):
            return False
        wrong_size = (len(value) != self.length if self.length is not None
                      else len(value) < self.min_length)
        if wrong_size:
            return False
        return all(self.element.accepts(v) for v in value)

    def describe(self) -> str:
        size = (f"{self.length}" if self.length is not None
                else f"at least {self.min_length}")
        return f"a list of {size} values, each {self.element.describe()}"


@dataclass(frozen=True)
class Choice:
    options: tuple

    def accepts(self, value) -> bool:
        return isinstance(value, str) and value in self.options

    def describe(self) -> str:
        return "one of " + ", ".join(repr(o) for o in self.options)


@dataclass(frozen=True)
class Subset:
    """A non-empty list of distinct names taken from ``options``."""

    options: tuple

    def accepts(self, value) -> bool:
        return (isinstance(value, list) and len(value) > 0 and len(set(map(str, value)))
                == len(value) and all(isinstance(v, str) and v in self.options for v in value))

    def describe(self) -> str:
        return "a non-empty list of distinct names from " + ", ".join(
            repr(o) for o in self.options)


POSITIVE = Number(low=0.0, low_open=True)
NON_NEGATIVE = Number(low=0.0)
FINITE = Number()
COUNT = Number(low=1, integer=True)


MAX_STEPS = 10**7
"""Integration steps a scenario run may take (samples × substeps): 5 s of the robot arm is
5,000; a step of 1e-300 s would otherwise fail deep inside NumPy or run for ever."""


def check_steps(duration: float, dt: float, substeps: int = 1) -> None:
    """Refuse a run of more than MAX_STEPS integration steps, naming the keys to change."""
    steps = duration / dt * substeps
    if not steps <= MAX_STEPS:
        raise InvalidInputError(
            f"simulation.duration / simulation.dt{' × rk4_substeps' if substeps > 1 else ''} = "
            f"{steps:.3g} integration steps exceeds {MAX_STEPS:,}: choose a larger dt or a "
            "shorter duration")


def check_values(config: dict, schema: dict) -> None:
    """Raise InvalidInputError naming the first key of ``schema`` (dotted, ``section.key``)
    whose value in ``config`` is missing or outside its check: a zero step, a NaN duration or
    a vector of the wrong length must be refused here, not fail inside the simulation."""
    for key, check in schema.items():
        node = config
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                raise InvalidInputError(f"the configuration has no {key}")
            node = node[part]
        if not check.accepts(node):
            raise InvalidInputError(f"{key} = {_show(node)}: expected {check.describe()}")


def _show(value) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, list):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    return repr(value)
