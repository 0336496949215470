"""``unfalsified-opt bench``: the event problems solved by every backend and strategy, timed and
cross-checked (SPEC §1.3, §5; issue 4).

Problem families
- ``synthetic``: sets from :func:`unfalsified_opt.testing.streams.slab_set` (n ∈ {2, 4, 8, 16},
  rows ∈ {100, 1,000, 5,000, 20,000}); each event is the previous centre moved by 0.01·N(0, I),
  with the previous working set as the hint (what the loop does).
- ``robot-arm/<actuator>``: event problems captured from real ``robot-arm`` runs by a recording
  selection rule (:class:`RecordingRule`), saved as ``event_NNNN.npz`` (``HalfspaceSet.save``, an
  exact round trip, no pickle) plus ``event_NNNN.json`` (``previous`` θ, ``hint`` rows, rule,
  rows, level).
- ``spacecraft/azimuth``: quadratic event problems (``QuadraticSet.save``) captured the same way
  from the spacecraft scenario's own run (its safe-mode initial controller is falsified at
  about 100 s), timed for the quadratic selection strategies (deepest point with and without
  the hint, projection with the scenario's margin).

Strategies (the figure of merit is the Chebyshev radius δ*, without tie-break so that every
strategy solves the same problem; ``default`` is the loop's own path, tie-break on, whose radius
is (1 − 1e-3)δ* or more by design and is left out of the agreement figure):
``naive_cvxpy`` (rebuild the LP in cvxpy + Clarabel at every event), ``cvxpy_dpp`` (compiled
once with cvxpy Parameters, then re-solved; the compile time is reported on its own),
``full`` (one backend on all rows), ``working_set`` (constraint generation, cold rounds),
``warm`` (the same with warm-started rounds: HiGHS adds rows to its model), ``default``.

Metrics per cell: median and p95 time, success rate, shifted geometric mean (shift 1 ms), and
the largest relative deviation of the cell's radius from the median radius of all strategies on
the same problem, over the answers reported ``optimal`` (a certified ``optimal_inaccurate``
point counts as a success and is counted in ``inaccurate_rate``, not in the agreement).
Outputs: ``results.csv``, ``results.json``, ``report.md``, ``time_vs_rows.png``, and the
captured events under ``events/``.
"""

from __future__ import annotations

import contextlib
import csv
import importlib.metadata
import json
import math
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .sets.halfspace import HalfspaceSet
from .solution import Status
from .testing.streams import slab_set

SGM_SHIFT = 1e-3
"""Shift (s) of the shifted geometric mean: times well below 1 ms count as about equal."""

COLUMNS = ["family", "n", "rows", "strategy", "backend", "problems", "samples", "median_s",
           "p95_s", "sgm_s", "success_rate", "inaccurate_rate", "max_rel_deviation", "compile_s"]


@dataclass(frozen=True)
class Sweep:
    dims: tuple[int, ...] = (2, 4, 8, 16)
    rows: tuple[int, ...] = (100, 1_000, 5_000, 20_000)
    problems: int = 10
    dpp_max_rows: int = 20_000
    full_max_rows: int = 20_000
    arm_duration: float = 5.0
    arm_bandwidths: tuple[float, ...] = (math.inf, 20.0, 5.0)
    arm_max_events: int = 20
    headline_repeats: int = 60
    spacecraft_duration: float = 700.0
    spacecraft_max_events: int = 12
    spacecraft_repeats: int = 2
    per_sample_samples: int = 20_000


DEFAULT_SWEEP = Sweep()
QUICK_SWEEP = Sweep(dims=(2, 4), rows=(100, 1_000), problems=3, dpp_max_rows=1_000,
                    arm_duration=0.3, arm_bandwidths=(math.inf,), arm_max_events=3,
                    headline_repeats=6, spacecraft_duration=150.0, spacecraft_max_events=2,
                    spacecraft_repeats=1, per_sample_samples=5_000)

"""θ̂(0) of the captured spacecraft run: an undamped high-gain PD that the data falsify within
seconds. With the scenario's own nominal controller the data falsify nothing (docs/spacecraft.md),
so there would be no event problems to measure."""


# ------------------------------------------------------------------ shared measurement pieces
def median_time(fn, repetitions: int) -> float:
    """Median wall time of ``fn()`` over ``repetitions`` calls."""
    return float(np.median(sample_times(fn, repetitions)))


def sample_times(fn, repetitions: int) -> list[float]:
    times = []
    for _ in range(repetitions):
        started = time.perf_counter()
        fn()
        times.append(time.perf_counter() - started)
    return times


def naive_cvxpy_chebyshev(G, h, lower, upper):
    """What a user writes first: rebuild the whole Chebyshev LP in cvxpy and call Clarabel."""
    import cvxpy as cp

    theta, delta = cp.Variable(G.shape[1]), cp.Variable()
    norms = np.linalg.norm(G, axis=1)
    problem = cp.Problem(cp.Maximize(delta), [G @ theta + delta * norms <= h,
                                              theta <= upper - delta, theta >= lower + delta])
    problem.solve(solver="CLARABEL")
    if problem.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        return -math.inf  # rows with g = 0 and a negative right-hand side: empty at any δ
    return float("nan") if delta.value is None else float(delta.value)


def numpy_floor(raw_G, raw_h, theta) -> float:
    """The floor: form every normalised row from the raw data and check θ against it, once."""
    norms = np.sqrt(np.einsum("ij,ij->i", raw_G, raw_G))
    return float(np.max((raw_G / norms[:, None]) @ theta - raw_h / norms))


class PerSampleFloor:
    """The per-sample floor of issue 15: NumPy on preallocated arrays, one sample's k slabs
    normalised into 2k rows (ĝ, ĥ), appended, and θ checked against those rows. Nothing else:
    no validation, no time stamps, tags, widths or norms kept, no growth."""

    def __init__(self, n: int, capacity: int, order: str = "F"):
        # column-major like the engine's storage: the all-row check reads columns contiguously
        self.G = np.empty((capacity, n), order=order)
        self.h = np.empty(capacity)
        self.m = 0

    def step(self, A, b, width, theta) -> float:
        norms = np.sqrt(np.einsum("ij,ij->i", A, A))
        G, c, w = A / norms[:, None], b / norms, width / norms
        start, stop = self.m, self.m + 2 * A.shape[0]
        self.G[start:stop:2] = G
        np.negative(G, out=self.G[start + 1:stop:2])
        np.add(c, w, out=self.h[start:stop:2])
        np.subtract(w, c, out=self.h[start + 1:stop:2])
        self.m = stop
        return float(np.max(self.G[start:stop] @ theta - self.h[start:stop]))

    def check_all(self, theta) -> float:
        """θ against every stored row (the floor of the all-row check)."""
        return float(np.max(self.G[: self.m] @ theta - self.h[: self.m]))


def slab_stream(rng: np.random.Generator, samples: int, n: int = 4, k: int = 2):
    """Robot-arm-shaped samples (k slabs of n regressors each, float64 arrays as the loop passes
    them) that a fixed θ satisfies, so that no sample starts a selection: what is timed is the
    append and the check, not an event. Returns (θ, [(A, b, width), ...])."""
    theta = rng.normal(size=n)
    width = np.array([2.0, 4.0][:k] + [3.0] * max(0, k - 2))
    stream = []
    for _ in range(samples):
        A = rng.normal(size=(k, n)) * 10.0
        stream.append((A, A @ theta + rng.uniform(-0.5, 0.5, size=k) * width, width.copy()))
    return theta, stream


def per_sample_figures(samples: int = 20_000, seed: int = 2026, check_rows: int = 20_000) -> dict:
    """Per-sample append + check (issue 15, item 1), timed call by call, interleaved, against
    the floor: the supervisor's ``observe_slabs`` (the lean path), the set's
    ``add_slabs_lean`` + ``worst_violation`` of the new rows, and the validating ``add_slabs``
    + the same check. Also θ checked against ``check_rows`` stored rows, against the floor's
    all-row check. Medians in seconds and their ratios to the floor."""
    from .loop import Supervisor, SupervisorConfig

    rng = np.random.default_rng(seed)
    theta, stream = slab_stream(rng, samples)
    n, per_sample = theta.shape[0], 2 * stream[0][0].shape[0]
    half = 1e3 * np.ones(n)
    capacity = samples * per_sample
    floor = PerSampleFloor(n, capacity)
    lean = HalfspaceSet.box(-half, half, capacity=capacity)
    validating = HalfspaceSet.box(-half, half, capacity=capacity)
    supervisor = Supervisor(HalfspaceSet.box(-half, half, capacity=capacity), theta,
                            SupervisorConfig())
    tags = np.arange(stream[0][0].shape[0])
    times: dict[str, list[float]] = {"floor": [], "observe_slabs": [], "lean": [],
                                     "validating": []}
    clock = time.perf_counter
    for i, (A, b, width) in enumerate(stream):
        t = i * 1e-3
        started = clock()
        floor.step(A, b, width, theta)
        times["floor"].append(clock() - started)
        started = clock()
        supervisor.observe_slabs(t, A, b, width, tag=tags)
        times["observe_slabs"].append(clock() - started)
        started = clock()
        lean.worst_violation(theta, lean.add_slabs_lean(A, b, width, t, tag=tags).start)
        times["lean"].append(clock() - started)
        started = clock()
        validating.worst_violation(theta, validating.add_slabs(A, b, width, t, tag=tags).start)
        times["validating"].append(clock() - started)
    if supervisor.events:
        raise RuntimeError("the per-sample stream falsified θ: it would time an event")
    medians = {name: float(np.median(values)) for name, values in times.items()}
    # the all-row check, on the first check_rows rows of the lean set and of the floor
    m = min(check_rows, lean.n_constraints)
    probe = HalfspaceSet.box(-half, half, capacity=m)
    rows = lean.rows()
    probe._load_rows(type(rows)(*(getattr(rows, f)[:m] for f in ("G", "c", "w", "norm", "t",
                                                                  "tag"))), 0, 1.0, None)
    floor.m = m
    check_floor, check_engine = [], []
    for _ in range(200):
        check_floor += sample_times(lambda: floor.check_all(theta), 1)
        check_engine += sample_times(lambda: probe.worst_violation(theta), 1)
    out = {"samples": samples, "rows_per_sample": per_sample,
           **{f"{name}_s": value for name, value in medians.items()},
           **{f"{name}_over_floor": medians[name] / medians["floor"]
              for name in ("observe_slabs", "lean", "validating")},
           **{f"{name}_p95_s": float(np.percentile(times[name], 95)) for name in times},
           "check_rows": m, "check_all_floor_s": float(np.median(check_floor)),
           "check_all_s": float(np.median(check_engine))}
    out["check_all_over_floor"] = out["check_all_s"] / out["check_all_floor_s"]
    return out


class DppChebyshev:
    """The Chebyshev LP compiled once with cvxpy Parameters (DPP) for a fixed row count."""

    def __init__(self, n: int, m: int):
        import cvxpy as cp

        self.G, self.h = cp.Parameter((m, n)), cp.Parameter(m)
        self.norms = cp.Parameter(m, nonneg=True)
        self.lower, self.upper = cp.Parameter(n), cp.Parameter(n)
        self.theta, self.delta = cp.Variable(n), cp.Variable()
        self.problem = cp.Problem(cp.Maximize(self.delta), [
            self.G @ self.theta + cp.multiply(self.delta, self.norms) <= self.h,
            self.theta <= self.upper - self.delta, self.theta >= self.lower + self.delta])
        started = time.perf_counter()
        self._set(np.zeros((m, n)), np.ones(m), np.zeros(n), np.ones(n))
        self.problem.solve(solver="CLARABEL")  # the first solve compiles
        self.compile_time = time.perf_counter() - started

    def _set(self, G, h, lower, upper):
        self.G.value, self.h.value = G, h
        self.norms.value = np.linalg.norm(G, axis=1)
        self.lower.value, self.upper.value = lower, upper

    def solve(self, G, h, lower, upper) -> float:
        self._set(G, h, lower, upper)
        self.problem.solve(solver="CLARABEL")
        return float(self.delta.value) if self.delta.value is not None else float("nan")


# ------------------------------------------------------------------ problems
@dataclass
class EventProblem:
    family: str
    S: HalfspaceSet
    previous: np.ndarray
    hint: np.ndarray | None
    raw_G: np.ndarray
    raw_h: np.ndarray

    @property
    def n(self) -> int:
        return self.S.n

    @property
    def rows(self) -> int:
        return self.S.n_constraints


def synthetic_problems(rng: np.random.Generator, n: int, n_rows: int, count: int):
    S, A, b, w, theta_true = slab_set(rng, n, n_rows // 2)
    cold = S.chebyshev_center(previous=theta_true + 0.05)
    raw_G, raw_h = np.vstack([A, -A]), np.concatenate([b + w, w - b])
    return [EventProblem("synthetic", S, cold.theta + 0.01 * rng.normal(size=n),
                         cold.working_set, raw_G, raw_h) for _ in range(count)]


class RecordingRule:
    """A selection rule that saves every event problem it is handed, then delegates.

    Each event becomes ``event_NNNN.npz`` (the set, ``HalfspaceSet.save``) and
    ``event_NNNN.json`` (``previous``, ``hint``, ``rule``, ``rows``, ``level``)."""

    def __init__(self, inner, folder: Path):
        self.inner, self.folder = inner, Path(folder)
        self.name, self.solver = inner.name, inner.solver
        self.count = 0
        self.folder.mkdir(parents=True, exist_ok=True)

    def select(self, S, previous, hint):
        stem = self.folder / f"event_{self.count:04d}"
        S.save(stem.with_suffix(".npz"))
        stem.with_suffix(".json").write_text(json.dumps({
            "previous": np.asarray(previous, dtype=float).tolist(),
            "hint": None if hint is None else np.asarray(hint).astype(int).tolist(),
            "rule": self.inner.name, "rows": S.n_constraints,
            "level": getattr(S, "level", 1.0)}))
        self.count += 1
        return self.inner.select(S, previous, hint)


def capture_robot_arm(folder: Path, sweep: Sweep) -> list[Path]:
    """Run the robot-arm scenario once per actuator bandwidth with a recording rule."""
    from .config import apply_overrides, load_config
    from .scenarios import robot_arm

    config = apply_overrides(load_config("robot-arm"),
                             [f"simulation.duration={sweep.arm_duration}"])
    folders = []
    for bandwidth in sweep.arm_bandwidths:
        label = "ideal" if math.isinf(bandwidth) else f"{bandwidth:g}Hz"
        target = Path(folder) / label
        robot_arm.simulate_case(config, robot_arm.ArmCase("unfalsified", bandwidth),
                                wrap_rule=lambda rule, target=target: RecordingRule(rule, target))
        _keep_evenly_spaced(target, sweep.arm_max_events)
        folders.append(target)
    return folders


def _keep_evenly_spaced(folder: Path, keep: int) -> None:
    """Keep ``keep`` events spread over the run (early events have few rows, late ones many)."""
    events = sorted(folder.glob("event_*.npz"))
    if len(events) <= keep:
        return
    chosen = set(np.linspace(0, len(events) - 1, keep).round().astype(int).tolist())
    for i, npz in enumerate(events):
        if i not in chosen:
            npz.unlink()
            npz.with_suffix(".json").unlink()


def _projection_margin() -> float:
    """The spacecraft scenario's ``selection_margin`` (scenarios/spacecraft.toml)."""
    from .config import load_config

    return float(load_config("spacecraft")["unfalsified"]["selection_margin"])


def capture_spacecraft(folder: Path, sweep: Sweep, seed: int) -> Path:
    """Run the spacecraft azimuth channel (the scenario as configured, shortened to the sweep's
    duration) with a recording rule: quadratic event problems (``QuadraticSet.save``, npz +
    JSON as for the robot arm)."""
    from .config import apply_overrides, load_config
    from .scenarios import spacecraft

    config = apply_overrides(load_config("spacecraft"), [
        f"simulation.duration={sweep.spacecraft_duration}"])
    target = Path(folder)
    spacecraft.simulate_channel(config, "azimuth", rng=np.random.default_rng(seed),
                                wrap_rule=lambda rule: RecordingRule(rule, target))
    _keep_evenly_spaced(target, sweep.spacecraft_max_events)
    return target


def quadratic_cells(folder: Path, repeats: int, meter) -> list[dict]:
    """Time the quadratic selection strategies on captured events: the deepest point with the
    previous event's hint (what the loop runs), without it (cold), and the projection of the
    falsified controller; each answer is certified or counted as a failure."""
    from .sets.quadratic import QuadraticSet

    margin = _projection_margin()
    events = []
    for npz in sorted(Path(folder).glob("event_*.npz")):
        meta = json.loads(npz.with_suffix(".json").read_text())
        hint = None if meta["hint"] is None else np.asarray(meta["hint"], dtype=np.int64)
        events.append((QuadraticSet.load(npz), np.asarray(meta["previous"]), hint))
    strategies = {
        "deepest": lambda Q, prev, hint: Q.deepest_point(previous=prev, working_set=hint),
        "deepest_cold": lambda Q, prev, hint: Q.deepest_point(previous=prev),
        "projection": lambda Q, prev, hint: Q.project(prev, margin=margin),
    }
    cells = []
    for name, run in strategies.items():
        times, ok, figures = [], 0, []
        for Q, prev, hint in events:
            samples = []
            for _ in range(repeats):
                started = time.perf_counter()
                sol = run(Q, prev, hint)
                samples.append(time.perf_counter() - started)
            times.append(float(np.median(samples)))
            ok += int(sol.ok)
            figures.append(sol.figure if sol.ok else float("nan"))
        meter.update(len(events))
        rows = [Q.n_constraints for Q, _, _ in events]
        cells.append({"family": "spacecraft/azimuth", "strategy": name, "backend": "newton",
                      "events": len(events), "rows_median": float(np.median(rows)) if rows
                      else float("nan"), "rows_max": max(rows, default=0),
                      "median_s": float(np.median(times)) if times else float("nan"),
                      "p95_s": float(np.percentile(times, 95)) if times else float("nan"),
                      "max_s": max(times, default=float("nan")),
                      "certified_rate": ok / len(events) if events else float("nan"),
                      "figures": figures})
    by_name = {c["strategy"]: np.asarray(c["figures"]) for c in cells}
    both = np.isfinite(by_name["deepest"]) & np.isfinite(by_name["deepest_cold"])
    spread = (np.abs(by_name["deepest"][both] - by_name["deepest_cold"][both])
              / np.maximum(np.abs(by_name["deepest_cold"][both]), 1e-300))
    for c in cells:
        c["hint_vs_cold_max_rel"] = float(np.max(spread)) if spread.size else float("nan")
    return cells


def load_events(folder: Path, family: str) -> list[EventProblem]:
    problems = []
    for npz in sorted(Path(folder).glob("event_*.npz")):
        meta = json.loads(npz.with_suffix(".json").read_text())
        S = HalfspaceSet.load(npz)
        rows = S._arrays()
        hint = None if meta["hint"] is None else np.asarray(meta["hint"], dtype=np.int64)
        problems.append(EventProblem(family, S, np.asarray(meta["previous"]), hint,
                                     rows.G.copy(), rows.h.copy()))
    return problems


# ------------------------------------------------------------------ strategies
def _engine(backend, strategy="working_set", tie_break=False):
    """A run reports (a correct kind of answer, the radius or NaN for an empty set): a
    certified centre, or the status infeasible (some captured events are empty sets: that
    is what triggers the relaxation)."""
    def run(p: EventProblem):
        sol = p.S.chebyshev_center(backend, previous=p.previous, working_set=p.hint,
                                   tie_break=tie_break, strategy=strategy)
        if sol.status == Status.INFEASIBLE:
            return True, float("nan"), True
        return sol.ok, sol.figure, sol.status == Status.OPTIMAL
    return run


def _signed(value: float) -> tuple[bool, float]:
    """A Chebyshev LP value: an answer unless NaN (no answer); a negative one (or −∞, an
    infeasible LP) means an empty set, recorded as radius NaN."""
    ok = not math.isnan(value)
    return ok, value if value >= 0 else float("nan"), ok


def strategies_for(n: int, rows: int, sweep: Sweep, dpp_cache: dict):
    """(strategy, backend label, run(problem) -> (ok, radius), compile time) for one cell."""
    from .solvers import get_backend
    from .solvers.highs_ import HighsBackend

    def naive(p):
        S = p.S
        rows_ = S._arrays()
        return _signed(naive_cvxpy_chebyshev(rows_.G, rows_.h, S.lower, S.upper))

    out = [("naive_cvxpy", "cvxpy+clarabel", naive, float("nan"))]
    if rows <= sweep.dpp_max_rows:
        key = (n, rows)
        if key not in dpp_cache:
            dpp_cache[key] = DppChebyshev(n, rows)
        dpp = dpp_cache[key]

        def run_dpp(p, dpp=dpp):
            if p.rows != dpp.G.shape[0]:
                return False, float("nan"), False
            r = p.S._arrays()
            return _signed(dpp.solve(r.G, r.h, p.S.lower, p.S.upper))
        out.append(("cvxpy_dpp", "clarabel", run_dpp, dpp.compile_time))
    if rows <= sweep.full_max_rows:
        for name in ("daqp", "clarabel", "highs"):
            out.append(("full", name, _engine(get_backend(name), "full"), float("nan")))
    out += [
        ("working_set", "daqp", _engine(get_backend("daqp")), float("nan")),
        ("working_set", "clarabel", _engine(get_backend("clarabel")), float("nan")),
        ("working_set", "highs", _engine(HighsBackend(warm_start=False)), float("nan")),
        ("working_set", "cvxpy", _engine(get_backend("cvxpy")), float("nan")),
        ("warm", "highs", _engine(HighsBackend(warm_start=True)), float("nan")),
        ("default", "daqp→clarabel", _engine(None, tie_break=True), float("nan")),
        ("default", "osqp→clarabel", _engine(get_backend("osqp"), tie_break=True),
         float("nan")),
    ]
    return out


# ------------------------------------------------------------------ the sweep
@dataclass
class CellResult:
    family: str
    n: int
    rows: int
    strategy: str
    backend: str
    times: list[float] = field(default_factory=list)
    successes: list[bool] = field(default_factory=list)
    exact: list[bool] = field(default_factory=list)
    """Optimal (or proven empty), as opposed to a certified but ``optimal_inaccurate`` point."""
    radii: list[float] = field(default_factory=list)
    compile_s: float = float("nan")


def _measure(run, problem, repeats_if_fast: int = 3):
    started = time.perf_counter()
    ok, radius, exact = run(problem)
    first = time.perf_counter() - started
    times = [first]
    if first < 0.05:
        times += sample_times(lambda: run(problem), repeats_if_fast - 1)
    return ok, radius, exact, times


def _summarise(cell: CellResult, reference: list[float]) -> dict:
    t = np.asarray(cell.times)
    def deviations_over(flags):
        return [abs(r - ref) / abs(ref) for r, ref, ok in
                zip(cell.radii, reference, flags, strict=True)
                if ok and math.isfinite(r) and math.isfinite(ref) and ref != 0]

    deviations = deviations_over(cell.exact)
    including_inaccurate = deviations_over(cell.successes)
    return {
        "family": cell.family, "n": cell.n, "rows": cell.rows, "strategy": cell.strategy,
        "backend": cell.backend, "problems": len(cell.successes), "samples": int(t.size),
        "median_s": float(np.median(t)), "p95_s": float(np.percentile(t, 95)),
        "sgm_s": float(np.exp(np.mean(np.log(t + SGM_SHIFT))) - SGM_SHIFT),
        "success_rate": float(np.mean(cell.successes)),
        "inaccurate_rate": float(np.mean(np.array(cell.successes) & ~np.array(cell.exact))),
        "max_rel_deviation": float(max(deviations)) if deviations else float("nan"),
        "max_rel_deviation_with_inaccurate": (float(max(including_inaccurate))
                                              if including_inaccurate else float("nan")),
        "compile_s": cell.compile_s,
    }


def _cells_for(problems, strategies, meter) -> list[dict]:
    p0 = problems[0]
    cells = [CellResult(p0.family, p0.n, int(np.median([p.rows for p in problems])), s, b,
                        compile_s=c) for s, b, _, c in strategies]
    for problem in problems:
        for cell, (_, _, run, _) in zip(cells, strategies, strict=True):
            ok, radius, exact, times = _measure(run, problem)
            cell.successes.append(bool(ok))
            cell.exact.append(bool(ok and exact))
            cell.radii.append(float(radius))
            cell.times += times
        meter.update(1)
    # per problem: the median radius of every successful like-for-like strategy (no tie-break)
    comparable = [c for c in cells if c.strategy != "default"]
    reference = []
    for i in range(len(problems)):
        values = [c.radii[i] for c in comparable
                  if c.exact[i] and math.isfinite(c.radii[i])]
        reference.append(float(np.median(values)) if values else float("nan"))
    summaries = [_summarise(c, reference) for c in cells]
    spread = max((abs(c.radii[i] - reference[i]) / abs(reference[i])
                  for c in comparable for i in range(len(problems))
                  if c.exact[i] and math.isfinite(c.radii[i])
                  and math.isfinite(reference[i]) and reference[i] != 0),
                 default=float("nan"))
    # problems on which the strategies disagree about emptiness (some radius, some "empty")
    empty_disagreements = sum(
        len({math.isfinite(c.radii[i]) for c in comparable if c.successes[i]}) > 1
        for i in range(len(problems)))
    for s in summaries:
        s["cell_max_rel_deviation"] = spread
        s["empty_disagreements"] = empty_disagreements
    return summaries


def headline(problems_by_rows: dict[int, list[EventProblem]], repeats: int) -> list[dict]:
    """Engine default path vs naive cvxpy vs the NumPy floor, side by side, n = 4.

    The floor and the engine are timed alternately, call by call, so that the machine's noise
    (shared, 2 cores) falls on both alike; the medians are compared."""
    out = []
    for rows, problems in sorted(problems_by_rows.items()):
        floor_times, engine_times = [], []
        for k in range(repeats):
            p = problems[k % len(problems)]
            floor_times += sample_times(lambda p=p: numpy_floor(p.raw_G, p.raw_h, p.previous), 1)
            engine_times += sample_times(lambda p=p: p.S.chebyshev_center(
                previous=p.previous, working_set=p.hint), 1)
        p = problems[0]
        r = p.S._arrays()
        naive = median_time(lambda p=p, r=r: naive_cvxpy_chebyshev(r.G, r.h, p.S.lower,
                                                                   p.S.upper), 3)
        floor, engine = float(np.median(floor_times)), float(np.median(engine_times))
        out.append({"n": p.n, "rows": rows, "floor_s": floor, "engine_default_s": engine,
                    "naive_cvxpy_s": naive, "naive_over_engine": naive / engine,
                    "engine_over_floor": engine / floor, "samples": repeats})
    return out


def conformance_results() -> list[dict]:
    """Every conformance case (backend × check): passed, known difference, or failed."""
    from .testing.conformance import ConformanceFailure, conformance_cases, run_case

    results = []
    for case_id, backend, check, known in conformance_cases():
        try:
            run_case(backend, check)
            outcome, detail = "passed", ""
        except ConformanceFailure as exc:
            outcome = "known difference" if known else "FAILED"
            detail = known or str(exc)
        results.append({"case": case_id, "backend": backend, "outcome": outcome,
                        "detail": detail})
    return results


def machine_info() -> dict:
    import os

    cpu = "unknown"
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    versions = {}
    for package in ("unfalsified_opt", "numpy", "scipy", "cvxpy", "clarabel", "daqp", "osqp",
                    "highspy"):
        try:
            versions[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return {"nproc": os.cpu_count(), "cpu": cpu, "python": platform.python_version(),
            "platform": platform.platform(), "versions": versions}


def run_bench(out: Path, *, quick: bool = False, seed: int = 2026, progress: bool = True,
              sweep: Sweep | None = None) -> dict:
    """Run the sweep and write results.csv, results.json, report.md, time_vs_rows.png."""
    from .progress import progress_meter

    sweep = sweep or (QUICK_SWEEP if quick else DEFAULT_SWEEP)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    rng = np.random.default_rng(seed)
    arm_folders = capture_robot_arm(out / "events" / "robot-arm", sweep)
    arm = [(f"robot-arm/{f.name}", load_events(f, f"robot-arm/{f.name}")) for f in arm_folders]
    arm = [(name, problems) for name, problems in arm if problems]
    spacecraft_folder = capture_spacecraft(out / "events" / "spacecraft", sweep, seed)
    n_spacecraft = len(list(spacecraft_folder.glob("event_*.npz")))
    total = (len(sweep.dims) * len(sweep.rows) * sweep.problems
             + sum(len(p) for _, p in arm) + 3 * n_spacecraft)
    meter = progress_meter(total, "bench", progress)
    cells, dpp_cache, headline_problems = [], {}, {}
    try:
        for n in sweep.dims:
            for rows in sweep.rows:
                problems = synthetic_problems(rng, n, rows, sweep.problems)
                if n == 4 and rows >= 1_000:
                    headline_problems[rows] = problems
                cells += _cells_for(problems, strategies_for(n, rows, sweep, dpp_cache), meter)
        for _, problems in arm:
            cells += _cells_for(problems, strategies_for(4, problems[0].rows,
                                                          Sweep(dpp_max_rows=0), dpp_cache),
                                meter)
        quadratic = quadratic_cells(spacecraft_folder, sweep.spacecraft_repeats, meter)
    finally:
        meter.close()
    heads = headline(headline_problems, sweep.headline_repeats)
    per_sample = per_sample_figures(sweep.per_sample_samples, seed,
                                    check_rows=min(20_000, 4 * sweep.per_sample_samples))
    result = {"machine": machine_info(), "seed": seed, "quick": quick,
              "conformance": conformance_results(),
              "sweep": {k: list(v) if isinstance(v, tuple) else v
                        for k, v in sweep.__dict__.items()},
              "wall_time_s": time.perf_counter() - started, "headline": heads,
              "per_sample": per_sample, "cells": cells,
              "quadratic": quadratic}
    _write(out, result)
    return result


def _write(out: Path, result: dict) -> None:
    with open(out / "results.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(result["cells"])
    (out / "results.json").write_text(json.dumps(result, indent=1, default=float))
    _plot(out / "time_vs_rows.png", result["cells"])
    (out / "report.md").write_text(render_report(result))


def _plot(path: Path, cells: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    synthetic = [c for c in cells if c["family"] == "synthetic"]
    dims = sorted({c["n"] for c in synthetic})
    fig, axes = plt.subplots(1, len(dims), figsize=(4 * len(dims), 3.6), squeeze=False,
                             sharey=True)
    for ax, n in zip(axes[0], dims, strict=True):
        for key in sorted({(c["strategy"], c["backend"]) for c in synthetic if c["n"] == n}):
            line = sorted((c["rows"], c["median_s"]) for c in synthetic
                          if c["n"] == n and (c["strategy"], c["backend"]) == key)
            ax.loglog(*zip(*line, strict=True), marker="o", label=f"{key[0]} / {key[1]}")
        ax.set_title(f"n = {n}")
        ax.set_xlabel("rows")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("median time per event (s)")
    axes[0][-1].legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _ms(seconds: float) -> str:
    return "–" if not math.isfinite(seconds) else f"{seconds * 1e3:.3g}"


def _per_sample_lines(r: dict | None) -> list[str]:
    if not r:
        return []
    us = 1e6
    return [
        "", "## Per-sample append + check against the NumPy floor (one run, interleaved)", "",
        f"{r['samples']} samples of {r['rows_per_sample']} slab rows (n = 4); the floor "
        "normalises the rows into preallocated ĝ, ĥ arrays and checks θ against them.", "",
        "| | median (µs) | p95 (µs) | ÷ floor |", "|---|---|---|---|",
        f"| NumPy floor | {r['floor_s'] * us:.1f} | {r['floor_p95_s'] * us:.1f} | 1 |",
        f"| Supervisor.observe_slabs (lean path) | {r['observe_slabs_s'] * us:.1f} | "
        f"{r['observe_slabs_p95_s'] * us:.1f} | {r['observe_slabs_over_floor']:.2f}× |",
        f"| add_slabs_lean + worst_violation | {r['lean_s'] * us:.1f} | "
        f"{r['lean_p95_s'] * us:.1f} | {r['lean_over_floor']:.2f}× |",
        f"| add_slabs (validating) + worst_violation | {r['validating_s'] * us:.1f} | "
        f"{r['validating_p95_s'] * us:.1f} | {r['validating_over_floor']:.2f}× |",
        "", f"θ checked against all {r['check_rows']} stored rows (`worst_violation`): "
        f"{r['check_all_s'] * us:.1f} µs; floor {r['check_all_floor_s'] * us:.1f} µs "
        f"({r['check_all_over_floor']:.2f}×).",
    ]


def render_report(result: dict) -> str:
    m = result["machine"]
    lines = [
        "# Solver benchmark report", "",
        f"Machine: {m['nproc']} cores, {m['cpu']}; Python {m['python']} ({m['platform']}).",
        "Versions: " + ", ".join(f"{k} {v}" for k, v in m["versions"].items()) + ".",
        f"Sweep: {'quick' if result['quick'] else 'default'}, seed {result['seed']}, "
        f"wall time {result['wall_time_s']:.0f} s.",
        "", "## Engine default path vs naive cvxpy vs the NumPy floor (n = 4, one run)", "",
        "| rows | floor (ms) | engine default (ms) | naive cvxpy (ms) | naive / engine "
        "| engine / floor |", "|---|---|---|---|---|---|",
    ]
    for h in result["headline"]:
        lines.append(f"| {h['rows']} | {_ms(h['floor_s'])} | {_ms(h['engine_default_s'])} | "
                     f"{_ms(h['naive_cvxpy_s'])} | {h['naive_over_engine']:.0f}× | "
                     f"{h['engine_over_floor']:.2f}× |")
    lines += _per_sample_lines(result.get("per_sample"))
    lines += ["", "## Conformance kit (`unfalsified_opt.testing.conformance`)", ""]
    backends = sorted({r["backend"] for r in result["conformance"]})
    for backend in backends:
        rows = [r for r in result["conformance"] if r["backend"] == backend]
        passed = sum(r["outcome"] == "passed" for r in rows)
        lines.append(f"- **{backend}**: {passed}/{len(rows)} checks passed"
                     + "".join(f"; `{r['case']}`: {r['outcome']} — {r['detail']}"
                               for r in rows if r["outcome"] != "passed"))
    comparable = [c for c in result["cells"] if c["strategy"] != "default"
                  and math.isfinite(c["max_rel_deviation"])]
    worst = max((c["max_rel_deviation"] for c in comparable), default=float("nan"))
    per_cell = {(c["family"], c["n"], c["rows"]): c["empty_disagreements"]
                for c in result["cells"]}
    disagreements = sum(per_cell.values())
    inaccurate = sum(round(c["inaccurate_rate"] * c["problems"]) for c in result["cells"])
    worst_all = max((c["max_rel_deviation_with_inaccurate"] for c in result["cells"]
                     if c["strategy"] != "default"
                     and math.isfinite(c["max_rel_deviation_with_inaccurate"])),
                    default=float("nan"))
    lines += ["", "## Radius agreement", "",
              f"Largest relative deviation of any strategy × backend from the per-problem median "
              f"radius (tie-break off, answers reported optimal, every problem they all solve): "
              f"**{worst:.2e}**. Certified but `optimal_inaccurate` answers: **{inaccurate}** "
              f"(strategy × backend × problem); counting them too, the largest deviation is "
              f"{worst_all:.2e}. "
              f"Problems on which they disagree about emptiness: **{disagreements}**.", "",
              "## All cells", "",
              "| family | n | rows | strategy | backend | median (ms) | p95 (ms) | sgm (ms) | "
              "success | inaccurate | max rel. dev. | compile (s) |", "|" + "---|" * 12]
    for c in result["cells"]:
        compile_s = "" if not math.isfinite(c["compile_s"]) else f"{c['compile_s']:.2f}"
        lines.append(f"| {c['family']} | {c['n']} | {c['rows']} | {c['strategy']} | "
                     f"{c['backend']} | {_ms(c['median_s'])} | {_ms(c['p95_s'])} | "
                     f"{_ms(c['sgm_s'])} | {c['success_rate']:.0%} | {c['inaccurate_rate']:.0%} | "
                     f"{c['max_rel_deviation']:.1e} | {compile_s} |")
    lines += ["", "## Quadratic event problems (spacecraft)", "",
              "Captured from the spacecraft scenario's azimuth run (its safe-mode initial "
              "controller is falsified at about 100 s). One backend: the dense barrier method. "
              "`deepest` uses the previous event's working set as the loop does; "
              "`deepest_cold` does not; `projection` tightens the rows by the scenario's "
              f"margin {_projection_margin():g}.", "",
              "| strategy | events | rows median / max | median (ms) | p95 (ms) | max (ms) | "
              "certified | hint vs cold, max rel. |", "|" + "---|" * 8]
    for c in result["quadratic"]:
        lines.append(f"| {c['strategy']} | {c['events']} | {c['rows_median']:g} / "
                     f"{c['rows_max']} | {_ms(c['median_s'])} | {_ms(c['p95_s'])} | "
                     f"{_ms(c['max_s'])} | {c['certified_rate']:.0%} | "
                     f"{c['hint_vs_cold_max_rel']:.1e} |")
    lines += ["", "![time against rows](time_vs_rows.png)", ""]
    return "\n".join(lines)
