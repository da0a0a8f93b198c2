"""Plots of the dynamics: Fig. 2 (slope runs), drawbar pull, Figs. 3-4 (the traverse)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_slope_trajectories(runs, path: Path, title: str = "") -> Path:
    """Fig. 2 (a, c): rover paths on the slope (rising towards +y), one line per run."""
    fig, ax = plt.subplots(figsize=(6, 6), dpi=110)
    for run in runs:
        s = run.summary
        ax.plot(run.xy[:, 0], run.xy[:, 1], lw=1.2, label=f"{s['soil']} {s['slope_deg']:g} deg")
    ax.plot(0.0, 0.0, "o", color="red", ms=6, label="start")
    ax.set_xlabel("x (across the slope) [m]")
    ax.set_ylabel("y (up the slope) [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title or "Rover trajectories on the slope")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def plot_slope_slip(runs, path: Path, title: str = "") -> Path:
    """Fig. 2 (b, d): mean longitudinal slip of the six wheels against time."""
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    for run in runs:
        s = run.summary
        ax.plot(
            run.t,
            np.clip(run.slip, -1, 1),
            lw=1.0,
            label=f"{s['soil']} {s['slope_deg']:g} deg (max {s['max_slip']:.2f})",
        )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("longitudinal slip [-]")
    ax.set_title(title or "Longitudinal slip")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def plot_drawbar(slip, dp_over_w, sinkage_m, path: Path, title: str = "") -> Path:
    """Drawbar pull over weight and sinkage against slip."""
    fig, ax = plt.subplots(figsize=(6, 4), dpi=110)
    ax.plot(slip, dp_over_w, "b-", label="DP / W")
    ax.set_xlabel("slip [-]")
    ax.set_ylabel("drawbar pull / weight [-]")
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(slip, 1e3 * np.asarray(sinkage_m), "r--", label="sinkage")
    ax2.set_ylabel("sinkage [mm]", color="r")
    ax.set_title(title or "Drawbar pull")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def plot_speed(t, speed_m_s, ref_m_s, path: Path) -> Path:
    """Fig. 4: the rover's speed (and the commanded reference) against time."""
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    ax.plot(t, 3600.0 * np.asarray(speed_m_s), "b-", lw=1.0, label="speed")
    ax.plot(t, 3600.0 * np.asarray(ref_m_s), "k--", lw=0.8, label="reference")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [m/h]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Rover speed")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
