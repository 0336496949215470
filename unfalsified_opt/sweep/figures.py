"""Sweep figures, one per numeric or boolean metric: the metric against the swept value for one
axis (mean over the draws, with their range), a heat map of the mean for two axes, a histogram
over the draws when nothing is swept. Three or more axes get no figure (the table has them)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..scenarios._figures import plt, save


def _numbers(values) -> np.ndarray | None:
    """The values as floats (booleans as 0/1), or None if any is text or a list."""
    out = []
    for v in values:
        if v is None:
            out.append(np.nan)
        elif isinstance(v, bool | np.bool_ | int | float | np.integer | np.floating):
            out.append(float(v))
        else:
            return None
    return np.asarray(out, float)


def _name(metric: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", metric)


def write_figures(sweep, table, folder: Path) -> list[Path]:
    """The figures of ``sweep``'s metrics; the variants count as the first (categorical) axis."""
    from .spec import Axis

    folder.mkdir(parents=True, exist_ok=True)
    ok = table[table["status"] == "ok"]
    axes = ([Axis("variant", tuple(sweep.variants))] if sweep.variants else []) + sweep.axes
    written = []
    for metric in sweep.metrics:
        y = _numbers(ok[metric].tolist())
        if y is None or not np.isfinite(y).any():
            continue
        path = folder / f"{_name(metric)}.png"
        if len(axes) == 0:
            written.append(_histogram(y, metric, sweep, path))
        elif len(axes) == 1:
            written.append(_against_axis(ok, y, metric, axes[0], path))
        elif len(axes) == 2:
            written.append(_heat_map(ok, y, metric, axes, path))
    return written


def _histogram(y, metric, sweep, path):
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    finite = y[np.isfinite(y)]
    ax.hist(finite, bins=min(30, max(5, int(np.sqrt(finite.size)))), color="tab:blue",
            edgecolor="white")
    ax.set_xlabel(metric)
    ax.set_ylabel("draws")
    ax.set_title(f"{sweep.scenario_id}: {finite.size} draws (seed {sweep.seed}), mean "
                 f"{np.mean(finite):.4g}", fontsize=9)
    return save(fig, path)


def _point_means(ok, y):
    points = ok["point"].to_numpy()
    means = {}
    for p in np.unique(points):
        v = y[points == p]
        v = v[np.isfinite(v)]
        if v.size:
            means[int(p)] = (float(np.mean(v)), float(np.min(v)), float(np.max(v)))
    return means


def _against_axis(ok, y, metric, axis, path):
    means = _point_means(ok, y)
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    x_values = list(axis.values)
    numeric_x = _numbers(x_values) is not None
    xs = [x_values[p] if numeric_x else p for p in means]
    mean = np.array([m[0] for m in means.values()])
    low = mean - np.array([m[1] for m in means.values()])
    high = np.array([m[2] for m in means.values()]) - mean
    ax.errorbar(xs, mean, yerr=[low, high], marker="o", capsize=3)
    if numeric_x:
        positive = np.asarray(x_values, float)
        if positive.min() > 0 and positive.max() / positive.min() > 50:
            ax.set_xscale("log")
    else:
        ax.set_xticks(range(len(x_values)), [str(v) for v in x_values], rotation=30,
                      fontsize=7)
    ax.set_xlabel(axis.key)
    ax.set_ylabel(metric if ok["draw"].isna().all() else f"{metric}\n(mean; bars: range)",
                  fontsize=8)
    return save(fig, path)


def _heat_map(ok, y, metric, axes, path):
    first, second = axes
    grid = np.full((len(second.values), len(first.values)), np.nan)
    means = _point_means(ok, y)
    for p, (m, _, _) in means.items():
        i, j = divmod(p, len(second.values))  # itertools.product: the last axis varies fastest
        grid[j, i] = m
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(len(first.values)), [f"{v:.3g}" if isinstance(v, float) else str(v)
                                             for v in first.values], rotation=30, fontsize=7,
                  ha="right")
    ax.set_yticks(range(len(second.values)), [f"{v:.3g}" if isinstance(v, float) else str(v)
                                              for v in second.values], fontsize=7)
    ax.set_xlabel(first.key)
    ax.set_ylabel(second.key)
    fig.colorbar(image, ax=ax, label=f"{metric} (mean)" if not ok["draw"].isna().all()
                 else metric)
    return save(fig, path)
