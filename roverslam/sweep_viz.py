"""Sweep plots: position error against distance travelled, over every seed of a sweep.

Each variant in its colour from slam/colors.py (the same as in bench's figures). The errors
are origin-aligned, so zero at the start by construction: values below slam/viz.py's
``FLOOR_M`` are left out (not drawn, not interpolated), so the log axis is not spent on
1e-16 and no line dives from the first sample to it."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from roverslam.slam.colors import variant_style  # noqa: E402
from roverslam.slam.viz import FLOOR_M  # noqa: E402


def plot_error_vs_distance(
    series: dict[str, list[tuple[np.ndarray, np.ndarray]]], path: Path, grid_points: int = 200
) -> Path:
    """Per variant: each run thin, the median over runs thick, the 5-95 % band shaded, on a
    common distance grid (runs interpolated, each only over the distance it covered, from
    its first error at or above ``FLOOR_M``)."""
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    n_runs = 0
    for variant, runs in sorted(series.items()):
        style = variant_style(variant)
        kept = [_above(d, e) for d, e in runs]
        kept = [(d, e) for d, e in kept if len(d) >= 2]
        if not kept:
            continue
        n_runs = max(n_runs, len(runs))
        start = min(float(d[0]) for d, _ in kept)
        grid = np.linspace(start, max(float(d[-1]) for d, _ in kept), grid_points)
        stack = np.full((len(kept), grid_points), np.nan)
        for j, (d, e) in enumerate(kept):
            ax.plot(d, e, color=style["color"], lw=0.5, alpha=0.25)
            inside = (grid >= d[0]) & (grid <= d[-1])
            stack[j, inside] = np.interp(grid[inside], d, e)
        counted = np.isfinite(stack).sum(axis=0) > 0
        with np.errstate(all="ignore"):
            med = np.nanmedian(stack[:, counted], axis=0)
            lo, hi = np.nanpercentile(stack[:, counted], [5, 95], axis=0)
        ax.fill_between(grid[counted], lo, hi, color=style["color"], alpha=0.15, lw=0)
        ax.plot(grid[counted], med, lw=2, label=f"{variant} (median of {len(runs)})", **style)
    ax.set_xlabel("distance travelled [m]")
    ax.set_ylabel("position error, origin-aligned [m]")
    ax.set_title(f"Position error against distance travelled ({n_runs} runs per variant)")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _above(d: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The samples of one run whose error is finite and at least ``FLOOR_M``."""
    d, e = np.asarray(d, float), np.asarray(e, float)
    ok = np.isfinite(d) & np.isfinite(e) & (e >= FLOOR_M)
    return d[ok], e[ok]


def plot_anees(consistency: dict[str, dict], path: Path) -> Path:
    """Per variant, the Monte Carlo ANEES of the pose against the epoch, with its 95 % band."""
    names = [n for n, c in consistency.items() if "anees_pose" in c]
    fig, axes = plt.subplots(
        len(names) or 1, 1, figsize=(8, 2.2 * max(len(names), 1)), squeeze=False, sharex=True
    )
    for ax, name in zip(axes[:, 0], names, strict=False):
        c = consistency[name]["anees_pose"]
        k = np.arange(len(c["mean"]))
        ax.fill_between(k, c["lo"], c["hi"], color="C2", alpha=0.25, lw=0, label="95 % band")
        ax.plot(k, c["mean"], lw=1.0, label="ANEES (pose, 3 dof)", **variant_style(name))
        ax.set_yscale("log")
        ax.set_ylabel(name, fontsize=8)
        ax.set_title(
            f"{name}: {100 * c['fraction_inside']:.0f} % of epochs inside, "
            f"over {consistency[name]['runs']} runs",
            fontsize=8,
        )
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper left")
    axes[-1, 0].set_xlabel("epoch")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
