"""Figures of the robot-arm comparison, in the manner of the monograph's Fig. 3.77–3.79."""

from __future__ import annotations

import math
from pathlib import Path

from ._figures import plt, save

_STYLES = {"ideal": "-", "20Hz": "--", "5Hz": ":"}


def _style(result):
    label = result.case.label.split("_")[-1]
    colour = "tab:blue" if result.case.controller == "unfalsified" else "tab:red"
    width = 1.6 if result.case.controller == "unfalsified" else 0.9
    return dict(color=colour, linestyle=_STYLES.get(label, "-."), linewidth=width,
                label=_legend(result))


def _legend(result):
    bw = result.case.bandwidth_hz
    actuator = "ideal" if math.isinf(bw) else f"{bw:g} Hz"
    name = "unfalsified" if result.case.controller == "unfalsified" else "Slotine–Li"
    suffix = "" if result.diverged_at is None else f" (diverged {result.diverged_at:.2f} s)"
    return f"{name}, {actuator}{suffix}"


def write_figures(out_dir: Path, results) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [_signals(out_dir / "tracking_errors.png", results, "error"),
             _signals(out_dir / "torques.png", results, "torque"),
             _theta(out_dir / "theta.png", results),
             _events(out_dir / "falsifications.png", results)]
    return paths


def _signals(path, results, what):
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for r in results:
        values = (r.q_ref - r.q) if what == "error" else r.u
        for j, ax in enumerate(axes):
            ax.plot(r.t, values[:, j], **_style(r))
    unit = "rad" if what == "error" else "N·m"
    symbol = "q̃" if what == "error" else "u"
    for j, ax in enumerate(axes):
        ax.set_ylabel(f"{symbol}{j + 1} ({unit})")
        ax.grid(alpha=0.3)
        if what == "error":
            ax.set_ylim(-0.5, 0.5)
        else:
            finite = [abs(v) for r in results for v in r.u[:, j] if v == v]
            top = sorted(finite)[int(0.995 * (len(finite) - 1))] if finite else 1.0
            ax.set_ylim(-1.2 * top, 1.2 * top)
    axes[-1].set_xlabel("t (s)")
    axes[0].legend(fontsize=7, ncol=2)
    axes[0].set_title("tracking error q_d − q" if what == "error" else "commanded torque")
    return save(fig, path)


def _theta(path, results):
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    truth_drawn = False
    for r in results:
        for i, ax in enumerate(axes):
            ax.plot(r.t, r.theta_hat[:, i], **_style(r))
            if not truth_drawn:
                ax.plot(r.t, r.theta_true[:, i], color="black", linewidth=0.8,
                        label="true θ" if i == 0 else None)
        truth_drawn = True
    for i, ax in enumerate(axes):
        ax.set_ylabel(f"θ̂{i + 1}")
        ax.grid(alpha=0.3)
        top = max(float(abs(r.theta_true[:, i]).max()) for r in results)
        ax.set_ylim(-0.5 * top, 1.6 * top)
    axes[0].legend(fontsize=7, ncol=2)
    axes[0].set_title("parameter estimates against the true θ (payload switches every 0.5 s)")
    axes[-1].set_xlabel("t (s)")
    return save(fig, path)


def _events(path, results):
    uf = [r for r in results if r.case.controller == "unfalsified"]
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for r in uf:
        sel = [e for e in r.events if e.kind in ("falsified", "relax", "reset", "window")]
        style = _style(r)
        marker = {"-": "o", "--": "s", ":": "^"}.get(style["linestyle"], "x")
        axes[0].plot([e.t for e in sel], [1e3 * e.solve_time_s for e in sel], marker,
                     markersize=3, linestyle="none", label=style["label"])
        axes[1].plot([e.t for e in sel], [e.n_constraints for e in sel], marker, markersize=3,
                     linestyle="none", label=style["label"])
    axes[0].set_ylabel("certified solve (ms)")
    axes[0].set_yscale("log")
    axes[1].set_ylabel("stored rows at event")
    axes[1].set_xlabel("falsification time (s)")
    axes[0].set_title("falsification times and the cost of choosing the next controller")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    return save(fig, path)
