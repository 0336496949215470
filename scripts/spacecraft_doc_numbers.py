"""The derived numbers docs/spacecraft.md quotes from a spacecraft run directory.

    unfalsified-opt run spacecraft --out runs/spacecraft
    python scripts/spacecraft_doc_numbers.py runs/spacecraft      # ≈ 5 s: re-runs the nominal

Prints, from summary.json and trajectory.npz of that run (the configuration and seed are read
from summary.json): per channel the PD gains C_p of the final and the nominal controller, the
closed-loop poles of each on the true plant that are not clearly damped (with the growth time
1/Re p where unstable), the weighted peaks of the nominal, and the RMS and peak torques of the
unfalsified run and of the nominal fixed run (re-simulated exactly as the run does); then the
Monte Carlo: sorted final weighted peaks, unstable final controllers, and each failing draw
with its mode frequency, peaks, the frequency of the W₁ peak and the growth time if unstable.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from unfalsified_opt.plants.spacecraft import ChannelModel, closed_loop, frequency_check, pd_gains
from unfalsified_opt.scenarios.spacecraft import (
    frequency_grid,
    simulate_channel,
    true_model,
    weights,
)

SLOW = 1e-2  # rad/s: poles with a real part above −SLOW are the lightly damped or unstable ones


def _slow_poles(model: ChannelModel, theta) -> str:
    char, _, _ = closed_loop(model, theta)
    poles = [p for p in np.roots(char) if p.real > -SLOW and p.imag >= 0]
    if not poles:
        return "no pole with Re > −0.01"
    parts = []
    for p in poles:
        growth = f", growth time {1.0 / p.real:.0f} s" if p.real > 0 else ""
        parts.append(f"{p.real:.1e} ± {abs(p.imag):.3f}j{growth}")
    return "; ".join(parts)


def _peak_frequency_hz(model: ChannelModel, theta, config: dict) -> float:
    omega = frequency_grid(model)
    check = frequency_check(model, theta, weights(config), omega)
    ratio = check["T_er"] / weights(config).w1_inverse_magnitude(omega)
    return float(omega[np.argmax(ratio)] / (2.0 * np.pi))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    args = parser.parse_args()
    summary = json.loads((args.run_dir / "summary.json").read_text(encoding="utf-8"))
    # a run without --seed used seed 0 (the scenario's default)
    config, seed = summary["parameters"], int(summary["seed"] or 0)
    trajectory = np.load(args.run_dir / "trajectory.npz")
    nominal = np.asarray(config["unfalsified"]["nominal_theta"], float)
    for i, (channel, m) in enumerate(summary["channels"].items()):
        model = true_model(config, channel)
        final = np.asarray(m["final_theta"], float)
        fixed = simulate_channel(config, channel, rng=np.random.default_rng([seed, 3, i]),
                                 fixed_theta=nominal)
        torques = {"unfalsified": trajectory[f"{channel}__u"], "nominal fixed": fixed.u}
        torque_text = "; ".join(
            f"{name} RMS {np.sqrt(np.nanmean(u**2)):.3f}, peak {np.nanmax(np.abs(u)):.2f} N·m"
            for name, u in torques.items())
        print(f"{channel}: C_p final {pd_gains(final)[0]:.2f}, nominal {pd_gains(nominal)[0]:.2f}"
              f"; final poles: {_slow_poles(model, final)}; nominal poles: "
              f"{_slow_poles(model, nominal)}; nominal peaks W1 {m['nominal_peaks']['W1_T_er']:.2f}"
              f", W2 {m['nominal_peaks']['W2_T_ur']:.2f}; torques: {torque_text}")
    mc = summary.get("monte_carlo")
    if not mc:
        print("no Monte Carlo in this run")
        return
    runs = mc["runs"]
    print("Monte Carlo final W1 peaks sorted: "
          + " ".join(f"{v:.2f}" for v in sorted(r["final_W1_T_er"] for r in runs)))
    print("Monte Carlo final W2 peaks sorted: "
          + " ".join(f"{v:.2f}" for v in sorted(r["final_W2_T_ur"] for r in runs)))
    print(f"unstable final controllers: {sum(not r['final_stable'] for r in runs)}/{len(runs)}")
    plant = config["plant"]
    for r in runs:
        if r["final_meets_spec"]:
            continue
        model = ChannelModel(float(plant["inertia"]), r["mode_frequency_hz"],
                             float(plant["modal_fraction"]), float(plant["mode_damping"]))
        theta = np.asarray(r["final_theta"], float)
        print(f"failing draw: mode {r['mode_frequency_hz']:.4f} Hz, W1 {r['final_W1_T_er']:.3f} "
              f"at {_peak_frequency_hz(model, theta, config):.4f} Hz, W2 "
              f"{r['final_W2_T_ur']:.2f}, poles: {_slow_poles(model, theta)}")


if __name__ == "__main__":
    main()
