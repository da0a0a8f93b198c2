"""Plots of the simulator's truth (matplotlib, Agg backend; imported only where plots are made)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PatchCollection  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402
from roverslam.datasets.records import Site  # noqa: E402


def plot_site_top_view(
    site: Site,
    path: Path,
    start: tuple[float, float] | None = None,
    target: tuple[float, float] | None = None,
    trajectory_xy: np.ndarray | None = None,
    title: str = "Site: terrain height and rocks",
) -> Path:
    """Top view: shaded heights, rocks to scale, start (red), target (green), straight line."""
    hf = site.heightfield
    x0, x1, y0, y1 = site.extent
    fig, ax = plt.subplots(figsize=(7, 7), dpi=120)
    im = ax.imshow(hf.heights, origin="lower", extent=(x0, x1, y0, y1), cmap="copper")
    fig.colorbar(im, ax=ax, shrink=0.75, label="height [m]")
    circles = [Circle((r.centre[0], r.centre[1]), r.radius) for r in site.rocks]
    ax.add_collection(PatchCollection(circles, facecolor="black", edgecolor="white", lw=0.3))
    if site.rocks:  # rocks are small at site scale: mark each one as well
        c = site.rock_centres
        ax.scatter(c[:, 0], c[:, 1], s=6, c="black", marker="o", lw=0, label="rocks")
    if start is not None and target is not None:
        ax.plot([start[0], target[0]], [start[1], target[1]], "m--", lw=1, label="straight line")
    if trajectory_xy is not None:
        ax.plot(trajectory_xy[:, 0], trajectory_xy[:, 1], "b-", lw=1.2, label="trajectory")
    if start is not None:
        ax.plot(*start, "o", color="red", ms=7, label="start")
    if target is not None:
        ax.plot(*target, "o", color="lime", mec="k", ms=7, label="target")
    ax.set_xlabel("X (east) [m]")
    ax.set_ylabel("Y (north) [m]")
    ax.set_title(f"{title} ({len(site.rocks)} rocks)")
    ax.set_aspect("equal")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
