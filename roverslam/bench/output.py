"""What a bench run writes into its --out folder: metrics.json and metrics.md, the poses (TUM,
KITTI, covariances, map), consistency.json and the figures; and the folder's check before any
work (``prepare_results``, only our own entries removed)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from roverslam.bench.scoring import consistency_series
from roverslam.datasets.errors import DatasetError
from roverslam.datasets.geometry import se3_from_planar
from roverslam.datasets.io import atomic_write_bytes
from roverslam.slam import metrics as M
from roverslam.slam.estimate import Estimate
from roverslam.slam.metric_names import MARKDOWN_COLUMNS
from roverslam.variants import variant_family


def clean_json(v: Any) -> Any:
    """``v`` with numpy values made plain and non-finite floats None (valid JSON)."""
    if isinstance(v, dict):
        return {k: clean_json(x) for k, x in v.items()}
    if isinstance(v, np.ndarray):
        return clean_json(v.tolist())
    if isinstance(v, (list, tuple)):
        return [clean_json(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return None if not math.isfinite(float(v)) else float(v)
    if isinstance(v, np.integer):
        return int(v)
    return v


def write_poses(est: Estimate, out: Path) -> dict[str, str]:
    """The poses as TUM and KITTI, their covariances and the map (datasets/estimate_io.py)
    where the variant has them."""
    from roverslam.datasets.estimate_io import covariance_csv, map_csv
    from roverslam.datasets.tables import kitti_poses_text, tum_text

    T = se3_from_planar(est.poses[:, 0], est.poses[:, 1], est.poses[:, 2])
    files = {"tum": out / f"{est.name}_tum.txt", "kitti": out / f"{est.name}_kitti.txt"}
    atomic_write_bytes(files["tum"], tum_text(est.times, T).encode())
    atomic_write_bytes(files["kitti"], kitti_poses_text(T).encode())
    if est.covariances is not None and np.all(np.isfinite(est.covariances)):
        files["cov"] = out / f"{est.name}_cov.csv"
        atomic_write_bytes(files["cov"], covariance_csv(est.times, est.covariances).encode())
    if len(est.landmark_xy):
        cov = est.landmark_cov if len(est.landmark_cov) == len(est.landmark_xy) else None
        files["map"] = out / f"{est.name}_map.csv"
        atomic_write_bytes(files["map"], map_csv(est.landmark_xy, cov).encode())
    return {k: str(v) for k, v in files.items()}


def markdown_table(metrics: dict) -> str:
    """The variants as a Markdown table, headed by the run's setting."""
    cols = MARKDOWN_COLUMNS
    setting = metrics.get("options", {}).get("setting")
    lines = [f"Setting: {setting}.\n"] if setting else []
    lines += ["| variant | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for name, m in metrics["variants"].items():
        cells = []
        for c in cols:
            v = m.get(c)
            cells.append("–" if v is None else f"{v:.4g}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    for name, why in metrics.get("skipped", {}).items():
        lines.append(f"\n*{name}*: skipped ({why})")
    for name, why in metrics.get("failed", {}).items():
        lines.append(f"\n*{name}*: FAILED ({why})")
    return "\n".join(lines) + "\n"


# what ``bench`` and ``score`` write into their --out folder: the only entries --force removes
RESULT_ENTRIES = (
    "metrics.json",
    "metrics.md",
    "consistency.json",
    "report.html",
    "*.png",
    "poses/",
    "poses/*_tum.txt",
    "poses/*_kitti.txt",
    "poses/*_cov.csv",
    "poses/*_map.csv",
)


def _is_metrics(data: bytes) -> bool:
    m = json.loads(data)
    return isinstance(m, dict) and isinstance(m.get("variants"), dict)


def prepare_results(out: Path, force: bool) -> Path:
    """The --out folder of ``bench`` or ``score``, checked before any work: new or empty, or
    (with ``force``) an earlier results folder of ours (its metrics.json) holding nothing but
    ``RESULT_ENTRIES``, which are removed; anything else is a DatasetError naming the foreign
    entries, nothing removed (``datasets.io.prepare_output``)."""
    from roverslam.datasets.io import Marker, prepare_output

    return prepare_output(
        Path(out), force=force, ours=RESULT_ENTRIES, marker=Marker("metrics.json", _is_metrics)
    )


def write_outputs(
    out: Path,
    metrics: dict,
    estimates: dict[str, Estimate],
    truth: np.ndarray | None,
    rocks_xy: np.ndarray,
    figures: bool,
) -> None:
    """Writes the run into ``out``: the poses of each estimate, the figures (``figures`` and a
    truth stream), consistency.json, then metrics.json (with its ``files``) and metrics.md.
    Raises DatasetError when the folder cannot be made."""
    from roverslam.jsonio import to_json

    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "poses").mkdir(exist_ok=True)
    except OSError as err:
        raise DatasetError(f"{out}: cannot create output folder: {err.strerror}") from None
    files: dict[str, Any] = {
        "poses": {n: write_poses(e, out / "poses") for n, e in estimates.items()}
    }
    if figures and truth is not None and estimates:
        files |= write_figures(out, estimates, truth, rocks_xy)
    series = {n: consistency_series(e, truth) for n, e in estimates.items()}
    atomic_write_bytes(out / "consistency.json", to_json(clean_json(series)).encode())
    files["consistency"] = str(out / "consistency.json")
    metrics["files"] = files
    atomic_write_bytes(out / "metrics.json", to_json(metrics).encode())
    atomic_write_bytes(out / "metrics.md", markdown_table(metrics).encode())


def write_figures(
    out: Path, estimates: dict[str, Estimate], truth: np.ndarray, rocks_xy: np.ndarray
) -> dict[str, str]:
    """The paper's figures of the run into ``out`` (slam/viz.py): Fig. 5 (dead reckoning),
    Fig. 6 (the first EKF, else graph, variant), Fig. 7a origin-aligned and unaligned, Fig. 7b
    (where variants have online covariances); returns each figure's path by key."""
    from roverslam.slam import viz

    files: dict[str, str] = {}
    dist = M.distance_travelled(truth)
    if "dr" in estimates:
        files["fig5"] = str(
            viz.plot_dead_reckoning(estimates["dr"], truth, out / "fig5_dead_reckoning.png")
        )
    slam = next((e for n, e in estimates.items() if variant_family(n) == "ekf"), None) or next(
        (e for n, e in estimates.items() if variant_family(n) == "graph"), None
    )
    if slam is not None:
        files["fig6"] = str(viz.plot_slam(slam, truth, rocks_xy, out / "fig6_slam.png"))
    curves = {n: M.error_vs_distance(e.poses, truth) for n, e in estimates.items()}
    # Fig. 7a origin-aligned: the unaligned error is dominated by the sampled start's offset
    errs_o = {n: c["error_origin_m"] for n, c in curves.items()}
    title = "Position error, origin-aligned (Fig. 7a)"
    files["fig7a"] = str(
        viz.plot_error_vs_distance(dist, errs_o, out / "fig7a_error.png", title=title)
    )
    errs = {n: c["error_m"] for n, c in curves.items()}
    title = "Position error, unaligned: the start's offset included (Fig. 7a)"
    files["fig7a_unaligned"] = str(
        viz.plot_error_vs_distance(dist, errs, out / "fig7a_error_unaligned.png", title=title)
    )
    dets = {
        n: M.sqrt_det(e.online_covariances)
        for n, e in estimates.items()
        if e.online_covariances is not None
    }
    if dets:
        files["fig7b"] = str(viz.plot_sqrt_det(dist, dets, out / "fig7b_sqrt_det_P.png"))
    return files
