"""Trajectory and map metrics, our own code (evo is GPL and only an optional cross-check).

Poses are planar (N, 3) (x [m], y [m], psi [rad]) at matching times.

- Unaligned: the estimate as it is. Origin-aligned: the estimate moved by the SE(2) transform
  that puts its first pose on the true first pose (the initial offset drawn from P0 cannot be
  observed and dominates unaligned errors). SE(2)-aligned: the least-squares rotation and
  translation of the positions (Umeyama 1991 / Horn 1987, no scale, in 2-D).
- RPE over Delta metres: for each i, the first j whose travelled distance exceeds the i-th by
  Delta; the error of the relative translation T_i^-1 T_j (Geiger et al. 2012, KITTI odometry).
- NEES (vehicle pose, 3 dof; position, 2 dof) and NIS (2 dof per observation). Consistency is
  tested the Monte Carlo way (Bar-Shalom, Li & Kirubarajan 2001, Sec. 5.4.2): over M
  independent runs, the average NEES at epoch k, ANEES_k = (1/M) sum_m e_mk^T P_mk^-1 e_mk, is
  chi^2_{nM} / M distributed for a consistent filter, so it lies in the two-sided 95 % band
  [chi^2_{nM}(0.025) / M, chi^2_{nM}(0.975) / M] at about 95 % of the epochs (``mc_consistency``).
  ANIS_k likewise over the observations of epoch k in every run (sum of NIS ~ chi^2 with
  2 x their count dof). One run's NEES averaged over time has no such band: its errors are
  correlated in time (and the start offset drawn from P0 stays in every epoch), so bench
  reports the single-run means and series without bounds.
- Map: ``map_assignment`` (geometry: Hungarian assignment to the rocks within a stated gate)
  and ``association_scores`` (observation-level precision and recall against the truth
  stream's ids). Both are read at scoring time only; no estimator sees an id.
- Association agreement between two labellings whose label names are arbitrary (a file's ids
  against an estimator's landmarks): ``pairwise_association``, precision and recall over the
  pairs of measurements both call "the same landmark", counted from label histograms.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from roverslam.datasets.geometry import wrap_angle
from scipy.stats import chi2

from .estimate import Array


def se2_matrix(q: Array) -> Array:
    c, s = np.cos(q[..., 2]), np.sin(q[..., 2])
    T = np.zeros(q.shape[:-1] + (3, 3))
    T[..., 0, 0], T[..., 0, 1], T[..., 0, 2] = c, -s, q[..., 0]
    T[..., 1, 0], T[..., 1, 1], T[..., 1, 2] = s, c, q[..., 1]
    T[..., 2, 2] = 1.0
    return T


def apply_se2(T: Array, poses: Array) -> Array:
    """T (3, 3) applied to planar poses (N, 3)."""
    xy = poses[:, :2] @ T[:2, :2].T + T[:2, 2]
    yaw = wrap_angle(poses[:, 2] + np.arctan2(T[1, 0], T[0, 0]))
    return np.column_stack([xy, yaw])


def apply_se2_points(T: Array, xy: Array) -> Array:
    return xy @ T[:2, :2].T + T[:2, 2]


def origin_alignment(est: Array, truth: Array) -> Array:
    """The SE(2) transform (3, 3) taking the first estimated pose onto the first true pose."""
    return se2_matrix(truth[0]) @ np.linalg.inv(se2_matrix(est[0]))


def umeyama_se2(src: Array, dst: Array) -> Array:
    """Least-squares R, t (as (3, 3)) minimising sum |R src_i + t - dst_i|^2 (Umeyama 1991)."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    C = (dst - mu_d).T @ (src - mu_s)
    U, _, Vt = np.linalg.svd(C)
    D = np.diag([1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    T = np.eye(3)
    T[:2, :2], T[:2, 2] = R, mu_d - R @ mu_s
    return T


def position_errors(est: Array, truth: Array) -> Array:
    """(N,) [m] planar position error."""
    return np.linalg.norm(est[:, :2] - truth[:, :2], axis=1)


def rmse(e: Array) -> float:
    return float(np.sqrt(np.mean(np.square(e)))) if len(e) else float("nan")


def distance_travelled(truth: Array) -> Array:
    """(N,) [m] cumulative path length of the truth."""
    return np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(truth[:, :2], axis=0), axis=1))]


def origin_aligned_errors(est: Array, truth: Array) -> Array:
    """(N,) [m] position error of the estimate moved so that its first pose is the true first
    pose (``origin_alignment``): the error accumulated since the start."""
    return position_errors(apply_se2(origin_alignment(est, truth), est), truth)


def error_vs_distance(est: Array, truth: Array, every_m: float | None = None) -> dict[str, Array]:
    """The paper's Fig. 7a series: distance travelled [m], position error [m] and origin-aligned
    position error [m], at every epoch or, with ``every_m``, at the first epoch at or past each
    multiple of ``every_m`` travelled."""
    dist = distance_travelled(truth)
    idx = np.arange(len(dist))
    if every_m is not None:
        idx = np.unique(np.searchsorted(dist, np.arange(0.0, dist[-1] + 1e-9, every_m)))
        idx = idx[idx < len(dist)]
    return {
        "distance_m": dist[idx],
        "error_m": position_errors(est, truth)[idx],
        "error_origin_m": origin_aligned_errors(est, truth)[idx],
    }


def rpe(est: Array, truth: Array, delta_m: float) -> float:
    """RMS relative translation error [m] over segments of ``delta_m`` travelled metres."""
    s = distance_travelled(truth)
    j = np.searchsorted(s, s + delta_m)
    i = np.flatnonzero(j < len(s))
    if not len(i):
        return float("nan")
    j = j[i]
    Te, Tt = se2_matrix(est), se2_matrix(truth)
    rel_e = np.linalg.solve(Te[i], Te[j])[:, :2, 2]
    rel_t = np.linalg.solve(Tt[i], Tt[j])[:, :2, 2]
    return rmse(np.linalg.norm(rel_e - rel_t, axis=1))


SEGMENT_LENGTHS_M = (10.0, 20.0, 50.0, 100.0)


def segment_drift(
    est: Array, truth: Array, lengths_m: tuple[float, ...] = SEGMENT_LENGTHS_M
) -> dict[str, float | None]:
    """The KITTI odometry metric at rover scale (Geiger, Lenz & Urtasun 2012, and the devkit's
    ``evaluate_odometry``): for every sub-path starting at each pose i and ending at the first
    pose j whose travelled distance exceeds i's by L, the relative-pose error
    E = (T_est,i^-1 T_est,j)^-1 (T_true,i^-1 T_true,j); translational error |t(E)| / L and
    rotational error |angle(E)| / L, averaged over all sub-paths of all lengths. Returns
    ``drift_t_pct`` [%], ``drift_r_deg_per_m`` [deg/m] and the same per length; None where no
    sub-path is that long. (The devkit starts a sub-path every 10 frames; we start one at
    every pose, and use rover-scale lengths.)"""
    s = distance_travelled(truth)
    Te, Tt = se2_matrix(est), se2_matrix(truth)
    out: dict[str, float | None] = {}
    all_t, all_r = [], []
    for L in lengths_m:
        j = np.searchsorted(s, s + L)
        i = np.flatnonzero(j < len(s))
        if not len(i):
            out[f"drift_t_pct_{L:g}m"] = out[f"drift_r_deg_per_m_{L:g}m"] = None
            continue
        j = j[i]
        rel_e = np.linalg.solve(Te[i], Te[j])
        rel_t = np.linalg.solve(Tt[i], Tt[j])
        E = np.linalg.solve(rel_e, rel_t)
        et = np.linalg.norm(E[:, :2, 2], axis=1) / L
        er = np.abs(np.arctan2(E[:, 1, 0], E[:, 0, 0])) / L
        out[f"drift_t_pct_{L:g}m"] = float(100.0 * et.mean())
        out[f"drift_r_deg_per_m_{L:g}m"] = float(np.rad2deg(er.mean()))
        all_t.append(et)
        all_r.append(er)
    out["drift_t_pct"] = float(100.0 * np.concatenate(all_t).mean()) if all_t else None
    out["drift_r_deg_per_m"] = float(np.rad2deg(np.concatenate(all_r).mean())) if all_r else None
    return out


def nees(est: Array, covs: Array, truth: Array) -> Array:
    """(N,) vehicle NEES e^T P^-1 e, e = truth - estimate (yaw wrapped)."""
    e = truth - est
    e[:, 2] = wrap_angle(e[:, 2])
    return np.einsum("ni,ni->n", e, np.linalg.solve(covs, e[:, :, None])[..., 0])


def chi2_mean_bounds(n: int, dof: int, prob: float = 0.95) -> tuple[float, float]:
    """Two-sided bounds of the mean of n independent chi^2_dof samples."""
    a = (1.0 - prob) / 2.0
    return float(chi2.ppf(a, n * dof) / n), float(chi2.ppf(1.0 - a, n * dof) / n)


def nees_position(est: Array, covs: Array, truth: Array) -> Array:
    """(N,) position NEES (2 dof) of the planar estimate."""
    e = (truth - est)[:, :2]
    return np.einsum("ni,ni->n", e, np.linalg.solve(covs[:, :2, :2], e[:, :, None])[..., 0])


def nis_per_epoch(nis: Array, epoch: Array, n_epochs: int) -> tuple[Array, Array]:
    """(N,) sum of the NIS of each epoch's observations and (N,) their count."""
    total = np.bincount(epoch, weights=nis, minlength=n_epochs)[:n_epochs]
    count = np.bincount(epoch, minlength=n_epochs)[:n_epochs]
    return total, count


def mc_consistency(values: Array, dof: int | Array, prob: float = 0.95) -> dict[str, Array | float]:
    """Monte Carlo consistency of M runs' per-epoch statistics ``values`` (M, N).

    NEES: ``dof`` the state's (3 pose, 2 position); ANEES_k = mean over the runs, band
    chi^2_{dof M}(a) / M, chi^2_{dof M}(1 - a) / M, a = (1 - prob) / 2. NIS: pass the per-run
    sums (M, N) and ``dof`` (M, N) = 2 x the observation counts; the average is then per
    observation dof-normalised to the NEES scale of 2 (sum / count), with the band of the
    pooled chi^2 sum. Epochs without any sample are NaN and left out of ``fraction_inside``.
    """
    v = np.asarray(values, dtype=np.float64)
    a = (1.0 - prob) / 2.0
    if np.ndim(dof) == 0:
        M = np.sum(np.isfinite(v), axis=0)
        mean = np.nanmean(np.where(np.isfinite(v), v, np.nan), axis=0) if v.size else v
        n = int(dof) * M
        lo = np.where(M > 0, chi2.ppf(a, np.maximum(n, 1)) / np.maximum(M, 1), np.nan)
        hi = np.where(M > 0, chi2.ppf(1 - a, np.maximum(n, 1)) / np.maximum(M, 1), np.nan)
    else:
        D = np.sum(np.asarray(dof, dtype=np.float64), axis=0)
        S = np.sum(np.nan_to_num(v), axis=0)
        obs = D / 2.0  # observations (2 dof each)
        ok = D > 0
        mean = np.where(ok, S / np.maximum(obs, 1), np.nan)
        lo = np.where(ok, chi2.ppf(a, np.maximum(D, 1)) / np.maximum(obs, 1), np.nan)
        hi = np.where(ok, chi2.ppf(1 - a, np.maximum(D, 1)) / np.maximum(obs, 1), np.nan)
    ok = np.isfinite(mean) & np.isfinite(lo)
    inside = (mean >= lo) & (mean <= hi) & ok
    out = {
        "mean": mean,
        "lo": lo,
        "hi": hi,
        "fraction_inside": float(inside.sum() / ok.sum()) if ok.any() else float("nan"),
        "average": float(np.nanmean(mean[ok])) if ok.any() else float("nan"),
    }
    if np.ndim(dof) != 0 and D.sum() > 0:
        # a consistent filter's innovations are white: every NIS of every run and epoch pools
        # into one chi^2 with the summed dof (not so for NEES, whose errors are correlated)
        Dt, St = float(D.sum()), float(S.sum())
        out["pooled"] = St / (Dt / 2.0)
        out["pooled_lo"] = float(chi2.ppf(a, Dt) / (Dt / 2.0))
        out["pooled_hi"] = float(chi2.ppf(1 - a, Dt) / (Dt / 2.0))
    return out


def sqrt_det(covs: Array) -> Array:
    """(N,) sqrt(det P) of the vehicle covariance (paper Fig. 7b)."""
    return np.sqrt(np.maximum(np.linalg.det(covs), 0.0))


MAP_GATE_M = 2.0  # a map landmark matches a rock only within this distance (after alignment)


def map_assignment(
    xy: Array, true_xy: Array, T: Array | None = None, gate_m: float = MAP_GATE_M
) -> dict[str, float | int]:
    """The map against the true rocks, geometry only (no ids).

    Map landmarks ``xy`` (M, 2), moved by the optional alignment ``T`` (3, 3), are assigned one
    to one to rocks ``true_xy`` (K, 2) by the Hungarian method (Kuhn 1955; scipy's
    ``linear_sum_assignment``) on their distances, pairs farther than ``gate_m`` left unassigned.
    Returns the RMSE [m] over the assigned pairs, their number, ``map_unassigned`` (landmarks
    with no rock within the gate) and ``map_near_duplicates`` (rocks that are the nearest rock,
    within the gate, of two or more landmarks: one rock mapped twice counts once). Geometry
    cannot tell a spurious landmark from a drifted one; ``association_scores`` can, from ids.
    """
    from scipy.optimize import linear_sum_assignment

    out: dict[str, float | int] = {
        "map_rmse_m": float("nan"),
        "map_assigned": 0,
        "map_unassigned": int(len(xy)),
        "map_near_duplicates": 0,
        "map_gate_m": float(gate_m),
    }
    if len(xy) == 0 or len(true_xy) == 0:
        return out
    if T is not None:
        xy = apply_se2_points(T, xy)
    D = np.linalg.norm(xy[:, None, :] - true_xy[None, :, :], axis=2)
    big = 1e6 * (1.0 + D.max())
    i, j = linear_sum_assignment(np.where(D <= gate_m, D, big))
    ok = D[i, j] <= gate_m
    near = D.min(axis=1) <= gate_m
    counts = np.bincount(D.argmin(axis=1)[near], minlength=len(true_xy))
    out.update(
        map_rmse_m=rmse(D[i[ok], j[ok]]),
        map_assigned=int(ok.sum()),
        map_unassigned=int((~near).sum()),
        map_near_duplicates=int((counts >= 2).sum()),
    )
    return out


def association_scores(
    associations: list[Array], true_ids: list[tuple[int | None, ...]], n_landmarks: int
) -> dict[str, float | int | None]:
    """Observation-level association quality from the truth stream (read at scoring only).

    Each map landmark's identity is the majority true id of the observations associated with
    it (None, clutter, when most are clutter). Precision: the fraction of associated
    observations whose true id is a rock and equals their landmark's identity. Recall: the
    fraction of the observations of rocks that were associated with a landmark of that rock's
    identity. ``landmarks_clutter``: landmarks whose identity is clutter; ``rocks_split``: rocks
    that are the identity of two or more landmarks (mapped twice).
    """
    votes: list[dict[int | None, int]] = [{} for _ in range(n_landmarks)]
    for a, ids in zip(associations, true_ids, strict=True):
        for j, lid in zip(np.asarray(a), ids, strict=True):
            if j >= 0:
                votes[int(j)][lid] = votes[int(j)].get(lid, 0) + 1
    identity: list[int | None] = [
        max(v.items(), key=lambda kv: (kv[1], kv[0] is not None))[0] if v else None for v in votes
    ]
    n_assoc = n_right = n_rock = n_found = 0
    for a, ids in zip(associations, true_ids, strict=True):
        for j, lid in zip(np.asarray(a), ids, strict=True):
            right = j >= 0 and lid is not None and identity[int(j)] == lid
            n_assoc += int(j >= 0)
            n_right += int(right)
            n_rock += int(lid is not None)
            n_found += int(right)
    mapped = [i for i in identity if i is not None]
    split = np.unique(mapped, return_counts=True)[1] if mapped else np.zeros(0, np.int64)
    clutter = sum(1 for v, i in zip(votes, identity, strict=True) if v and i is None)
    return {
        "association_precision": n_right / n_assoc if n_assoc else None,
        "association_recall": n_found / n_rock if n_rock else None,
        "observations_associated": n_assoc,
        "observations_of_rocks": n_rock,
        "landmarks_clutter": int(clutter),
        "rocks_split": int((split >= 2).sum()),
    }


def _joined_pairs(labels: Array) -> int:
    """Pairs of entries sharing a label, labels < 0 excepted (each such entry stands alone)."""
    labels = labels[labels >= 0] if labels.ndim == 1 else labels
    if len(labels) == 0:
        return 0
    _, counts = np.unique(labels, axis=0, return_counts=True)
    return int(np.sum(counts * (counts - 1) // 2))


def pairwise_association(true_ids: Sequence[int], labels: Sequence[int]) -> dict[str, float]:
    """Pairwise "same landmark" precision and recall of ``labels`` against ``true_ids``.

    Both are per measurement (n,), ints; a label < 0 (unassociated) joins no pair, true ids are
    all real landmarks. Counts by sorting: O(n log n). Precision: the pairs both join / the
    pairs ``labels`` joins; recall: the same / the pairs ``true_ids`` joins (NaN without any
    such pair). Raises ValueError when the two differ in length.
    """
    a = np.asarray(true_ids, dtype=np.int64)
    b = np.asarray(labels, dtype=np.int64)
    if a.shape != b.shape:
        raise ValueError(f"true_ids {a.shape} and labels {b.shape} differ in length")
    true_pairs = _joined_pairs(a)
    est_pairs = _joined_pairs(b)
    keep = b >= 0
    both = _joined_pairs(np.stack([a[keep], b[keep]], axis=1)) if keep.any() else 0
    return {
        "pair_precision": both / est_pairs if est_pairs else float("nan"),
        "pair_recall": both / true_pairs if true_pairs else float("nan"),
        "pairs_true": true_pairs,
        "pairs_estimated": est_pairs,
        "pairs_agreed": both,
        "unassociated": int(np.sum(~keep)),
    }


def trajectory_metrics(est: Array, truth: Array) -> dict[str, float]:
    """Final error and ATE unaligned, origin-aligned and SE(2)-aligned; RPE per 10 m, 100 m."""
    e = position_errors(est, truth)
    eo = origin_aligned_errors(est, truth)
    Ts = umeyama_se2(est[:, :2], truth[:, :2])
    es = position_errors(apply_se2(Ts, est), truth)
    return {
        "final_error_m": float(e[-1]),
        "final_error_origin_m": float(eo[-1]),
        "ate_rmse_m": rmse(e),
        "ate_origin_rmse_m": rmse(eo),
        "ate_se2_rmse_m": rmse(es),
        "final_yaw_error_deg": float(np.rad2deg(abs(wrap_angle(est[-1, 2] - truth[-1, 2])))),
        "rpe_10m": rpe(est, truth, 10.0),
        "rpe_100m": rpe(est, truth, 100.0),
        **segment_drift(est, truth),
    }
