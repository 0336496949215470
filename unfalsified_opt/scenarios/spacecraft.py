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

from ..errors import InvalidInputError
from ..loop import Event, Supervisor, SupervisorConfig
from ..plants.spacecraft import ChannelModel, Weights, frequency_check, frequency_grid
from ..select.rules import make_rule
from ..signals import DiscreteFilter, RunningGram, discretize

CHANNELS = ("azimuth", "elevation")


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
    """Cuts: hold, cosine-profiled slew to +A, hold, slew to −A, ... (antenna mapping)."""
    ref = config["reference"]
    amplitude = float(ref["amplitude"][CHANNELS.index(channel)])
    slew, hold = float(ref["slew_time"]), float(ref["hold_time"])
    period = slew + hold
    k = np.floor(t / period)
    phase = np.clip((t - k * period - hold) / slew, 0.0, 1.0)
    start = np.where(k == 0, 0.0, amplitude * (-1.0) ** (k + 1))
    end = amplitude * (-1.0) ** k
    return start + (end - start) * 0.5 * (1.0 - np.cos(math.pi * phase))


def spec_constraints(gram: np.ndarray, margin: float = 0.0):
    """(A, B, C) of the two constraints from the running Gram of v = (ξ₁, ξ₂, ψ₁, ψ₂, y, z).

    ``margin`` (rad²·s) is added to ‖r̃‖²: the noise floor below which the data cannot tell a
    good controller from a bad one (SPEC §3.2: "with noise, state the margin used")."""
    Xi, Psi = gram[0:2, 0:2], gram[2:4, 2:4]
    p, Y, Z = gram[2:4, 4], gram[4, 4], gram[5, 5]
    A = np.stack([Xi - Psi, -Psi])
    B = np.stack([p, p])
    C = np.array([-Y - margin, Z - Y - margin])
    return A, B, C


def simulate_channel(config: dict, channel: str, *, rng: np.random.Generator, solver=None,
                     progress=None, wrap_rule=None) -> ChannelResult:
    """Run one channel; ``wrap_rule(rule)`` may wrap the selection rule (e.g. to record)."""
    from ..sets.quadratic import QuadraticSet

    started = time.perf_counter()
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
    w1 = DiscreteFilter(W.w1(), dt, channels=2)
    w2 = DiscreteFilter(W.w2(), dt, channels=1)
    gram = RunningGram(6, dt)
    S = QuadraticSet.box(np.asarray(cfg["theta_lower"], float),
                         np.asarray(cfg["theta_upper"], float),
                         scale=np.asarray(cfg["theta_scale"], float), capacity=2 * n_steps + 16)
    selections = {"deepest": "deepest", "projection": "quadratic_projection"}
    if cfg["selection"] not in selections:
        raise InvalidInputError(f"spacecraft selection must be one of {sorted(selections)}")
    rule = make_rule(selections[cfg["selection"]], solver)
    supervisor = Supervisor(S, np.asarray(cfg["nominal_theta"], float), SupervisorConfig(
        rule=rule if wrap_rule is None else wrap_rule(rule), empty_policy=cfg["empty_policy"]))
    margin = float(cfg["energy_margin"])
    t_grid = np.arange(n_steps) * dt
    r = reference(config, channel, t_grid)
    noise_y = float(plant["position_noise"]) * rng.standard_normal(n_steps)
    noise_v = float(plant["rate_noise"]) * rng.standard_normal(n_steps)
    quantum = float(plant["quantisation"])
    x = np.zeros(A.shape[0])
    y_log = np.full(n_steps, np.nan)
    u_log = np.full(n_steps, np.nan)
    th_log = np.full((n_steps, 2), np.nan)
    tags = np.array([0, 1])
    diverged_at = None
    for k in range(n_steps):
        t = t_grid[k]
        angle, rate = C @ x
        y = angle + noise_y[k]
        if quantum > 0:
            y = quantum * np.round(y / quantum)
        ydot = rate + noise_v[k]
        theta = supervisor.active_theta(t)
        u = (r[k] - y) / theta[0] - (theta[1] / theta[0]) * ydot
        xi = w1.step([u, ydot])
        z = w2.step([u])[0]
        statistics = gram.add([xi[0], xi[1], u, ydot, y, z])
        supervisor.observe_quadratic(t, *spec_constraints(statistics, margin), tag=tags)
        y_log[k], u_log[k], th_log[k] = y, u, theta
        x = Ad @ x + Bd[:, 0] * u
        if not (np.isfinite(x).all() and abs(angle - r[k]) <= float(sim["divergence_error"])):
            diverged_at = float(t)
            break
        if progress is not None and k % 100 == 0:
            progress(k)
    return ChannelResult(channel, t_grid, r, y_log, u_log, th_log, diverged_at,
                         time.perf_counter() - started, S, supervisor.events)


def safety_grid(config: dict, channel: str, S, n1: int = 40, n2: int = 40, n_freq: int = 800):
    """Grid θ over Θ₀ (log-spaced θ₁ and θ₂ > 0) on the true plant: the controllers that truly
    meet the specification, and how many of them the data falsified."""
    cfg = config["unfalsified"]
    lo, hi = np.asarray(cfg["theta_lower"], float), np.asarray(cfg["theta_upper"], float)
    th1 = np.logspace(math.log10(lo[0]), math.log10(hi[0]), n1)
    th2 = np.logspace(-3, math.log10(hi[1]), n2)
    model, W = true_model(config, channel), weights(config)
    omega = frequency_grid(model, n_freq)
    good, falsified = [], []
    for a in th1:
        for b in th2:
            theta = np.array([a, b])
            if frequency_check(model, theta, W, omega)["meets"]:
                good.append(theta)
                if not S.contains(theta):
                    falsified.append(theta)
    return {"grid": [n1, n2], "n_frequencies": int(omega.size), "truly_meeting": len(good),
            "truly_meeting_but_falsified": len(falsified),
            "falsified_examples": [t.tolist() for t in falsified[:5]]}


def channel_metrics(config: dict, result: ChannelResult, *, grid: bool = True) -> dict:
    switches = [e for e in result.events if e.kind in ("falsified", "reset")]
    model, W = true_model(config, result.channel), weights(config)
    omega = np.logspace(-5, 1.5, 500)
    final = result.theta_hat[np.flatnonzero(np.isfinite(result.theta_hat[:, 0]))[-1]]
    nominal = np.asarray(config["unfalsified"]["nominal_theta"], float)
    check_final = frequency_check(model, final, W, frequency_grid(model))
    check_nominal = frequency_check(model, nominal, W, frequency_grid(model))
    check_final_500 = frequency_check(model, final, W, omega)
    solve_ms = np.array([e.solve_time_s for e in switches]) * 1e3
    ran = np.isfinite(result.y)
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
        "rms_pointing_error_rad": float(np.sqrt(np.mean((result.r[ran] - result.y[ran]) ** 2))),
        "event_solve_ms": {"median": float(np.median(solve_ms)) if solve_ms.size else None,
                           "max": float(np.max(solve_ms)) if solve_ms.size else None},
        "constraints_stored": int(result.unfalsified_set.n_constraints),
        "wall_time_s": result.wall_time,
    }
    if grid:
        out["safety"] = safety_grid(config, result.channel, result.unfalsified_set)
    return out


def run(config: dict, out_dir, *, solver=None, seed: int | None = None, plot: bool = True,
        quiet: bool = False) -> dict:
    """Run both channels, write the outputs of SPEC §4.3, return the summary."""
    from pathlib import Path

    from ..outputs import versions, write_events, write_summary, write_trajectory
    from ..progress import run_with_progress

    started = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    seed = 0 if seed is None else int(seed)
    rng = np.random.default_rng(seed)
    channels = list(config["run"]["channels"])
    sim = config["simulation"]
    n_steps = int(round(float(sim["duration"]) / float(sim["dt"])))
    results = run_with_progress(
        channels, n_steps, "spacecraft", not quiet,
        lambda channel, tick: simulate_channel(config, channel, rng=rng, solver=solver,
                                               progress=tick))
    metrics = {r.channel: channel_metrics(config, r) for r in results}
    arrays = {"t": results[0].t, "channels": np.array(channels)}
    for r in results:
        for key in ("r", "y", "u", "theta_hat"):
            arrays[f"{r.channel}__{key}"] = getattr(r, key)
    write_trajectory(out_dir, arrays)
    write_events(out_dir, {r.channel: r.events for r in results}, 2)
    if plot:
        from .spacecraft_figures import write_figures

        write_figures(out_dir / "figures", results, config)
    summary = {"scenario": "spacecraft", "parameters": config, "seed": seed,
               "solver": solver or "default", "versions": versions(),
               "wall_time_s": time.perf_counter() - started, "channels": metrics,
               "outputs": {"trajectory_keys": ["t", "channels"] + [
                   f"<channel>__{k}" for k in ("r", "y", "u", "theta_hat")]}}
    write_summary(out_dir, summary)
    if not quiet:
        for name, m in metrics.items():
            print(f"{name}: switches {m['switches']}, last at {m['last_switch_s']} s, final θ "
                  f"{np.round(m['final_theta'], 6).tolist()}, meets spec on the true plant: "
                  f"{m['final_meets_spec_on_true_plant']} (nominal: "
                  f"{m['nominal_meets_spec_on_true_plant']}); safety: "
                  f"{m['safety']['truly_meeting_but_falsified']} of "
                  f"{m['safety']['truly_meeting']} good grid controllers falsified")
        print(f"wrote {out_dir}/summary.json, trajectory.npz, events.csv"
              + (", figures/*.png" if plot else ""))
    return summary
