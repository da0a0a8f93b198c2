"""The one scorer of an estimate against the truth: the metrics.json entry of a variant (the
definitions in slam/metrics.py), its per-epoch consistency series, and the run's ratios.
``roverslam score`` and the sweep score with it too."""

from __future__ import annotations

from typing import Any

import numpy as np

from roverslam.slam import metrics as M
from roverslam.slam.estimate import Estimate


def score(
    est: Estimate,
    truth: np.ndarray | None,
    rocks_xy: np.ndarray,
    true_ids: list[tuple[int | None, ...]] | None = None,
    true_slip: np.ndarray | None = None,
) -> dict[str, Any]:
    """The metrics.json entry of one estimate (see slam/metrics.py for the definitions).

    ``true_ids``: the truth stream's id of each observation the estimator was given (per
    epoch), for the association scores; read here, at scoring, never by the estimator."""
    out: dict[str, Any] = {
        "runtime_s": est.runtime_s,
        "runtime_per_step_ms": 1e3 * est.runtime_s / max(est.n_steps, 1),
        "n_steps": est.n_steps,
        "n_landmarks": len(est.landmark_xy),
    }
    if true_ids is not None and est.associations:
        a = M.association_scores(est.associations, true_ids, len(est.landmark_xy))
        # spurious: landmarks built mostly from clutter; duplicates: rocks mapped twice
        out |= a | {"map_spurious": a["landmarks_clutter"], "map_duplicates": a["rocks_split"]}
    if est.slip is not None and true_slip is not None:
        ok = np.isfinite(true_slip) & np.isfinite(est.slip[:, 0])
        if ok.any():  # the slip state against the simulator's slip, where the rover drove
            err = est.slip[ok, 0] - true_slip[ok]
            out["slip_rmse"] = float(np.sqrt(np.mean(err**2)))
            out["slip_bias"] = float(np.mean(err))
            out["slip_mean_est"] = float(np.mean(est.slip[ok, 0]))
            out["slip_mean_true"] = float(np.mean(true_slip[ok]))
    if truth is None:
        return out | {"notes": est.notes}
    out |= M.trajectory_metrics(est.poses, truth)
    evd = M.error_vs_distance(est.poses, truth, every_m=10.0)  # every 10 m travelled (Fig. 7a)
    out["error_vs_distance"] = {k: v.tolist() for k, v in evd.items()}
    # the map: Hungarian assignment to the rocks within a gate, after the SE(2) alignment of
    # the trajectory (the map's global offset and rotation are those of the trajectory)
    Ts = M.umeyama_se2(est.poses[:, :2], truth[:, :2])
    out |= M.map_assignment(est.landmark_xy, rocks_xy, Ts)
    # one run's time averages, without bounds: its errors are correlated in time, so the chi^2
    # band of a mean of independent samples does not apply (slam/metrics.py; the sweep tests
    # consistency over runs)
    series = consistency_series(est, truth)
    out["nees_mean"] = float(np.mean(series["nees_pose"])) if "nees_pose" in series else None
    out["nees_position_mean"] = (
        float(np.mean(series["nees_position"])) if "nees_position" in series else None
    )
    if est.online_covariances is not None and np.all(np.isfinite(est.online_covariances)):
        out["sqrt_det_P_final"] = float(M.sqrt_det(est.online_covariances[-1:])[0])
    out["nis_mean"] = float(est.nis.mean()) if len(est.nis) else None
    out["nis_count"] = len(est.nis)  # the band of nis_mean: chi^2 of 2 nis_count dof
    return out | {"notes": est.notes}


def consistency_series(est: Estimate, truth: np.ndarray | None) -> dict[str, list[float]]:
    """Per epoch: pose NEES (3 dof), position NEES (2 dof) of the online estimate, and the sum
    and count of the epoch's NIS (what the sweep's Monte Carlo consistency averages)."""
    out: dict[str, list[float]] = {}
    covs = est.online_covariances
    poses = est.online if est.online is not None else est.poses
    if truth is not None and covs is not None and np.all(np.isfinite(covs)):
        out["nees_pose"] = M.nees(poses, covs, truth).tolist()
        out["nees_position"] = M.nees_position(poses, covs, truth).tolist()
    if len(est.nis) and len(est.nis_epoch) == len(est.nis):
        total, count = M.nis_per_epoch(est.nis, est.nis_epoch, est.n_steps)
        out["nis_sum"], out["nis_count"] = total.tolist(), count.astype(float).tolist()
    return out


def ratios(variants: dict, association: str, truth: np.ndarray | None) -> dict[str, Any]:
    """Dead reckoning's final error over the EKF's (the paper's order-of-magnitude claim)."""
    dr, ekf = variants.get("dr"), variants.get(f"ekf-{association}")
    if not (dr and ekf and truth is not None):
        return {}
    return {
        "ratios": {
            "reference": f"ekf-{association}",
            "dr_over_ekf_final_error": dr["final_error_m"] / max(ekf["final_error_m"], 1e-12),
            "dr_over_ekf_final_error_origin": dr["final_error_origin_m"]
            / max(ekf["final_error_origin_m"], 1e-12),
        }
    }


def observations_used(s: Any, observations: str) -> str:
    """What metrics.json records as the variant's observations."""
    if "observations" in s.needs:
        return observations
    return "scans" if "scans" in s.needs else "none"


def used_association(est: Estimate) -> str | None:
    """The association the estimator reports it used (None: it associates nothing)."""
    a = est.notes.get("association")
    return a if isinstance(a, str) else None
