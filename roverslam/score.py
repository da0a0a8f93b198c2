"""Score trajectories written by any SLAM system against a dataset's truth stream.

``score_trajectories`` is the library function behind ``roverslam score``: each trajectory
(TUM, KITTI or a ROS 2 bag topic, ``roverslam.datasets.trajectory_io``) is matched in time to
the dataset's ground truth (``dataset.groundtruth``), turned into planar base poses and scored
by the one scorer the built-in variants use (``roverslam.bench.score``), so the entries of its
metrics.json are those of ``roverslam bench``.

- Time matching, as evo's ``--t_max_diff``: each truth frame takes the trajectory's nearest
  stamp when it is within ``t_max_diff_s`` (one stamp serves one frame: the nearer); unmatched
  truth frames are reported and left out, the metrics use the matched pairs.
- Frames: ``frame="base"`` reads the poses as ``T_world_base``; ``"lidar"`` as
  ``T_world_lidar``, turned into ``T_world_base = T_world_lidar @ inv(T_base_lidar)``; the
  planar (x, y, yaw) view is ``planar_from_se3`` of that.
- Covariances (ROS messages with a pose covariance): the planar (x, y, yaw) block becomes the
  estimate's online covariance, so the NEES is scored; in the LIDAR frame it is carried to the
  base to first order through the mount's planar part (exact for a level mount).
- A map (CSV) becomes the estimate's landmarks: the scorer's Hungarian assignment to the rocks
  after the trajectory's SE(2) alignment gives ``map_rmse_m``.
- Runtime is the other system's and unknown here: ``runtime_s`` is None.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from roverslam.bench import clean_json, markdown_table, score
from roverslam.datasets.dataset import Dataset
from roverslam.datasets.errors import ConfigError, DatasetError
from roverslam.datasets.geometry import invert, planar_from_se3, se3_from_planar
from roverslam.datasets.io import atomic_write_bytes
from roverslam.datasets.trajectory_io import (
    PLANAR_COV_INDEX,
    TrajectoryFile,
    read_landmark_map,
    read_trajectory,
)
from roverslam.slam import metrics as M
from roverslam.slam.estimate import Estimate

log = logging.getLogger(__name__)

T_MAX_DIFF_S = 0.01  # evo's default --t_max_diff [s]
COMMAND = "score"  # metrics.json's "command": what wrote it
FRAMES = ("base", "lidar")


@dataclass(frozen=True, slots=True)
class TrajectorySource:
    """Where one trajectory is: a file (TUM, KITTI) or a bag folder with its topic."""

    path: Path
    format: str = "auto"  # auto | tum | kitti | bag (trajectory_io.FORMATS)
    topic: str | None = None  # the bag topic (a bag only)


def match_times(t_traj: np.ndarray, t_truth: np.ndarray, t_max_diff_s: float):
    """Index pairs (i_traj, i_truth), increasing: each truth time's nearest trajectory stamp
    when |dt| <= ``t_max_diff_s`` [s]; a stamp nearest to several truth times serves the
    nearest one (ties: the earlier). ``t_traj`` strictly increasing."""
    t_traj, t_truth = np.asarray(t_traj, np.float64), np.asarray(t_truth, np.float64)
    if not len(t_traj) or not len(t_truth):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    j = np.searchsorted(t_traj, t_truth)
    lo, hi = np.clip(j - 1, 0, len(t_traj) - 1), np.clip(j, 0, len(t_traj) - 1)
    pick = np.where(np.abs(t_traj[hi] - t_truth) < np.abs(t_traj[lo] - t_truth), hi, lo)
    d = np.abs(t_traj[pick] - t_truth)
    ok = np.flatnonzero(d <= t_max_diff_s)
    order = ok[np.lexsort((ok, d[ok], pick[ok]))]  # by stamp, then distance, then frame
    first = np.unique(pick[order], return_index=True)[1]
    keep = np.sort(order[first])
    return pick[keep].astype(np.int64), keep.astype(np.int64)


def planar_base(
    traj: TrajectoryFile, frame: str, T_base_lidar: np.ndarray
) -> tuple[np.ndarray, np.ndarray | None]:
    """(N, 3) planar base poses and (N, 3, 3) covariances (or None) of ``traj`` read in
    ``frame`` (base | lidar); see the module doc."""
    T = traj.poses
    if frame == "lidar":
        T = T @ invert(T_base_lidar)
    q = planar_from_se3(T)
    if traj.covariances is None:
        return q, None
    idx = PLANAR_COV_INDEX
    P = traj.covariances[:, idx][:, :, idx]
    if frame == "lidar":  # base = lidar (+) m, m the planar inv(T_base_lidar); J = d base/d lidar
        m = planar_from_se3(invert(T_base_lidar))
        yaw = planar_from_se3(traj.poses)[:, 2]
        c, s = np.cos(yaw), np.sin(yaw)
        J = np.tile(np.eye(3), (len(q), 1, 1))
        J[:, 0, 2] = -s * m[0] - c * m[1]
        J[:, 1, 2] = c * m[0] - s * m[1]
        P = J @ P @ np.swapaxes(J, 1, 2)
    return q, P


def score_trajectories(
    dataset: Dataset,
    trajectories: dict[str, TrajectorySource],
    maps: dict[str, Path] | None = None,
    *,
    t_max_diff_s: float = T_MAX_DIFF_S,
    frame: Literal["base", "lidar"] = "base",
    out: Path | None = None,
    figures: bool = True,
) -> dict[str, Any]:
    """metrics.json of the ``trajectories`` scored against ``dataset``'s truth stream, in the
    shape ``run_bench`` returns (``dataset``, ``options``, ``variants``, ``skipped``) plus
    ``command: "score"``; with ``out``, written there with metrics.md, the scored poses
    (``poses/NAME_tum.txt``: planar base poses at the matched stamps) and Fig. 7a.

    Raises ConfigError for bad options (a map naming no trajectory, a tolerance not > 0, an
    unknown frame) and DatasetError for bad files (naming the file and line or message) or a
    trajectory with fewer than two stamps matching the dataset's frames."""
    maps = dict(maps or {})
    _check_options(trajectories, maps, t_max_diff_s, frame)
    gt = dataset.groundtruth
    if gt is None or len(gt) == 0:
        raise DatasetError("the dataset has no ground truth (dataset.groundtruth) to score against")
    truth = gt.planar
    rocks = dataset.landmarks
    rocks_xy = np.array([r.centre[:2] for r in rocks]).reshape(-1, 2)
    estimates: dict[str, Estimate] = {}
    matched: dict[str, np.ndarray] = {}
    variants: dict[str, Any] = {}
    for name, src in trajectories.items():
        est, i_truth, variants[name] = _score_one(
            name, src, maps.get(name), dataset, truth, rocks_xy, t_max_diff_s, frame
        )
        estimates[name], matched[name] = est, i_truth
    metrics = clean_json(_metrics_doc(dataset, len(gt), len(rocks), variants, t_max_diff_s, frame))
    if out is not None:
        _write_outputs(Path(out), metrics, estimates, matched, truth, figures)
    return metrics


def _check_options(
    trajectories: dict[str, TrajectorySource],
    maps: dict[str, Path],
    t_max_diff_s: float,
    frame: str,
) -> None:
    """Raise ConfigError naming the option that ``score_trajectories`` cannot take."""
    if frame not in FRAMES:
        raise ConfigError(f"--frame: {frame!r} is not one of {', '.join(FRAMES)}")
    if not (np.isfinite(t_max_diff_s) and t_max_diff_s > 0):
        raise ConfigError(f"--t-max-diff: {t_max_diff_s!r} must be a positive number of seconds")
    if not trajectories:
        raise ConfigError("--traj: no trajectory given")
    extra = sorted(set(maps) - set(trajectories))
    if extra:
        raise ConfigError(f"--map: {', '.join(extra)} names no --traj")


def _read_matched(
    name: str, src: TrajectorySource, dataset: Dataset, t_max_diff_s: float, frame: str
) -> tuple[TrajectoryFile, Estimate, np.ndarray, bool]:
    """The trajectory file, its estimate at the matched stamps, the matched truth indices and
    whether it carries covariances; DatasetError when fewer than two stamps match."""
    gt = dataset.groundtruth
    traj = read_trajectory(Path(src.path), src.format, src.topic, gt.times)
    i_traj, i_truth = match_times(traj.times, gt.times, t_max_diff_s)
    if len(i_traj) < 2:
        raise DatasetError(
            f"{traj.path}: {len(i_traj)} of its stamps ({traj.times[0]:.6g} to "
            f"{traj.times[-1]:.6g} s) within {t_max_diff_s:g} s of the dataset's "
            f"{len(gt)} frames ({gt.times[0]:.6g} to {gt.times[-1]:.6g} s): "
            "no overlap in time to score"
        )
    q, P = planar_base(traj, frame, dataset.T_base_lidar)
    est = Estimate(
        name=name,
        times=traj.times[i_traj],
        poses=q[i_traj],
        covariances=None if P is None else P[i_traj],
        online_covariances=None if P is None else P[i_traj],
        n_steps=len(i_traj),
    )
    return traj, est, i_truth, P is not None


def _score_one(
    name: str,
    src: TrajectorySource,
    map_path: Path | None,
    dataset: Dataset,
    truth: np.ndarray,
    rocks_xy: np.ndarray,
    t_max_diff_s: float,
    frame: str,
) -> tuple[Estimate, np.ndarray, dict[str, Any]]:
    """One trajectory (and its map, if any) read, matched and scored: its estimate, the
    matched truth indices and its metrics.json entry."""
    traj, est, i_truth, has_cov = _read_matched(name, src, dataset, t_max_diff_s, frame)
    source: dict[str, Any] = {"path": str(traj.path), "format": traj.format}
    if traj.topic is not None:
        source["topic"] = traj.topic
    source["times"] = traj.times_source
    if map_path is not None:
        lm = read_landmark_map(Path(map_path))
        est.landmark_xy = lm.xy
        est.landmark_cov = lm.covariances if lm.covariances is not None else np.zeros((0, 2, 2))
        source["map"] = str(lm.path)
    unmatched = np.setdiff1d(np.arange(len(dataset.groundtruth)), i_truth)
    entry = score(est, truth[i_truth], rocks_xy)
    entry["runtime_s"] = entry["runtime_per_step_ms"] = None  # the other system's, unknown
    variant = {
        "source": source,
        "frame": frame,
        "t_max_diff_s": float(t_max_diff_s),
        "matched": int(len(i_truth)),
        "trajectory_poses": int(len(traj.times)),
        "unmatched_truth_frames": int(len(unmatched)),
        "unmatched_truth_indices": unmatched.tolist(),
        "covariance": has_cov,
    } | entry
    if len(unmatched):
        log.warning("%s: %d truth frames unmatched", name, len(unmatched))
    return est, i_truth, variant


def _metrics_doc(
    dataset: Dataset,
    gt_n: int,
    n_rocks: int,
    variants: dict[str, Any],
    t_max_diff_s: float,
    frame: str,
) -> dict[str, Any]:
    """metrics.json (before ``clean_json``) around the scored ``variants``."""
    return {
        "command": COMMAND,
        "dataset": {
            "frames": len(dataset),
            "truth_frames": gt_n,
            "scenario": dataset.scenario.name if dataset.scenario else None,
            "has_truth": True,
            "n_rocks": n_rocks,
        },
        "options": {
            "setting": f"trajectories scored by roverslam score ({frame} frame, "
            f"t_max_diff {t_max_diff_s:g} s)",
            "t_max_diff_s": float(t_max_diff_s),
            "frame": frame,
        },
        "variants": variants,
        "skipped": {},
    }


# --- the output folder -----------------------------------------------------------------------


def prepare_out(out: Path) -> Path:
    """The output folder, created with its ``poses/`` (the CLI checked it first:
    ``roverslam.bench.prepare_results``)."""
    poses = Path(out) / "poses"
    if poses.is_symlink() or (poses.exists() and not poses.is_dir()):
        raise DatasetError(f"{poses}: not a folder of ours (a symlink or a file)")
    try:
        poses.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DatasetError(f"{out}: cannot create output folder: {err.strerror}") from None
    return Path(out)


def _write_outputs(
    out: Path,
    metrics: dict,
    estimates: dict[str, Estimate],
    matched: dict[str, np.ndarray],
    truth: np.ndarray,
    figures: bool,
) -> None:
    from roverslam.datasets.tables import tum_text
    from roverslam.jsonio import to_json

    prepare_out(out)
    files: dict[str, Any] = {"poses": {}}
    for n, e in estimates.items():
        p = out / "poses" / f"{n}_tum.txt"
        T = se3_from_planar(e.poses[:, 0], e.poses[:, 1], e.poses[:, 2])
        atomic_write_bytes(p, tum_text(e.times, T).encode())
        files["poses"][n] = {"tum": str(p)}
    if figures and estimates:
        from roverslam.slam import viz

        dist = M.distance_travelled(truth)
        errs = {}
        for n, e in estimates.items():  # NaN where a truth frame went unmatched (a gap)
            err = np.full(len(truth), np.nan)
            err[matched[n]] = M.position_errors(e.poses, truth[matched[n]])
            errs[n] = err
        files["fig7a"] = str(viz.plot_error_vs_distance(dist, errs, out / "fig7a_error.png"))
    metrics["files"] = files
    atomic_write_bytes(out / "metrics.json", to_json(metrics).encode())
    atomic_write_bytes(out / "metrics.md", markdown_table(metrics).encode())
