"""Robot-arm scenario (SPEC §3.1, monograph §3.4.5): simulation of one controller × actuator case.

Sample k at t_k = k·dt:
1. the supervisor hands over the θ̂ acting at t_k (a selection made at t_j enters at t_j + delay);
2. the controller computes u_k from the measured q_k, q̇_k;
3. the accelerometer reads q̈_k, the plant's acceleration at t_k with the torque then acting
   (u_k + d for the ideal actuator, the actuator state + d otherwise), so (q, q̇, q̈, u) belong to
   the same instant as the specification requires;
4. the supervisor streams the slabs |Y(q_k, q̇_k, q̈_k)θ − u_k| ≤ d̄ and checks θ̂;
5. RK4 integrates the plant to t_{k+1} with u_k held.
The true θ switches between the light and heavy payload at multiples of the payload period; the
unfalsified controller's data are reset at the same instants (Θ = Θ₀).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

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
from ..controllers.computed_torque import computed_torque_floats
from ..controllers.slotine_li import SlotineLiGains, slotine_li_step_floats
from ..errors import InvalidInputError
from ..loop import Event, Supervisor, SupervisorConfig
from ..outputs import EventTable, answered_solvers
from ..plants.two_link_arm import ArmParameters, forward_dynamics, regressor
from ..select.rules import make_rule
from ..sets.halfspace import HalfspaceSet
from ..sim import rk4_step_floats
from .base import RunContext, Scenario, ScenarioResult

CONTROLLERS = ("unfalsified", "slotine_li")


_JOINTS = Vector(FINITE, 2)
_MASS = POSITIVE

SCHEMA = {
    "simulation.duration": POSITIVE,
    "simulation.dt": POSITIVE,
    "simulation.rk4_substeps": COUNT,
    "simulation.divergence_error": Number(low=0.0, low_open=True, allow_inf=True),
    "plant.m1": _MASS, "plant.l1": POSITIVE, "plant.I1": NON_NEGATIVE,
    "plant.lc1": FINITE, "plant.lce": FINITE, "plant.delta_e_deg": FINITE,
    "plant.light_me": _MASS, "plant.light_Ie": NON_NEGATIVE,
    "plant.heavy_me": _MASS, "plant.heavy_Ie": NON_NEGATIVE,
    "plant.payload_period": POSITIVE,
    "plant.q0": _JOINTS, "plant.qdot0": _JOINTS,
    "plant.disturbance_amplitude": _JOINTS, "plant.disturbance_frequency_hz": _JOINTS,
    "trajectory.amplitude_deg": _JOINTS, "trajectory.frequency_hz": NON_NEGATIVE,
    # signs are checked by cases_from_config, whose message names the bandwidths
    "actuator.bandwidths_hz": Vector(Number(allow_inf=True)),
    "unfalsified.lambda": POSITIVE,
    "unfalsified.theta0": Vector(FINITE, 4),
    "unfalsified.box_half_width": POSITIVE,
    "unfalsified.d_bar": Vector(NON_NEGATIVE, 2),
    "unfalsified.delay": NON_NEGATIVE,
    "unfalsified.reset_period": POSITIVE,
    "unfalsified.selection": Choice(("chebyshev", "deep_projection", "projection")),
    "unfalsified.depth_fraction": Number(low=0.0, high=1.0),
    "unfalsified.empty_policy": Choice(("relax", "window", "reset", "keep", "raise")),
    "unfalsified.window": POSITIVE,
    "unfalsified.relax_margin": NON_NEGATIVE,
    "unfalsified.relax_selection": Choice(("rule", "least_level")),
    "unfalsified.prior": Choice(("none", "inertia")),
    "slotine_li.kd": POSITIVE, "slotine_li.lambda": POSITIVE,
    "slotine_li.gamma": Vector(POSITIVE, 4), "slotine_li.theta0": Vector(FINITE, 4),
    "run.controllers": Subset(("unfalsified", "slotine_li")),
}
"""Every value of scenarios/robot-arm.toml and what it must be (checked before a run)."""


def check_config(config: dict) -> None:
    """Refuse a configuration the simulation cannot run (InvalidInputError naming the key)."""
    check_values(config, SCHEMA)
    dt = config["simulation"]["dt"]
    check_steps(config["simulation"]["duration"], dt, config["simulation"]["rk4_substeps"])
    for key, value in (("simulation.duration", config["simulation"]["duration"]),
                       ("plant.payload_period", config["plant"]["payload_period"]),
                       ("unfalsified.reset_period", config["unfalsified"]["reset_period"])):
        if round(value / dt) < 1:
            raise InvalidInputError(f"{key} = {value:g} is shorter than one sample "
                                    f"(simulation.dt = {dt:g})")
    cases_from_config(config)


@dataclass(frozen=True)
class ArmCase:
    controller: str
    bandwidth_hz: float

    @property
    def tau(self) -> float:
        return 0.0 if math.isinf(self.bandwidth_hz) else 1.0 / (2.0 * math.pi * self.bandwidth_hz)

    @property
    def label(self) -> str:
        bw = "ideal" if math.isinf(self.bandwidth_hz) else f"{self.bandwidth_hz:g}Hz"
        return f"{self.controller}_{bw}"


@dataclass
class CaseResult:
    case: ArmCase
    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray
    u: np.ndarray
    theta_hat: np.ndarray
    theta_true: np.ndarray
    diverged_at: float | None
    wall_time: float
    events: list[Event] = field(default_factory=list)


def payload_thetas(plant: dict) -> tuple[np.ndarray, np.ndarray]:
    common = {k: float(plant[k]) for k in ("m1", "l1", "I1", "lc1", "lce", "delta_e_deg")}
    light = ArmParameters(me=float(plant["light_me"]), Ie=float(plant["light_Ie"]), **common)
    heavy = ArmParameters(me=float(plant["heavy_me"]), Ie=float(plant["heavy_Ie"]), **common)
    return light.theta(), heavy.theta()


def inertia_prior_rows(facets: int = 8, ratio: float = 1.5, floor: float = 0.01):
    """A polyhedral inner approximation of H(θ,q) ≻ 0 ∀q, as rows G θ ≤ h.

    H ≻ 0 ∀q ⇔ θ₂ > 0 and ‖(θ₃, θ₄)‖² < θ₂(θ₁ − θ₂) (a rotated second-order cone). Since
    √(xy) ≥ min(αx, y/α) for any α > 0, the cone contains
    {‖(θ₃,θ₄)‖ ≤ min(αθ₂, (θ₁ − θ₂)/α)}; the Euclidean norm is bounded by the facets of a
    circumscribed polygon, n_kᵀ(θ₃,θ₄) ≤ cos(π/K)·(…). α = ``ratio`` is the assumed ratio
    √((θ₁ − θ₂)/θ₂), 1.5 for this arm's geometry whatever the payload. The floors
    θ₂ ≥ ``floor`` and θ₁ − θ₂ ≥ ``floor`` (kg·m²) make the inequality strict: H ≻ 0, not ⪰.
    """
    rows = [[0.0, -1.0, 0.0, 0.0], [-1.0, 1.0, 0.0, 0.0]]
    rhs = [-floor, -floor]
    shrink = math.cos(math.pi / facets)
    for k in range(facets):
        phi = 2.0 * math.pi * k / facets
        c, s = math.cos(phi), math.sin(phi)
        rows.append([0.0, -shrink * ratio, c, s])  # n·(θ₃,θ₄) ≤ cos(π/K) α θ₂
        rows.append([-shrink / ratio, shrink / ratio, c, s])  # ≤ cos(π/K)(θ₁ − θ₂)/α
        rhs += [0.0, 0.0]
    return np.array(rows), np.array(rhs)


def _rule(cfg: dict, solver):
    if cfg["selection"] == "deep_projection":
        return make_rule("deep_projection", solver, depth=float(cfg["depth_fraction"]))
    return make_rule(cfg["selection"], solver)


def simulate_case(config: dict, case: ArmCase, *, solver: str | None = None,
                  progress=None, wrap_rule=None) -> CaseResult:
    """Run one controller × actuator case. ``progress(k)`` is called every 100 samples;
    ``wrap_rule(rule)`` may wrap the configured selection rule (e.g. to record events)."""
    started = time.perf_counter()
    check_config(config)
    sim, plant, traj = config["simulation"], config["plant"], config["trajectory"]
    dt = float(sim["dt"])
    n_steps = int(round(float(sim["duration"]) / dt))
    substeps = int(sim["rk4_substeps"])
    period_steps = int(round(float(plant["payload_period"]) / dt))
    light, heavy = payload_thetas(plant)
    amp_d = [float(v) for v in plant["disturbance_amplitude"]]
    w_d = [2.0 * math.pi * float(v) for v in plant["disturbance_frequency_hz"]]
    amp_q = np.radians(np.asarray(traj["amplitude_deg"], dtype=float))
    w_q = 2.0 * math.pi * float(traj["frequency_hz"])
    tau = case.tau
    limit = float(sim["divergence_error"])

    # The per-sample work runs on Python floats (state, θ, torques): NumPy's fixed cost per call
    # on 2- and 6-element arrays was most of the plant's and the controller's time.
    def rhs(t, x, u, theta):
        """Plant and actuator: x = (q, q̇, actuator output); pure, evaluated at RK4 stages."""
        d0 = amp_d[0] * math.sin(w_d[0] * t)
        d1 = amp_d[1] * math.sin(w_d[1] * t)
        if tau > 0.0:
            torque = (x[4] + d0, x[5] + d1)
            dua0, dua1 = (u[0] - x[4]) / tau, (u[1] - x[5]) / tau
        else:
            torque = (u[0] + d0, u[1] + d1)
            dua0 = dua1 = 0.0
        qdd0, qdd1 = forward_dynamics(theta, x[0:2], x[2:4], torque)
        return x[2], x[3], qdd0, qdd1, dua0, dua1

    x = [*(float(v) for v in plant["q0"]), *(float(v) for v in plant["qdot0"]), 0.0, 0.0]
    t_grid = np.arange(n_steps) * dt
    # one row per sample, (q, u, θ̂), written with one assignment; NaN after a divergence
    log = np.full((n_steps, 8), np.nan)
    q_ref = amp_q[:, None] * (1.0 - np.cos(w_q * t_grid))[None, :]
    qdot_ref = amp_q[:, None] * w_q * np.sin(w_q * t_grid)[None, :]
    qddot_ref = amp_q[:, None] * w_q * w_q * np.cos(w_q * t_grid)[None, :]
    qref_log = np.ascontiguousarray(q_ref.T)
    heavy_now = (np.arange(n_steps) // period_steps) % 2 == 1
    true_log = np.where(heavy_now[:, None], heavy, light)
    light_f, heavy_f = light.tolist(), heavy.tolist()
    ref_q, ref_qd, ref_qdd = q_ref.T.tolist(), qdot_ref.T.tolist(), qddot_ref.T.tolist()
    ref_q.append(ref_q[-1])  # the error after the last step is measured against the last q_d

    supervisor = None
    if case.controller == "unfalsified":
        cfg = config["unfalsified"]
        lam = float(cfg["lambda"])
        half = float(cfg["box_half_width"])
        S = HalfspaceSet.box(-half * np.ones(4), half * np.ones(4), capacity=4096)
        if cfg["prior"] == "inertia":
            G, h = inertia_prior_rows()
            S.add_halfspaces(G, h, prior=True)
        elif cfg["prior"] != "none":
            raise InvalidInputError(f"unknown prior {cfg['prior']!r}; use 'none' or 'inertia'")
        supervisor = Supervisor(S, np.asarray(cfg["theta0"], dtype=float), SupervisorConfig(
            rule=_rule(cfg, solver) if wrap_rule is None else wrap_rule(_rule(cfg, solver)),
            empty_policy=cfg["empty_policy"],
            delay=float(cfg["delay"]), relax_margin=float(cfg["relax_margin"]),
            relax_selection=cfg["relax_selection"], window=float(cfg["window"])))
        reset_steps = int(round(float(cfg["reset_period"]) / dt))
        d_bar = np.asarray(cfg["d_bar"], dtype=float)
        tags = np.array([0, 1])
        acting, theta_hat = None, None
    elif case.controller == "slotine_li":
        cfg = config["slotine_li"]
        gains = SlotineLiGains(kd=float(cfg["kd"]), lam=float(cfg["lambda"]),
                               gamma=tuple(float(g) for g in cfg["gamma"]))
        theta_hat = tuple(float(v) for v in cfg["theta0"])
    else:
        raise InvalidInputError(f"unknown controller {case.controller!r}; choose {CONTROLLERS}")

    diverged_at = None
    for k in range(n_steps):
        t = k * dt
        theta_true = heavy_f if (k // period_steps) % 2 else light_f
        q, qdot = x[0:2], x[2:4]
        if supervisor is not None:
            if k > 0 and k % reset_steps == 0:
                supervisor.reset_data(t)
            active = supervisor.active_theta(t)
            if active is not acting:
                acting, theta_hat = active, active.tolist()
            u = computed_torque_floats(theta_hat, q, qdot, ref_q[k], ref_qd[k], ref_qdd[k],
                                       lam)
            # the accelerometer: the plant's q̈ at t_k with the torque acting at t_k
            qddot = rhs(t, x, u, theta_true)[2:4]
            supervisor.observe_slabs(t, regressor(q, qdot, qddot), np.array(u), d_bar,
                                     tag=tags)
            log[k] = (*q, *u, *theta_hat)
        else:
            u, theta_next = slotine_li_step_floats(gains, theta_hat, q, qdot, ref_q[k],
                                                   ref_qd[k], ref_qdd[k], dt)
            log[k] = (*q, *u, *theta_hat)
            theta_hat = theta_next
        x = rk4_step_floats(rhs, t, x, u, theta_true, dt, substeps)
        reached = ref_q[k + 1]
        if not (abs(x[0] - reached[0]) <= limit and abs(x[1] - reached[1]) <= limit
                and all(map(math.isfinite, x))):
            diverged_at = t + dt
            break
        if progress is not None and k % 100 == 0:
            progress(k)
    q_log, u_log, th_log = (np.ascontiguousarray(log[:, cols]) for cols in
                            (slice(0, 2), slice(2, 4), slice(4, 8)))
    events = supervisor.events if supervisor is not None else []
    return CaseResult(case, t_grid, q_log, qref_log, u_log, th_log, true_log, diverged_at,
                      time.perf_counter() - started, events)


SELECTION_KINDS = ("falsified", "relax", "reset", "window")


def case_metrics(result: CaseResult, config: dict) -> dict:
    """Headline numbers of one case (the table of docs/robot-arm.md)."""
    dt = float(config["simulation"]["dt"])
    period = float(config["plant"]["payload_period"])
    ran = np.isfinite(result.q[:, 0])
    error = result.q_ref[ran] - result.q[ran]
    u = result.u[ran]
    metrics = {
        "controller": result.case.controller,
        "actuator_bandwidth_hz": result.case.bandwidth_hz,
        "tau_s": result.case.tau,
        "bounded": result.diverged_at is None,
        "diverged_at_s": result.diverged_at,
        "rms_error_rad": np.sqrt(np.mean(error**2, axis=0)).tolist(),
        "max_error_rad": np.max(np.abs(error), axis=0).tolist(),
        "rms_torque_nm": np.sqrt(np.mean(u**2, axis=0)).tolist(),
        "max_torque_nm": np.max(np.abs(u), axis=0).tolist(),
        "wall_time_s": result.wall_time,
        "theta_settle_time_s": theta_settle_time(result, period, dt),
    }
    if result.case.controller == "unfalsified":
        metrics.update(event_metrics(result.events, float(config["simulation"]["duration"]),
                                     period))
    return metrics


def theta_settle_time(result: CaseResult, period: float, dt: float, band: float = 0.05):
    """Median over payload intervals of the time after the switch from which θ̂ stays within
    ``band`` (relative, every component) of the true θ; None if it never does in some
    interval. A crisp square wave settles in milliseconds; a sluggish estimate never."""
    steps = int(round(period / dt))
    rel = np.max(np.abs(result.theta_hat - result.theta_true) / np.abs(result.theta_true), axis=1)
    times = []
    for start in range(0, rel.shape[0], steps):
        chunk = rel[start:start + steps]
        if chunk.size < steps or not np.all(np.isfinite(chunk)):
            continue
        outside = np.flatnonzero(chunk > band)
        if outside.size and outside[-1] == steps - 1:
            return None
        times.append(0.0 if outside.size == 0 else (outside[-1] + 1) * dt)
    return float(np.median(times)) if times else None


def event_metrics(events: list[Event], duration: float, period: float) -> dict:
    falsifications = [e for e in events if e.kind in ("falsified", "empty")]
    selections = [e for e in events if e.kind in SELECTION_KINDS]
    n_intervals = int(round(duration / period))
    per_interval = np.zeros(max(n_intervals, 1), dtype=int)
    for e in falsifications:
        per_interval[min(int(e.t // period), per_interval.size - 1)] += 1
    solve_ms = np.array([e.solve_time_s for e in selections]) * 1e3
    rows = np.array([e.n_constraints for e in selections])
    kinds = {k: sum(1 for e in events if e.kind == k) for k in
             ("falsified", "empty", "relax", "window", "reset", "retighten", "keep",
              "selection_failed")}
    return {
        "falsifications": len(falsifications),
        "falsifications_per_interval": {
            "min": int(per_interval.min()), "median": float(np.median(per_interval)),
            "max": int(per_interval.max()), "all": per_interval.tolist()},
        "event_solve_ms": {
            "median": float(np.median(solve_ms)) if solve_ms.size else None,
            "max": float(np.max(solve_ms)) if solve_ms.size else None},
        "rows_at_events": {
            "median": float(np.median(rows)) if rows.size else None,
            "max": int(np.max(rows)) if rows.size else None},
        "max_level": max((e.level for e in events), default=1.0),
        "event_counts": kinds,
    }


def cases_from_config(config: dict) -> list[ArmCase]:
    controllers = list(config["run"]["controllers"])
    for c in controllers:
        if c not in CONTROLLERS:
            raise InvalidInputError(f"unknown controller {c!r} in run.controllers; "
                                    f"choose from {CONTROLLERS}")
    bandwidths = [float(b) for b in config["actuator"]["bandwidths_hz"]]
    for b in bandwidths:
        if not b > 0:
            raise InvalidInputError(f"actuator bandwidths must be positive (inf = ideal), got {b}")
    return [ArmCase(c, b) for c in controllers for b in bandwidths]


def trajectory_arrays(results: list[CaseResult]) -> dict[str, np.ndarray]:
    """trajectory.npz: ``t``, ``cases`` (labels), and ``<label>__<key>`` per case."""
    arrays = {"t": results[0].t, "cases": np.array([r.case.label for r in results])}
    for r in results:
        for key in ("q", "q_ref", "u", "theta_hat", "theta_true"):
            arrays[f"{r.case.label}__{key}"] = getattr(r, key)
    return arrays


def format_table(metrics: list[dict]) -> str:
    """Markdown table of the comparison."""
    head = ("| controller | actuator | bounded | RMS error q1, q2 (rad) | max error q1, q2 (rad) "
            "| RMS torque u1, u2 (N·m) | falsifications / 0.5 s min/med/max "
            "| event solve median / max (ms) | rows at events median / max |")
    lines = [head, "|" + "---|" * 9]
    for m in metrics:
        bw = m["actuator_bandwidth_hz"]
        actuator = "ideal" if math.isinf(bw) else f"{bw:g} Hz"
        bounded = "yes" if m["bounded"] else f"diverged at {m['diverged_at_s']:.3f} s"
        pair = lambda v, f="{:.4f}": ", ".join(f.format(x) for x in v)  # noqa: E731
        if m["controller"] == "unfalsified":
            f = m["falsifications_per_interval"]
            s, rows = m["event_solve_ms"], m["rows_at_events"]
            events = f"{f['min']} / {f['median']:g} / {f['max']}"
            solve = ("–" if s["median"] is None else f"{s['median']:.2f} / {s['max']:.2f}")
            rows_txt = ("–" if rows["median"] is None else f"{rows['median']:g} / {rows['max']}")
        else:
            events = solve = rows_txt = "–"
        lines.append(f"| {m['controller']} | {actuator} | {bounded} | {pair(m['rms_error_rad'])} "
                     f"| {pair(m['max_error_rad'])} | {pair(m['rms_torque_nm'], '{:.1f}')} "
                     f"| {events} | {solve} | {rows_txt} |")
    return "\n".join(lines)


def simulate(config: dict, context: RunContext) -> ScenarioResult:
    """Every controller × actuator case (the scenario has no random element; the seed is only
    recorded)."""
    cases = cases_from_config(config)
    sim = config["simulation"]
    n_steps = int(round(float(sim["duration"]) / float(sim["dt"])))
    results = context.each(
        cases, n_steps,
        lambda case, tick: simulate_case(config, case, solver=context.solver, progress=tick))
    metrics = {r.case.label: case_metrics(r, config) for r in results}
    table = format_table(list(metrics.values()))
    events = {r.case.label: r.events for r in results}

    def figures(folder):
        from .robot_arm_figures import write_figures

        write_figures(folder, results)

    return ScenarioResult(
        summary={"cases": metrics, "table_markdown": table},
        trajectories=trajectory_arrays(results),
        trajectory_keys=["t", "cases"] + [
            f"<case>__{k}" for k in ("q", "q_ref", "u", "theta_hat", "theta_true")],
        events=EventTable.from_loop(events, 4), report=table,
        solvers_answered=answered_solvers(events), figures=figures)


SCENARIO = Scenario(check_config=check_config, simulate=simulate)
