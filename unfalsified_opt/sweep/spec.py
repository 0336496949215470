"""What a sweep computes: axes over configuration keys, seeded random draws, and the tasks they
make (one whole scenario run each).

- An axis is a list of values, or ``"lo:hi:n"`` (``n`` points, linear spacing) or
  ``"lo:hi:n:log"`` (geometric spacing, lo and hi > 0). Several axes make a full grid.
- Draws: ``draws`` runs per grid point. Draw k takes its values of the declared distributions
  from ``SeedSequence(seed, spawn_key=(k, 0))`` and the scenario's own seed from
  ``SeedSequence(seed, spawn_key=(k, 1))``: children of one seed, so a draw's numbers depend on
  (seed, k) only, never on the number of draws, the workers or the order they finish in. Every
  grid point sees the same draws (common random numbers).
- Distributions (a scenario file's ``[sweep]`` table, or ``distributions=`` in Python), keyed by
  the configuration key they set::

      [sweep]
      "plant.mode_uncertainty" = { distribution = "uniform", low = -0.25, high = 0.25 }

  ``uniform(low, high)``, ``loguniform(low, high)``, ``normal(mean, std)``,
  ``integers(low, high)`` (both ends included), ``choice(values)``, and
  ``relative_normal(std)``: the configured value (a number or a list of numbers) times
  (1 + std·z), z ~ N(0, I).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass

import numpy as np

from ..config import check_known, coerce_value, config_keys, get_value, set_value
from ..errors import InvalidInputError, UnknownOptionError

DISTRIBUTIONS = {
    "uniform": ("low", "high"),
    "loguniform": ("low", "high"),
    "normal": ("mean", "std"),
    "integers": ("low", "high"),
    "choice": ("values",),
    "relative_normal": ("std",),
}
"""distribution name → its parameters (all required, no others)."""

MAX_AXIS_POINTS = 1_000_000
"""Values one range may give: more is a typo, not a sweep."""

INT64 = 2**63 - 1


@dataclass(frozen=True)
class Axis:
    key: str
    values: tuple


@dataclass(frozen=True)
class Distribution:
    key: str
    kind: str
    parameters: dict

    def sample(self, rng: np.random.Generator, current):
        p = self.parameters
        if self.kind == "uniform":
            return float(rng.uniform(p["low"], p["high"]))
        if self.kind == "loguniform":
            return float(math.exp(rng.uniform(math.log(p["low"]), math.log(p["high"]))))
        if self.kind == "normal":
            return float(rng.normal(p["mean"], p["std"]))
        if self.kind == "integers":
            return int(rng.integers(p["low"], p["high"], endpoint=True))
        if self.kind == "choice":
            return p["values"][int(rng.integers(len(p["values"])))]
        # relative_normal
        if isinstance(current, list):
            z = rng.normal(size=len(current))
            return [float(c * (1.0 + p["std"] * zi)) for c, zi in zip(current, z, strict=True)]
        return float(current * (1.0 + p["std"] * rng.normal()))


@dataclass(frozen=True)
class Task:
    """One scenario run: the grid point (index, variant and axis values), the draw (None without
    draws), the sampled values, the run's seed and the configuration it runs."""

    task_id: str
    point: int
    values: dict
    draw: int | None
    drawn: dict
    seed: int | None
    config: dict
    variant: str | None = None


# ---------------------------------------------------------------------- parsing
def parse_axis(key: str, spec, config: dict) -> Axis:
    """An axis over ``key``: a list (or tuple) of values, a comma-separated text, a TOML list,
    or ``lo:hi:n[:log]``; each value coerced to the key's type (InvalidInputError naming the key
    and what is wrong)."""
    check_known(key, config_keys(config), "key")
    current = get_value(config, key)
    if isinstance(spec, str):
        values = _parse_text(key, spec.strip(), current)
    elif isinstance(spec, list | tuple | np.ndarray):
        values = list(spec.tolist() if isinstance(spec, np.ndarray) else spec)
        values = [v.item() if isinstance(v, np.generic) else v for v in values]
    else:
        raise InvalidInputError(f"--vary {key}: expected a list of values or 'lo:hi:n', got "
                                f"{spec!r}")
    if not values:
        raise InvalidInputError(f"--vary {key}: no values")
    coerced = []
    for v in values:
        if isinstance(v, float) and not math.isfinite(v):
            raise InvalidInputError(f"--vary {key}: {v} is not a finite value")
        coerced.append(coerce_value(key, v, current, source="--vary"))
    if len({json.dumps(v, sort_keys=True) for v in coerced}) != len(coerced):
        raise InvalidInputError(f"--vary {key}: a value appears twice in {coerced}")
    return Axis(key, tuple(coerced))


def _parse_text(key: str, text: str, current) -> list:
    if ":" in text and not text.startswith("["):
        return _parse_range(key, text, current)
    source = text if text.startswith("[") else f"[{text}]"
    try:
        values = tomllib.loads(f"v = {source}")["v"]
    except tomllib.TOMLDecodeError:
        if isinstance(current, str):  # bare words: --vary unfalsified.selection=a,b
            return [w.strip() for w in text.strip("[]").split(",") if w.strip()]
        raise InvalidInputError(
            f"--vary {key}={text}: expected values like 1,2,3 or [1, 2, 3], or a range "
            "lo:hi:n (lo:hi:n:log for geometric spacing)") from None
    return values


def _parse_range(key: str, text: str, current) -> list:
    parts = text.split(":")
    what = f"--vary {key}={text}"
    if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3] not in ("lin", "log")):
        raise InvalidInputError(f"{what}: a range is lo:hi:n or lo:hi:n:log")
    try:
        lo, hi = float(parts[0]), float(parts[1])
        n = int(parts[2])
    except ValueError:
        raise InvalidInputError(f"{what}: lo and hi must be numbers and n an integer") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise InvalidInputError(f"{what}: lo and hi must be finite")
    if n < 1 or str(n) != parts[2].strip():
        raise InvalidInputError(f"{what}: n must be a positive integer")
    if n > MAX_AXIS_POINTS:
        raise InvalidInputError(f"{what}: n = {n} is more than {MAX_AXIS_POINTS:,} values")
    if n > 1 and lo == hi:
        raise InvalidInputError(f"{what}: lo = hi gives the same value {n} times")
    if isinstance(current, bool) or not isinstance(current, int | float):
        raise InvalidInputError(f"{what}: {key} is not a number ({current!r}); give a list")
    log = len(parts) == 4 and parts[3] == "log"
    if log and not (lo > 0 and hi > 0):
        raise InvalidInputError(f"{what}: a log range needs lo > 0 and hi > 0")
    if isinstance(current, int):
        return _integer_range(what, key, lo, hi, n, log)
    values = np.geomspace(lo, hi, n) if log else np.linspace(lo, hi, n)
    if n > 1:
        values[0], values[-1] = lo, hi  # the ends exactly as written
    return [float(v) for v in values]


def _integer_range(what: str, key: str, lo: float, hi: float, n: int, log: bool) -> list[int]:
    """An integer key's range, exactly: integer ends and, linear, a step that divides their
    difference (no rounding of 500000000.5); geometric ranges must land on integers too."""
    from fractions import Fraction

    if not (lo.is_integer() and hi.is_integer()) or max(abs(lo), abs(hi)) > INT64:
        raise InvalidInputError(f"{what}: {key} is an integer; lo and hi must be integers")
    a, b = int(lo), int(hi)
    if log:
        values = np.geomspace(lo, hi, n)
        rounded = [round(v) for v in values]
        if any(abs(v - r) > 1e-9 * max(1.0, abs(r)) for v, r in zip(values, rounded,
                                                                      strict=True)):
            raise InvalidInputError(f"{what}: {key} is an integer, and this range gives "
                                    f"{', '.join(f'{v:g}' for v in values)}")
        return [a, *rounded[1:-1], b] if n > 1 else [a]
    if n == 1:
        return [a]
    step = Fraction(b - a, n - 1)
    if step.denominator != 1:
        raise InvalidInputError(f"{what}: {key} is an integer, and a step of {float(step):g} "
                                "gives fractions")
    return [a + i * int(step) for i in range(n)]


def parse_distribution(key: str, spec, config: dict) -> Distribution:
    """One entry of a ``[sweep]`` table (InvalidInputError naming the key and the problem)."""
    where = f"[sweep] {key}"
    if key not in config_keys(config) and isinstance(spec, dict) and "distribution" not in spec:
        raise InvalidInputError(
            f"{where}: not a configuration key; a dotted key must be quoted in TOML "
            f'("section.key" = {{ distribution = ... }}), or it is read as nested tables')
    check_known(key, config_keys(config), "key in [sweep]")
    if not isinstance(spec, dict) or "distribution" not in spec:
        raise InvalidInputError(
            f"{where}: expected {{ distribution = NAME, ... }} with NAME one of "
            f"{', '.join(DISTRIBUTIONS)}")
    kind = spec["distribution"]
    if kind not in DISTRIBUTIONS:
        raise InvalidInputError(f"{where}: unknown distribution {kind!r}; known: "
                                f"{', '.join(DISTRIBUTIONS)}")
    given = {k: v for k, v in spec.items() if k != "distribution"}
    need = DISTRIBUTIONS[kind]
    if set(given) != set(need):
        raise InvalidInputError(f"{where}: {kind} takes {', '.join(need)}; got "
                                f"{', '.join(sorted(given)) or 'nothing'}")
    current = get_value(config, key)
    if kind == "choice":
        values = given["values"]
        if not isinstance(values, list) or not values:
            raise InvalidInputError(f"{where}: values must be a non-empty list")
        given = {"values": [coerce_value(key, v, current, source=where) for v in values]}
    else:
        for name in need:
            v = given[name]
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise InvalidInputError(f"{where}: {name} = {v!r} is not a finite number")
        _check_parameters(where, kind, given, current)
        # one spelling per value, so that low = 0 and low = 0.0 are the same sweep
        given = {k: int(v) if kind == "integers" else float(v) for k, v in given.items()}
    return Distribution(key, kind, given)


def _check_parameters(where: str, kind: str, p: dict, current) -> None:
    if kind in ("uniform", "loguniform", "integers") and not p["low"] <= p["high"]:
        raise InvalidInputError(f"{where}: low = {p['low']} > high = {p['high']}")
    if kind == "uniform" and not math.isfinite(float(p["high"]) - float(p["low"])):
        raise InvalidInputError(f"{where}: high − low overflows a float")
    if kind == "loguniform" and not p["low"] > 0:
        raise InvalidInputError(f"{where}: loguniform needs low > 0")
    if kind in ("normal", "relative_normal") and not p["std"] >= 0:
        raise InvalidInputError(f"{where}: std must be ≥ 0")
    if kind == "integers":
        if not (isinstance(current, int) and not isinstance(current, bool)):
            raise InvalidInputError(f"{where}: integers draws an integer, but the key holds "
                                    f"{current!r}")
        if not (float(p["low"]).is_integer() and float(p["high"]).is_integer()):
            raise InvalidInputError(f"{where}: integers needs integer low and high")
        if max(abs(p["low"]), abs(p["high"])) >= INT64:
            raise InvalidInputError(f"{where}: integers needs low and high within ±2⁶³")
    elif kind == "relative_normal":
        ok = isinstance(current, float) or (isinstance(current, list) and current and all(
            isinstance(c, float) for c in current))
        if not ok:
            raise InvalidInputError(f"{where}: relative_normal scales a real number or a list "
                                    f"of real numbers, not {current!r}")
    elif not isinstance(current, float):
        raise InvalidInputError(f"{where}: {kind} draws a real number, but the key holds "
                                f"{current!r}")


# ---------------------------------------------------------------------- tasks
def draw_seeds(seed: int, draw: int) -> tuple[np.random.SeedSequence, int]:
    """Draw ``draw``'s generator for the distributions and the integer seed of its run."""
    values = np.random.SeedSequence(seed, spawn_key=(draw, 0))
    run_seed = int(np.random.SeedSequence(seed, spawn_key=(draw, 1)).generate_state(1)[0])
    return values, run_seed


def parse_variants(variants: dict | None, config: dict) -> dict[str, dict]:
    """Named variants of the configuration (label → ``section.key=value`` texts, as ``--set``
    takes them): an axis whose values are whole sets of overrides (an ablation's rows). Each is
    checked here; returns label → the configuration it makes."""
    from ..config import apply_overrides

    out = {}
    for label, overrides in (variants or {}).items():
        if not isinstance(label, str) or not label:
            raise InvalidInputError(f"variant {label!r}: a label must be a non-empty text")
        if isinstance(overrides, str) or not all(isinstance(o, str) for o in overrides):
            raise InvalidInputError(f"variant {label!r}: expected a list of key=value texts")
        try:
            out[label] = apply_overrides(config, list(overrides))
        except (InvalidInputError, UnknownOptionError) as exc:
            raise type(exc)(f"variant {label!r}: {exc}") from exc
    return out


def make_tasks(config: dict, axes: list[Axis], distributions: list[Distribution],
               draws: int, seed: int, variants: dict[str, dict] | None = None) -> list[Task]:
    """Every task of the sweep, grid point by grid point (variants outermost, then the axes in
    order, the last fastest), draws within a point."""
    grid = list(itertools.product(*(a.values for a in axes))) if axes else [()]
    bases = list((variants or {None: config}).items())
    tasks = []
    for p, (variant, point) in enumerate(itertools.product(bases, grid)):
        label, base = variant
        values = {a.key: v for a, v in zip(axes, point, strict=True)}
        base = copy.deepcopy(base)
        for key, v in values.items():
            set_value(base, key, copy.deepcopy(v))
        if draws == 0:
            tasks.append(Task(f"p{p:05d}", p, values, None, {}, seed, base, label))
            continue
        for k in range(draws):
            ss, run_seed = draw_seeds(seed, k)
            rng = np.random.default_rng(ss)
            cfg = copy.deepcopy(base)
            drawn = {}
            for d in distributions:
                drawn[d.key] = d.sample(rng, get_value(cfg, d.key))
                set_value(cfg, d.key, drawn[d.key])
            tasks.append(Task(f"p{p:05d}-d{k:06d}", p, values, k, drawn, run_seed, cfg, label))
    return tasks


def identity(scenario: str, config: dict, axes: list[Axis], distributions: list[Distribution],
             seed: int, solver: str | None, variants: dict | None = None) -> str:
    """A digest of everything that decides a task's result except the number of draws (a sweep
    re-run with more draws extends the same records)."""
    document = {"scenario": scenario, "config": config, "seed": seed, "solver": solver,
                # in order: task ids number the variants as given
                "variants": [[label, list(o)] for label, o in (variants or {}).items()],
                "axes": [[a.key, list(a.values)] for a in axes],
                "distributions": [[d.key, d.kind, d.parameters] for d in distributions]}
    text = json.dumps(document, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
