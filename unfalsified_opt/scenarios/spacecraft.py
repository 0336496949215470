"""Spacecraft antenna-mapping scenario (SPEC §3.2, monograph §3.4.2), one channel at a time.

Per sample t_k: the supervisor hands over θ̂; the PD law computes u_k from the quantised, noisy
position and the measured rate; the filters W₁ (on ψ = (u, ẏ)) and W₂ (on u) are stepped; the
running Gram matrix of v = (ξ, ψ, y, w₂∗u) is updated (O(1) per sample, no solver); the two
quadratic constraints of the specification at t_k are streamed to the QuadraticSet, and θ̂ is
checked against them. The plant is advanced by its exact ZOH discretisation.

Constraints (derived from eq. 3.58–3.59; the monograph's signs in eq. 3.62 are inconsistent):
with r̃ = θᵀψ + y, ξ = w₁ ∗ ψ, Ξ = ∫ξξᵀ, Ψ = ∫ψψᵀ, p = ∫ψy, Y = ∫y², Z = ∫(w₂∗u)²,
  ‖w₁∗(r̃ − y)‖² < ‖r̃‖²  ⇔  θᵀ(Ξ − Ψ)θ − 2θᵀp − Y < 0,
  ‖w₂∗u‖²      < ‖r̃‖²  ⇔  θᵀ(−Ψ)θ  − 2θᵀp + Z − Y < 0   (the outside of an ellipsoid).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..cluster import Placement, run_tasks
from ..config import (
    COUNT,
    FINITE,
    NON_NEGATIVE,
    POSITIVE,
    Choice,
    Number,
    Subset,
    Vector,
    check_steps,
    check_values,
)
from ..errors import InvalidInputError
from ..loop import Event, Supervisor, SupervisorConfig
from ..outputs import EventTable, answered_solvers
from ..plants.spacecraft import (
    ChannelModel,
    Weights,
    frequency_check,
    frequency_grid,
    frequency_peaks,
    is_stable,
)
from ..select.rules import make_rule
from ..signals import DiscreteFilter, FilterBank, RunningGram, discretize
from .base import RunContext, Scenario, ScenarioResult, seconds, significant

CHANNELS = ("azimuth", "elevation")

_PD = Vector(POSITIVE, 2)  # θ = (1/C_p, C_d/C_p) of a PD: C_p > 0 (u divides by θ₁), C_d > 0

SCHEMA = {
    "simulation.duration": POSITIVE,
    "simulation.dt": POSITIVE,
    "simulation.divergence_error": Number(low=0.0, low_open=True, allow_inf=True),
    "plant.inertia": POSITIVE,
    "plant.mode_frequency_hz": POSITIVE,
    "plant.mode_uncertainty": Number(low=-1.0, low_open=True),
    "plant.modal_fraction": Number(low=0.0, high=1.0, high_open=True),
    "plant.mode_damping": NON_NEGATIVE,
    "plant.position_noise": NON_NEGATIVE,
    "plant.quantisation": NON_NEGATIVE,
    "plant.rate_noise": NON_NEGATIVE,
    "reference.amplitude": Vector(FINITE, 2),
    "reference.slew_times": Vector(POSITIVE),
    "reference.hold_time": NON_NEGATIVE,
    "specification.peak": POSITIVE,
    "specification.corner_hz": POSITIVE,
    "specification.floor_ratio": POSITIVE,
    "specification.control_bound": POSITIVE,
    "unfalsified.theta_lower": Vector(FINITE, 2),
    "unfalsified.theta_upper": Vector(FINITE, 2),
    "unfalsified.theta_scale": Vector(POSITIVE, 2),
    "unfalsified.rate_loop_bound": POSITIVE,
    "unfalsified.initial_theta": _PD,
    "unfalsified.nominal_theta": _PD,
    "unfalsified.selection": Choice(("deepest", "projection")),
    "unfalsified.selection_margin": NON_NEGATIVE,
    "unfalsified.bands_hz": Vector(POSITIVE, min_length=0),
    "unfalsified.band_quality": POSITIVE,
    "unfalsified.check_every": COUNT,
    "unfalsified.energy_margin": NON_NEGATIVE,
    "unfalsified.empty_policy": Choice(("keep", "reset", "raise")),
    "safety.zoom_lower": Vector(POSITIVE, 2),
    "safety.zoom_upper": Vector(POSITIVE, 2),
    "safety.zoom_grid": Vector(COUNT, 2),
    "monte_carlo.draws": Number(low=0, integer=True),
    "monte_carlo.mode_uncertainty": Vector(Number(low=-1.0, low_open=True), 2),
    "run.channels": Subset(CHANNELS),
}
"""Every value of scenarios/spacecraft.toml and what it must be (checked before a run).
``empty_policy`` has no relax or window: a QuadraticSet has no specification level."""


def check_config(config: dict) -> None:
    """Refuse a configuration the simulation cannot run (InvalidInputError naming the key)."""
    check_values(config, SCHEMA)
    sim, cfg = config["simulation"], config["unfalsified"]
    check_steps(sim["duration"], sim["dt"])
    if round(sim["duration"] / sim["dt"]) < 1:
        raise InvalidInputError(f"simulation.duration = {sim['duration']:g} is shorter than one "
                                f"sample (simulation.dt = {sim['dt']:g})")
    if any(lo > hi for lo, hi in zip(cfg["theta_lower"], cfg["theta_upper"], strict=True)):
        raise InvalidInputError("unfalsified.theta_lower must not exceed theta_upper")
    zoom = config["safety"]
    if any(lo >= hi for lo, hi in zip(zoom["zoom_lower"], zoom["zoom_upper"], strict=True)):
        raise InvalidInputError("safety.zoom_lower must lie below safety.zoom_upper")
    lo, hi = config["monte_carlo"]["mode_uncertainty"]
    if lo > hi:
        raise InvalidInputError("monte_carlo.mode_uncertainty must be [lo, hi] with lo <= hi")


@dataclass
class ChannelResult:
    channel: str
    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    u: np.ndarray
    theta_hat: np.ndarray
    diverged_at: float | None
    wall_time: float
    unfalsified_set: object
    events: list[Event] = field(default_factory=list)
    fixed: bool = False
    """A run with one fixed controller (no switching): the data are still turned into
    constraints, and ``falsified_at`` is when they first exclude that controller."""
    falsified_at: float | None = None


def true_model(config: dict, channel: str) -> ChannelModel:
    plant = config["plant"]
    if channel == "azimuth":
        return ChannelModel(float(plant["inertia"]))
    frequency = float(plant["mode_frequency_hz"]) * (1.0 + float(plant["mode_uncertainty"]))
    return ChannelModel(float(plant["inertia"]), frequency, float(plant["modal_fraction"]),
                        float(plant["mode_damping"]))


def nominal_model(config: dict, channel: str) -> ChannelModel:
    plant = config["plant"]
    if channel == "azimuth":
        return ChannelModel(float(plant["inertia"]))
    return ChannelModel(float(plant["inertia"]), float(plant["mode_frequency_hz"]),
                        float(plant["modal_fraction"]), float(plant["mode_damping"]))


def weights(config: dict) -> Weights:
    spec = config["specification"]
    return Weights(float(spec["peak"]), float(spec["corner_hz"]), float(spec["floor_ratio"]),
                   float(spec["control_bound"]))


def reference(config: dict, channel: str, t: np.ndarray) -> np.ndarray:
    """Cuts: hold, cosine-profiled slew to +A, hold, slew to −A, ... (antenna mapping). The
    slews take the durations of ``slew_times`` in turn, so that the reference has energy over
    a band of frequencies (a time-domain test sees only the frequencies the data contain)."""
    ref = config["reference"]
    amplitude = float(ref["amplitude"][CHANNELS.index(channel)])
    slews = np.atleast_1d(np.asarray(ref["slew_times"], dtype=float))
    hold = float(ref["hold_time"])
    if slews.size == 0 or np.any(slews <= 0) or hold < 0:
        raise InvalidInputError("slew_times must be positive and hold_time non-negative")
    t = np.asarray(t, dtype=float)
    horizon = float(np.max(t, initial=0.0))
    n_segments = int(horizon // (hold + slews.min())) + 2
    durations = hold + np.resize(slews, n_segments)
    starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
    k = np.searchsorted(starts, t, side="right") - 1
    phase = np.clip((t - starts[k] - hold) / slews[k % slews.size], 0.0, 1.0)
    start = np.where(k == 0, 0.0, amplitude * (-1.0) ** (k + 1))
    end = amplitude * (-1.0) ** k
    return start + (end - start) * 0.5 * (1.0 - np.cos(math.pi * phase))


def spec_constraints(gram: np.ndarray, margin: float = 0.0):
    """(A, B, C) of the two constraints per test from the running Gram of
    v = (ξ₁, ξ₂, ψ₁, ψ₂, y, z), or of K such Grams stacked (K, 6, 6): rows 2k (error) and
    2k + 1 (control) belong to test k.

    ``margin`` (rad²·s) is added to ‖r̃‖²: the noise floor below which the data cannot tell a
    good controller from a bad one (SPEC §3.2: "with noise, state the margin used")."""
    gram = np.asarray(gram, dtype=float).reshape(-1, 6, 6)
    Xi, Psi = gram[:, 0:2, 0:2], gram[:, 2:4, 2:4]
    p, Y, Z = gram[:, 2:4, 4], gram[:, 4, 4], gram[:, 5, 5]
    K = gram.shape[0]
    A = np.empty((2 * K, 2, 2))
    A[0::2], A[1::2] = Xi - Psi, -Psi
    B = np.repeat(p, 2, axis=0)
    C = np.empty(2 * K)
    C[0::2], C[1::2] = -Y - margin, Z - Y - margin
    return A, B, C


def band_filters(config: dict) -> list:
    """The falsification tests' filters: 1 (the specification on the raw signals, eq. 3.58)
    and band-passes F_k(s) = (ω_k/Q)s / (s² + (ω_k/Q)s + ω_k²) (unit gain at ω_k).

    For a candidate controller the closed loop maps r̃ to (r̃ − y, u) by LTI operators that
    commute with F_k, so |T_er| < |W₁⁻¹| implies ‖w₁∗F_k∗(r̃ − y)‖ < ‖F_k∗r̃‖ (and likewise
    for u): each band test is a necessary condition of the specification, like eq. 3.58
    itself, and falsifies no controller that meets it (noise aside). A violation confined to
    a band is diluted in the total energies of eq. 3.58 but not in its band's test (the
    filtered costs of monograph eq. 3.39/3.49)."""
    cfg = config["unfalsified"]
    q = float(cfg["band_quality"])
    centres = [2.0 * math.pi * float(f) for f in cfg["bands_hz"]]
    if q <= 0 or any(not (w > 0) for w in centres):
        raise InvalidInputError("band centres and band_quality must be positive")
    return [(np.array([1.0]), np.array([1.0]))] + [
        (np.array([w / q, 0.0]), np.array([1.0, w / q, w * w])) for w in centres]


def prior_halfspaces(config: dict) -> tuple[np.ndarray, np.ndarray]:
    """(G, h) of the data-free part of Θ₀, G θ ≤ h (docs/spacecraft.md):

    * the specification at ω → ∞, where every plant of the family has |P| → 0: T_ur(j∞) = C_p,
      so |T_ur| < |W₂⁻¹| = U needs C_p < U, i.e. θ₁ > 1/U  (−θ₁ ≤ −1/U);
    * the sampled implementation: the rate loop's bandwidth C_d/J at most ``rate_loop_bound``/dt
      (C_d dt/J < 2 is the ZOH stability limit of the rate loop alone), i.e.
      θ₂ ≤ (bound·J/dt) θ₁ since C_d = θ₂/θ₁.
    """
    J = float(config["plant"]["inertia"])
    dt = float(config["simulation"]["dt"])
    U = float(config["specification"]["control_bound"])
    kappa = float(config["unfalsified"]["rate_loop_bound"]) * J / dt
    G = np.array([[-1.0, 0.0], [-kappa, 1.0]])
    h = np.array([-1.0 / U, 0.0])
    return G, h


def add_priors(S, config: dict) -> None:
    G, h = prior_halfspaces(config)
    S.add_halfspaces(G, h, prior=True)


def simulate_channel(config: dict, channel: str, *, rng: np.random.Generator, solver=None,
                     progress=None, wrap_rule=None, fixed_theta=None) -> ChannelResult:
    """Run one channel; ``wrap_rule(rule)`` may wrap the selection rule (e.g. to record).

    With ``fixed_theta`` the loop keeps that controller (the non-adaptive comparison of
    Fig. 3.45); the constraints are still accumulated, to report when the data falsify it."""
    from ..sets.quadratic import QuadraticSet

    started = time.perf_counter()
    check_config(config)
    if channel not in CHANNELS:
        raise InvalidInputError(f"unknown channel {channel!r}; choose from {CHANNELS}")
    sim, plant, cfg = config["simulation"], config["plant"], config["unfalsified"]
    dt = float(sim["dt"])
    n_steps = int(round(float(sim["duration"]) / dt))
    if n_steps < 1:
        raise InvalidInputError("duration must be at least one sample")
    model = true_model(config, channel)
    A, B, C = model.state_space()
    Ad, Bd, _, _ = discretize((A, B, C[:1], np.zeros((1, 1))), dt)
    W = weights(config)
    bands = band_filters(config)
    n_tests = len(bands)
    bank = FilterBank(bands, dt, channels=3)  # inputs (u, ẏ, y)
    w1 = DiscreteFilter(W.w1(), dt, channels=2 * n_tests)
    w2 = DiscreteFilter(W.w2(), dt, channels=n_tests)
    gram = RunningGram(6, dt, batch=n_tests)
    every = int(cfg["check_every"])
    if every < 1:
        raise InvalidInputError("check_every must be a positive number of samples")
    S = QuadraticSet.box(np.asarray(cfg["theta_lower"], float),
                         np.asarray(cfg["theta_upper"], float),
                         scale=np.asarray(cfg["theta_scale"], float),
                         capacity=2 * n_tests * (n_steps // every + 1) + 16)
    add_priors(S, config)
    selections = {"deepest": "deepest", "projection": "quadratic_projection"}
    if cfg["selection"] not in selections:
        raise InvalidInputError(f"spacecraft selection must be one of {sorted(selections)}")
    options = ({"margin": float(cfg["selection_margin"])} if cfg["selection"] == "projection"
               else {})
    rule = make_rule(selections[cfg["selection"]], solver, **options)
    fixed = None if fixed_theta is None else np.asarray(fixed_theta, dtype=float).reshape(2)
    falsified_at = None
    supervisor = Supervisor(S, np.asarray(cfg["initial_theta"], float), SupervisorConfig(
        rule=rule if wrap_rule is None else wrap_rule(rule), empty_policy=cfg["empty_policy"],
        prune_growth=float(cfg["prune_growth"])))
    margin = float(cfg["energy_margin"])
    t_grid = np.arange(n_steps) * dt
    r = reference(config, channel, t_grid)
    noise_y = float(plant["position_noise"]) * rng.standard_normal(n_steps)
    noise_v = float(plant["rate_noise"]) * rng.standard_normal(n_steps)
    quantum = float(plant["quantisation"])
    x = np.zeros(A.shape[0])
    # one row per sample, (y, u, θ̂), written with one assignment; NaN after a divergence
    log = np.full((n_steps, 4), np.nan)
    tags = np.arange(2 * n_tests)  # 2k: error test of filter k, 2k + 1: its control test
    diverged_at = None
    # The scalars of a sample are Python floats (the same IEEE arithmetic as NumPy scalars,
    # without their per-operation cost), and the filters' outputs go into one preallocated v.
    times, ref = t_grid.tolist(), r.tolist()
    noise_y_f, noise_v_f = noise_y.tolist(), noise_v.tolist()
    b_u = np.ascontiguousarray(Bd[:, 0])
    limit = float(sim["divergence_error"])
    v = np.empty((n_tests, 6))  # (ξ₁, ξ₂, ψ₁, ψ₂, y, z) per test: F_k-filtered
    acting = None
    for k in range(n_steps):
        t = times[k]
        angle, rate = (C @ x).tolist()
        y = angle + noise_y_f[k]
        if quantum > 0:
            steps = y / quantum
            # half to even, as np.round; a non-finite y (a diverging run) stays as it is
            y = quantum * (round(steps) if math.isfinite(steps) else steps)
        ydot = rate + noise_v_f[k]
        active = supervisor.active_theta(t) if fixed is None else fixed
        if active is not acting:
            acting, theta = active, active.tolist()
        u = (ref[k] - y) / theta[0] - (theta[1] / theta[0]) * ydot
        f = bank.step([u, ydot, y])  # (tests, 3): F_k ∗ (u, ẏ, y)
        v[:, 0:2] = w1.step(f[:, :2].ravel()).reshape(n_tests, 2)
        v[:, 2:5] = f
        v[:, 5] = w2.step(f[:, 0])
        statistics = gram.add(v)
        if k % every == every - 1:
            rows = spec_constraints(statistics, margin)
            if fixed is None:
                supervisor.observe_quadratic(t, *rows, tag=tags)
            else:
                added = S.add_quadratic(*rows, t, tag=tags)
                if falsified_at is None and S.worst_violation(fixed, added.start)[0] > 0:
                    falsified_at = float(t)
        log[k] = (y, u, *theta)
        x = Ad @ x + b_u * u
        if not (np.isfinite(x).all() and abs(angle - ref[k]) <= limit):
            diverged_at = t
            break
        if progress is not None and k % 100 == 0:
            progress(k)
    y_log, u_log = log[:, 0].copy(), log[:, 1].copy()
    th_log = np.ascontiguousarray(log[:, 2:4])
    return ChannelResult(channel, t_grid, r, y_log, u_log, th_log, diverged_at,
                         time.perf_counter() - started, S, supervisor.events,
                         fixed=fixed is not None, falsified_at=falsified_at)


def design_nominal(config: dict, n: int = 60) -> np.ndarray:
    """The nominal fixed design: on an n × n log grid (θ₁ ∈ [0.01, 10^0.5], θ₂ ∈ [1, 100] s)
    inside Θ₀, the PD with the smallest weighted peak max(|W₁T_er|, |W₂T_ur|) on the
    *nominal* elevation plant (an H∞-style design for the nominal mode). The TOML's
    ``nominal_theta`` is this, rounded (tests/test_spacecraft.py re-derives it)."""
    model, W = nominal_model(config, "elevation"), weights(config)
    G, h = prior_halfspaces(config)
    omega = frequency_grid(model, 600)
    best, best_peak = None, np.inf
    for a in np.logspace(-2, 0.5, n):
        for b in np.logspace(0, 2, n):
            theta = np.array([a, b])
            if np.any(G @ theta > h):
                continue
            check = frequency_check(model, theta, W, omega)
            peak = max(check["peak_e"], check["peak_u"])
            if check["stable"] and peak < best_peak:
                best, best_peak = theta, peak
    if best is None:
        raise InvalidInputError("no PD of the design grid stabilises the nominal plant")
    return best


def safety_grid(config: dict, channel: str, S, n1: int = 40, n2: int = 40, n_freq: int = 800,
                *, lower=None, upper=None):
    """Grid θ log-spaced over ``lower``..``upper`` (default Θ₀'s box, θ₂ from 10⁻³) on the true
    plant: the controllers that truly meet the specification, and how many of them the data
    falsified."""
    cfg = config["unfalsified"]
    if lower is None or upper is None:
        lower = [float(cfg["theta_lower"][0]), 1e-3]
        upper = [float(v) for v in cfg["theta_upper"]]
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    if lo.shape != (2,) or hi.shape != (2,) or not np.all((0 < lo) & (lo < hi)):
        raise InvalidInputError("a safety grid needs 0 < lower < upper in both coordinates")
    th1 = np.geomspace(lo[0], hi[0], n1)
    th2 = np.geomspace(lo[1], hi[1], n2)
    model, W = true_model(config, channel), weights(config)
    omega = frequency_grid(model, n_freq)
    # the peaks of every grid point at once (the bits of frequency_check); the roots, the
    # dearer test, only where both peaks are below 1: "meets" needs all three
    thetas = np.stack(np.meshgrid(th1, th2, indexing="ij"), axis=-1).reshape(-1, 2)
    peak_e, peak_u = frequency_peaks(model, thetas, W, omega)
    good = [theta for theta in thetas[(peak_e < 1.0) & (peak_u < 1.0)]
            if is_stable(model, theta)]
    falsified = [theta for theta in good if not S.contains(theta)]
    return {"grid": [n1, n2], "lower": lo.tolist(), "upper": hi.tolist(),
            "n_frequencies": int(omega.size), "truly_meeting": len(good),
            "truly_meeting_but_falsified": len(falsified),
            "falsified_examples": [t.tolist() for t in falsified[:5]]}


def zoom_safety(config: dict, channel: str, S) -> dict:
    """The safety grid over the ``[safety]`` zoom box, where the good controllers lie: a finer
    test than the grid over the whole Θ₀, in which they are a handful of points."""
    z = config["safety"]
    n1, n2 = (int(v) for v in z["zoom_grid"])
    return safety_grid(config, channel, S, n1, n2, lower=z["zoom_lower"], upper=z["zoom_upper"])


def channel_metrics(config: dict, result: ChannelResult, *, grid: bool = True) -> dict:
    switches = [e for e in result.events if e.kind in ("falsified", "reset")]
    model, W = true_model(config, result.channel), weights(config)
    omega = np.logspace(-5, 1.5, 500)
    final = result.theta_hat[np.flatnonzero(np.isfinite(result.theta_hat[:, 0]))[-1]]
    nominal = np.asarray(config["unfalsified"]["nominal_theta"], float)
    dense = frequency_grid(model)
    check_final = frequency_check(model, final, W, dense)
    check_nominal = frequency_check(model, nominal, W, dense)
    check_final_500 = frequency_check(model, final, W, omega)
    solve_ms = np.array([e.solve_time_s for e in switches]) * 1e3
    out = {
        "channel": result.channel,
        "bounded": result.diverged_at is None,
        "diverged_at_s": result.diverged_at,
        "switches": len(switches),
        "last_switch_s": switches[-1].t if switches else None,
        "final_theta": final.tolist(),
        "final_meets_spec_on_true_plant": check_final["meets"],
        "final_peaks": {"stable": check_final["stable"], "W1_T_er": check_final["peak_e"],
                        "W2_T_ur": check_final["peak_u"],
                        "W1_T_er_500_log_points": check_final_500["peak_e"],
                        "W2_T_ur_500_log_points": check_final_500["peak_u"]},
        "nominal_meets_spec_on_true_plant": check_nominal["meets"],
        "nominal_peaks": {"stable": check_nominal["stable"], "W1_T_er": check_nominal["peak_e"],
                          "W2_T_ur": check_nominal["peak_u"]},
        "rms_pointing_error_rad": rms_error(result),
        "event_solve_ms": {"median": float(np.median(solve_ms)) if solve_ms.size else None,
                           "max": float(np.max(solve_ms)) if solve_ms.size else None},
        "constraints_stored": int(result.unfalsified_set.n_constraints),
        "wall_time_s": result.wall_time,
    }
    if grid:
        out["safety"] = safety_grid(config, result.channel, result.unfalsified_set)
        out["safety_zoom"] = zoom_safety(config, result.channel, result.unfalsified_set)
    return out


def rms_error(result: ChannelResult, since: float = 0.0) -> float | None:
    """RMS pointing error r − y over the simulated samples at t ≥ ``since``."""
    ran = np.isfinite(result.y) & (result.t >= since)
    return float(np.sqrt(np.mean((result.r[ran] - result.y[ran]) ** 2))) if ran.any() else None


def fixed_metrics(result: ChannelResult) -> dict:
    """The non-adaptive comparison run: tracking, and when its own data falsified it."""
    return {"theta": result.theta_hat[0].tolist(), "bounded": result.diverged_at is None,
            "diverged_at_s": result.diverged_at, "rms_pointing_error_rad": rms_error(result),
            "falsified_by_its_data_at_s": result.falsified_at}


def monte_carlo_draw(config: dict, shift: float, seed: int, index: int, solver=None) -> dict:
    """One Monte Carlo draw: the elevation channel with the true mode at nominal × (1 + shift),
    its noise seeded by (seed, 2, index); the per-draw record of ``monte_carlo``."""
    import copy

    cfg = copy.deepcopy(config)
    cfg["plant"]["mode_uncertainty"] = float(shift)
    result = simulate_channel(cfg, "elevation", rng=np.random.default_rng([seed, 2, index]),
                              solver=solver)
    m = channel_metrics(cfg, result, grid=False)
    safety = zoom_safety(cfg, "elevation", result.unfalsified_set)
    return {"mode_uncertainty": float(shift),
            "mode_frequency_hz": float(cfg["plant"]["mode_frequency_hz"]) * (1 + shift),
            "bounded": m["bounded"], "switches": m["switches"],
            "last_switch_s": m["last_switch_s"], "final_theta": m["final_theta"],
            "final_meets_spec": m["final_meets_spec_on_true_plant"],
            "final_stable": m["final_peaks"]["stable"],
            "final_W1_T_er": m["final_peaks"]["W1_T_er"],
            "final_W2_T_ur": m["final_peaks"]["W2_T_ur"],
            "nominal_meets_spec": m["nominal_meets_spec_on_true_plant"],
            "safety_truly_meeting": safety["truly_meeting"],
            "safety_truly_meeting_but_falsified": safety["truly_meeting_but_falsified"]}


def monte_carlo(config: dict, draws: int, seed: int, *, solver=None, progress=None,
                placement: Placement | None = None, quiet: bool = True) -> dict:
    """The elevation channel over the uncertain mode frequency: ``draws`` seeded runs with the
    true mode at nominal × (1 + U(lo, hi)); per draw whether the final controller meets the
    specification on that draw's plant, when the last switch happened, and the zoomed safety
    grid. ``progress(1)`` is called after each draw.

    The draws run where ``placement`` says (this process by default; a Dask cluster for more
    workers). Draw i's mode shift is the i-th of one stream seeded by (seed, 1) and its noise is
    seeded by (seed, 2, i), so the numbers do not depend on the workers or their order."""
    lo, hi = (float(v) for v in config["monte_carlo"]["mode_uncertainty"])
    if not (-1.0 < lo <= hi):
        raise InvalidInputError("monte_carlo.mode_uncertainty must be [lo, hi], -1 < lo <= hi")
    rng = np.random.default_rng([seed, 1])
    shifts = rng.uniform(lo, hi, size=int(draws))
    runs: list = [None] * len(shifts)

    def finished(i, run):
        runs[i] = run
        if progress is not None:
            progress(1)

    run_tasks(monte_carlo_draw,
              [(i, (config, float(shift), seed, i, solver)) for i, shift in enumerate(shifts)],
              placement=placement if placement is not None else Placement(),
              on_result=finished, progress=not quiet,
              description="spacecraft Monte Carlo").require_complete("spacecraft Monte Carlo")
    last = np.array([r["last_switch_s"] for r in runs if r["last_switch_s"] is not None])
    return {
        "draws": len(runs), "seed": seed, "mode_uncertainty_range": [lo, hi],
        "fraction_final_meets_spec": float(np.mean([r["final_meets_spec"] for r in runs]))
        if runs else None,
        "fraction_nominal_meets_spec": float(np.mean([r["nominal_meets_spec"] for r in runs]))
        if runs else None,
        "fraction_bounded": float(np.mean([r["bounded"] for r in runs])) if runs else None,
        "safety_zoom_totals": {
            "truly_meeting": sum(r["safety_truly_meeting"] for r in runs),
            "truly_meeting_but_falsified": sum(r["safety_truly_meeting_but_falsified"]
                                               for r in runs)},
        "last_switch_s": {"min": float(last.min()), "median": float(np.median(last)),
                          "max": float(last.max()), "runs_without_switch": len(runs) - last.size}
        if last.size else {"runs_without_switch": len(runs)},
        "runs": runs,
    }


def simulate(config: dict, context: RunContext) -> ScenarioResult:
    """Both channels, the nominal fixed-gain comparison and the Monte Carlo of the elevation
    mode (seed 0 unless one is given)."""
    seed = 0 if context.seed is None else int(context.seed)
    rng = np.random.default_rng(seed)
    channels = list(config["run"]["channels"])
    sim = config["simulation"]
    dt = float(sim["dt"])
    n_steps = int(round(float(sim["duration"]) / dt))
    results = context.each(
        channels, n_steps,
        lambda channel, tick: simulate_channel(config, channel, rng=rng, solver=context.solver,
                                               progress=tick))
    metrics = {r.channel: channel_metrics(config, r) for r in results}
    nominal = np.asarray(config["unfalsified"]["nominal_theta"], float)
    fixed = [simulate_channel(config, c, rng=np.random.default_rng([seed, 3, i]),
                              solver=context.solver, fixed_theta=nominal)
             for i, c in enumerate(channels)]
    for r, f in zip(results, fixed, strict=True):
        m = metrics[f.channel]
        m["nominal_fixed_run"] = fixed_metrics(f)
        since = m["last_switch_s"] or 0.0  # Fig. 3.45 on a common window, after adaptation
        m["tracking_after_last_switch"] = {"since_s": since,
                                           "unfalsified_rms_rad": rms_error(r, since),
                                           "nominal_fixed_rms_rad": rms_error(f, since)}
    draws = int(config["monte_carlo"]["draws"])
    mc = None
    if draws > 0:
        mc = monte_carlo(config, draws, seed, solver=context.solver,
                         placement=context.placement, quiet=context.quiet)
    arrays = {"t": results[0].t, "channels": np.array(channels)}
    for r in results:
        for key in ("r", "y", "u", "theta_hat"):
            arrays[f"{r.channel}__{key}"] = getattr(r, key)
    events = {r.channel: r.events for r in results}

    def figures(folder):
        from .spacecraft_figures import write_figures

        models = {r.channel: (true_model(config, r.channel), nominal_model(config, r.channel))
                  for r in results}
        write_figures(folder, results, config, models, weights(config), fixed, mc)

    return ScenarioResult(
        summary={"channels": metrics, "monte_carlo": mc},
        trajectories=arrays,
        trajectory_keys=["t", "channels"] + [
            f"<channel>__{k}" for k in ("r", "y", "u", "theta_hat")],
        events=EventTable.from_loop(events, 2), report=report(metrics, mc, dt),
        solvers_answered=answered_solvers(events), figures=figures)


def report(metrics: dict, mc: dict | None, dt: float) -> str:
    """The lines printed after a run, every figure rounded to the digits that mean something."""
    lines = []
    for name, m in metrics.items():
        theta = ", ".join(significant(v, 6) for v in m["final_theta"])
        lines.append(
            f"{name}: switches {m['switches']}, last at {seconds(m['last_switch_s'], dt)}, "
            f"final θ ({theta}), meets spec on the true plant: "
            f"{m['final_meets_spec_on_true_plant']} (nominal: "
            f"{m['nominal_meets_spec_on_true_plant']}); safety: "
            f"{m['safety']['truly_meeting_but_falsified']} of {m['safety']['truly_meeting']} good "
            f"grid controllers falsified ({m['safety_zoom']['truly_meeting_but_falsified']} of "
            f"{m['safety_zoom']['truly_meeting']} on the zoomed grid)")
    if mc is not None:
        last = mc["last_switch_s"]
        last_text = ", ".join([f"{k} {seconds(last[k], dt)}" for k in ("min", "median", "max")
                               if k in last] + [f"{last['runs_without_switch']} runs without one"])
        lines.append(
            f"Monte Carlo ({mc['draws']} draws of the elevation mode): final controller meets the "
            f"spec in {mc['fraction_final_meets_spec']:.0%} (nominal: "
            f"{mc['fraction_nominal_meets_spec']:.0%}); last switch {last_text}; safety: "
            f"{mc['safety_zoom_totals']['truly_meeting_but_falsified']} of "
            f"{mc['safety_zoom_totals']['truly_meeting']} good zoomed-grid controllers falsified "
            "over the draws")
    return "\n".join(lines)


SCENARIO = Scenario(check_config=check_config, simulate=simulate)
