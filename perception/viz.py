"""Plots of scans and landmark metrics (matplotlib, Agg backend; imported where plots are made)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from roverslam.datasets.records import Scan  # noqa: E402

from .landmarks import scan_columns, scan_rings  # noqa: E402
from .lidar import LidarModel  # noqa: E402


def range_image(scan: Scan, model: LidarModel) -> np.ndarray:
    """(B, C) float32 range image [m] (row 0 = the highest beam), NaN where no return."""
    img = np.full((model.n_beams, model.columns), np.nan, dtype=np.float32)
    ring = scan_rings(scan, model)
    r = np.linalg.norm(scan.points, axis=1)
    img[model.n_beams - 1 - ring, scan_columns(scan, model, ring)] = r
    return img


def plot_range_image(
    scan: Scan, model: LidarModel, path: Path, title: str = "", labels: np.ndarray | None = None
) -> Path:
    """The scan as a range image (columns: azimuth, rows: beams), with the rock returns
    outlined when the truth's point ``labels`` are given."""
    img = range_image(scan, model)
    h = max(2.0, 8.0 * model.n_beams / model.columns) + 1.0
    fig, ax = plt.subplots(figsize=(12, h), dpi=120)
    im = ax.imshow(
        img,
        aspect="auto",
        cmap="viridis",
        interpolation="nearest",
        extent=(0, 360, -0.5, model.n_beams - 0.5),
    )
    rock = np.zeros(len(scan), bool) if labels is None else np.asarray(labels) > 0
    if rock.any():
        ring = scan_rings(scan, model)
        az = np.degrees(scan_columns(scan, model, ring)[rock] * (2 * np.pi / model.columns))
        ax.scatter(az, ring[rock], s=1.0, c="red", lw=0, label="rock returns (truth)")
        ax.legend(loc="upper right", fontsize=7)
    fig.colorbar(im, ax=ax, label="range [m]", pad=0.01)
    ax.set_xlabel("azimuth [deg] (counter-clockwise from the LIDAR's x axis)")
    ax.set_ylabel("ring")
    ax.set_title(title or f"{model.name}: {len(scan)} returns at t = {scan.t:.1f} s")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def plot_landmark_metrics(summary: dict, errors_m: np.ndarray, path: Path) -> Path:
    """Recall and precision by range, recall by rock size, and the centre-error histogram."""
    fig, axes = plt.subplots(1, 3, figsize=(14, 4), dpi=120)
    for ax, key, xlabel in (
        (axes[0], "by_range", "range [m]"),
        (axes[1], "by_size", "rock diameter [m]"),
    ):
        rows = summary[key]
        mid = [(r["lo"] + r["hi"]) / 2 for r in rows]
        rec = [np.nan if r["recall"] is None else r["recall"] for r in rows]
        ax.plot(mid, rec, "o-", label="recall (rocks with >= 20 returns)")
        rec_any = [
            np.nan if r["recall_any_return"] is None else r["recall_any_return"] for r in rows
        ]
        ax.plot(mid, rec_any, "^:", label="recall (rocks with any return)")
        if key == "by_range":
            prec = [np.nan if r.get("precision") is None else r["precision"] for r in rows]
            ax.plot(mid, prec, "s--", label="precision")
        for x, r in zip(mid, rows, strict=True):
            ax.annotate(str(r["rocks"]), (x, 0.02), ha="center", fontsize=7, color="grey")
        ax.set_ylim(0, 1.05)
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    axes[0].set_title("detection by range (grey: rock count)")
    axes[1].set_title("detection by size, within 40 m")
    ax = axes[2]
    if len(errors_m):
        ax.hist(np.asarray(errors_m) * 100, bins=30, color="C2")
        for q, ls in ((50, "-"), (95, "--")):
            ax.axvline(
                np.percentile(errors_m, q) * 100,
                color="k",
                ls=ls,
                lw=1,
                label=f"p{q} = {np.percentile(errors_m, q) * 100:.1f} cm",
            )
        ax.legend(fontsize=7)
    ax.set_xlabel("horizontal centre error [cm]")
    ax.set_title("centre error (population)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


LABEL_COLOR = "black"  # the counts above the bars: readable on an empty bar too


def count_labels(rows: list[dict]) -> list[tuple[int, float, str]]:
    """(bar index, height, text) of each bar's count of visible sightings: just above the
    bar's top, or above the axis where the bar is empty (no recall: nothing visible)."""
    out = []
    for k, r in enumerate(rows):
        top = r["recall"] if r["recall"] is not None and np.isfinite(r["recall"]) else 0.0
        out.append((k, float(top) + 0.01, str(r["visible"])))
    return out


def plot_coverage(cov: dict, path: Path) -> Path:
    """Extraction recall against the ideal sensor's visible rocks, by range and by size."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), dpi=120)
    for ax, key, xlabel, title in (
        (axes[0], "by_range", "range from the base [m]", "recall by range"),
        (axes[1], "by_size", "rock diameter [m]", f"recall by size, within {cov['near_m']:g} m"),
    ):
        rows = cov[key]
        labels = [f"{r['lo']:g}-{r['hi']:g}" for r in rows]
        rec = [np.nan if r["recall"] is None else r["recall"] for r in rows]
        ax.bar(labels, rec, color="C0")
        for x, y, text in count_labels(rows):
            ax.annotate(text, (x, y), ha="center", va="bottom", fontsize=7, color=LABEL_COLOR)
        ax.set_ylim(0, 1.12)
        ax.set(xlabel=xlabel, ylabel="recall (of rock sightings)", title=title)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(
        f"extraction coverage over {cov['frames']} scans (above each bar: visible sightings); "
        f"clutter {cov['clutter']}",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def plot_perception_scores(methods: dict, path: Path) -> Path:
    """Three panels from ``roverslam perceive``'s per-method figures (``methods``: name ->
    its metrics.json entry): ground F1 by range (ground methods), and rock detection recall
    by range and by the number of returns a rock received (rock methods; rocks with any
    return)."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), dpi=110)
    for name, m in methods.items():
        if "ground" in m:
            rows = [r for r in m["ground"]["by_range"] if r["f1"] is not None]
            axes[0].plot(
                [0.5 * (r["lo"] + r["hi"]) for r in rows], [r["f1"] for r in rows], "o-", label=name
            )
        if "detection" in m:
            d = m["detection"]
            rows = [r for r in d["by_range"] if r["recall_any_return"] is not None]
            axes[1].plot(
                [0.5 * (r["lo"] + r["hi"]) for r in rows],
                [r["recall_any_return"] for r in rows],
                "o-",
                label=name,
            )
            rows = d["by_returns"]
            labels = [
                f"{r['lo']:g}-{r['hi'] - 1:g}" if r["hi"] is not None else f">={r['lo']:g}"
                for r in rows
            ]
            axes[2].plot(
                labels,
                [np.nan if r["recall"] is None else r["recall"] for r in rows],
                "o-",
                label=name,
            )
    for ax, title, xlabel in zip(
        axes,
        ("ground F1 by range", "rock recall by range", "rock recall by returns"),
        ("horizontal range [m]", "horizontal range [m]", "returns on the rock"),
        strict=True,
    ):
        ax.set_title(title)
        ax.set_xlabel(xlabel)
        ax.set_ylim(0.0, 1.02)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_clutter_floor(
    tops: dict[str, np.ndarray],
    floors: dict[str, float],
    tails: dict[str, tuple[float, float] | None],
    fit_m: tuple[float, float],
    path: Path,
) -> Path:
    """One panel per scan of ``tops`` (name -> its clusters' tops above the ground [m],
    ``landmarks.cluster_tops``): their histogram on a log scale, the exponential tail fitted
    in the window ``fit_m`` (``tails[name]``: ``landmarks.clutter_tail``'s (N_tot, scale))
    and its clutter floor (``floors[name]`` [m], ``landmarks.clutter_floor``) marked."""
    lo, hi = fit_m
    edges = np.arange(0.04, 0.6001, 0.01)
    fig, axes = plt.subplots(1, len(tops), figsize=(4.2 * len(tops), 3.4), sharey=True)
    for ax, (name, t) in zip(np.atleast_1d(axes), tops.items(), strict=True):
        counts, _ = np.histogram(t, edges)
        mid = 0.5 * (edges[1:] + edges[:-1])
        ax.bar(mid, np.maximum(counts, 1e-9), width=0.009, color="0.6", label="clusters")
        tail = tails[name]
        if tail is not None and np.isfinite(tail[1]):
            n_tot, lam = tail
            h = np.linspace(lo, edges[-1], 200)
            dens = n_tot * (np.exp(-(h - lo) / lam) * -np.expm1(-0.01 / lam))
            ax.plot(h, dens, "k--", lw=1, label=f"exponential tail, scale {100 * lam:.1f} cm")
        ax.axvspan(lo, hi, color="tab:blue", alpha=0.08, label="fit window")
        if np.isfinite(floors[name]):
            ax.axvline(floors[name], color="tab:red", lw=1.5, label="clutter floor")
        ax.set_yscale("log")
        ax.set_ylim(0.5, None)
        ax.set_xlabel("cluster top above the ground [m]")
        ax.set_title(name)
        ax.legend(fontsize=7, loc="upper right")
    np.atleast_1d(axes)[0].set_ylabel("clusters per 1 cm")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
