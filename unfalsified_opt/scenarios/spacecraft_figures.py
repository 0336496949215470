"""Figures of the spacecraft scenario, in the manner of the monograph's Fig. 3.39–3.45."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np  # noqa: E402

from ..plants.spacecraft import frequency_check, frequency_grid  # noqa: E402
from ._figures import plt, save
from .spacecraft_region import region_mask


def write_figures(out_dir: Path, results, config, models, W, fixed=(),
                  monte_carlo=None) -> list[Path]:
    """Figures per channel; ``models[channel]`` is its (true, nominal) plant model and ``W``
    the specification's weights, handed in by the scenario (this module does not import it);
    ``fixed`` are the nominal fixed-controller runs for comparison; ``monte_carlo`` (the
    summary's record) adds its outcome figure."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    nominal_theta = np.asarray(config["unfalsified"]["nominal_theta"], float)
    initial_theta = np.asarray(config["unfalsified"]["initial_theta"], float)
    fixed = {f.channel: f for f in fixed}
    for r in results:
        paths.append(_switching(out_dir / f"switching_{r.channel}.png", r))
        paths.append(_region(out_dir / f"region_{r.channel}.png", r, config))
        final = r.theta_hat[np.flatnonzero(np.isfinite(r.theta_hat[:, 0]))[-1]]
        paths.append(_frequency(out_dir / f"frequency_{r.channel}.png", r.channel,
                                *models[r.channel], W, final, nominal_theta, initial_theta))
        paths.append(_tracking(out_dir / f"tracking_{r.channel}.png", r, fixed.get(r.channel)))
    if monte_carlo is not None and monte_carlo["runs"]:
        paths.append(_monte_carlo(out_dir / "monte_carlo.png", monte_carlo))
    return paths


def _monte_carlo(path, mc):
    """Per draw: the final controller's weighted peaks against the mode frequency, and the
    distribution of the last-switch times."""
    runs = mc["runs"]
    f = np.array([r["mode_frequency_hz"] for r in runs])
    peak = np.array([max(r["final_W1_T_er"], r["final_W2_T_ur"]) for r in runs])
    meets = np.array([r["final_meets_spec"] for r in runs])
    stable = np.array([r["final_stable"] for r in runs])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    ax = axes[0]
    ax.semilogy(f[meets], peak[meets], "go", label="final meets the specification")
    ax.semilogy(f[~meets & stable], peak[~meets & stable], "rs", label="fails (stable)")
    ax.semilogy(f[~stable], peak[~stable], "kx", label="fails (unstable)")
    ax.axhline(1.0, color="0.4", linewidth=0.8)
    ax.set_xlabel("true mode frequency (Hz)")
    ax.set_ylabel("max(|W₁T_er|, |W₂T_ur|), final θ̂")
    ax.set_title(f"{len(runs)} draws: {np.count_nonzero(meets)} meet, "
                 f"{np.count_nonzero(~stable)} unstable")
    ax.legend(fontsize=8)
    last = [r["last_switch_s"] for r in runs if r["last_switch_s"] is not None]
    axes[1].hist(last, bins=min(10, max(len(last), 1)), color="tab:blue")
    axes[1].set_xlabel("time of the last switch (s)")
    axes[1].set_ylabel("draws")
    axes[1].set_title(f"last switch; {len(runs) - len(last)} draws without a switch")
    for ax in axes:
        ax.grid(alpha=0.3)
    return save(fig, path)


def _switching(path, r):
    fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    axes[0].semilogy(r.t, r.theta_hat[:, 0], drawstyle="steps-post")
    axes[1].semilogy(r.t, np.maximum(r.theta_hat[:, 1], 1e-6), drawstyle="steps-post")
    axes[0].set_ylabel("θ̂₁ = 1/C_p")
    axes[1].set_ylabel("θ̂₂ = C_d/C_p (s)")
    axes[1].set_xlabel("t (s)")
    axes[0].set_title(f"{r.channel}: controller switching history")
    for ax in axes:
        ax.grid(alpha=0.3)
    return save(fig, path)


def _region(path, r, config):
    lo = np.asarray(config["unfalsified"]["theta_lower"], float)
    hi = np.asarray(config["unfalsified"]["theta_upper"], float)
    theta1 = np.logspace(math.log10(lo[0]), math.log10(hi[0]), 120)
    theta2 = np.logspace(-3, math.log10(hi[1]), 120)
    end = float(r.t[np.flatnonzero(np.isfinite(r.y))[-1]])
    times = [t for t in (0.1 * end, 0.3 * end, end)]
    fig, axes = plt.subplots(1, len(times), figsize=(12, 4), sharey=True)
    for ax, until in zip(axes, times, strict=True):
        mask = region_mask(r.unfalsified_set, theta1, theta2, until)
        ax.pcolormesh(theta1, theta2, mask.T, cmap="YlOrBr", shading="auto", vmin=0, vmax=1.5)
        k = min(int(until / (r.t[1] - r.t[0])), r.t.size - 1)
        ax.plot(*r.theta_hat[k], "k*", markersize=10, label="θ̂(t)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(f"t = {until:.0f} s: unfalsified (shaded)")
        ax.set_xlabel("θ₁ = 1/C_p")
    axes[0].set_ylabel("θ₂ = C_d/C_p (s)")
    axes[0].legend(fontsize=8, loc="lower right")  # "best" searches the 14,400-cell mesh
    return save(fig, path)


def _frequency(path, channel, model, nominal_model, W, final, nominal_theta, initial_theta):
    omega = frequency_grid(model, 800)
    final_check = frequency_check(model, final, W, omega)
    nominal_check = frequency_check(model, nominal_theta, W, omega)
    initial_check = frequency_check(model, initial_theta, W, omega)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    hz = omega / (2 * math.pi)
    axes[0].loglog(hz, W.w1_inverse_magnitude(omega), "r", label="|W₁⁻¹|")
    axes[0].loglog(hz, final_check["T_er"], "g", label="|T_er| final θ̂")
    axes[0].loglog(hz, nominal_check["T_er"], "k", label="|T_er| nominal θ" +
                   ("" if nominal_check["stable"] else " (closed loop unstable)"))
    axes[0].loglog(hz, initial_check["T_er"], "b--", label="|T_er| initial θ̂(0)")
    axes[1].loglog(hz, W.w2_inverse_magnitude(omega), "r", label="|W₂⁻¹|")
    axes[1].loglog(hz, final_check["T_ur"], "g", label="|T_ur| final θ̂")
    axes[1].loglog(hz, nominal_check["T_ur"], "k", label="|T_ur| nominal θ")
    axes[1].loglog(hz, initial_check["T_ur"], "b--", label="|T_ur| initial θ̂(0)")
    for ax, title in zip(axes, ("error response T_er", "control response T_ur"), strict=True):
        ax.set_xlabel("frequency (Hz)")
        ax.set_title(f"{channel}: {title}, true plant")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    return save(fig, path)


def _tracking(path, r, fixed=None):
    fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    axes[0].plot(r.t, r.r, label="reference")
    axes[0].plot(r.t, r.y, label="measured attitude", linewidth=0.8)
    if fixed is not None:
        axes[1].plot(fixed.t, fixed.r - fixed.y, "g", linewidth=0.8,
                     label="nominal fixed controller")
    axes[1].plot(r.t, r.r - r.y, "b", linewidth=0.8, label="unfalsified")
    axes[1].legend(fontsize=8)
    axes[0].set_ylabel("rad")
    axes[1].set_ylabel("pointing error (rad)")
    axes[1].set_xlabel("t (s)")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"{r.channel}: antenna-mapping slews")
    for ax in axes:
        ax.grid(alpha=0.3)
    return save(fig, path)
