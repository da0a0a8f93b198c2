"""Trajectory and map metrics, our own code (evo is GPL and only an optional cross-check).

Poses are planar (N, 3) (x [m], y [m], psi [rad]) at matching times.

- Unaligned: the estimate as it is. Origin-aligned: the estimate moved by the SE(2) transform
  that puts its first pose on the true first pose (the initial offset drawn from P0 cannot be
  observed and dominates unaligned errors). SE(2)-aligned: the least-squares rotation and
  translation of the positions (Umeyama 1991 / Horn 1987, no scale, in 2-D).
- RPE over Delta metres: for each i, the first j whose travelled distance exceeds the i-th by
  Delta; the error of the relative translation T_i^-1 T_j (Geiger et al. 2012, KITTI odometry).
- NEES (vehicle, 3 dof) and NIS (2 dof per observation) with two-sided 95 % chi^2 bounds of their
  mean over N samples: chi^2_{N dof}(0.025) / N, chi^2_{N dof}(0.975) / N (Bar-Shalom, Li &
  Kirubarajan 2001, Sec. 5.4).
"""

from __future__ import annotations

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


def nees(est: Array, covs: Array, truth: Array) -> Array:
    """(N,) vehicle NEES e^T P^-1 e, e = truth - estimate (yaw wrapped)."""
    e = truth - est
    e[:, 2] = wrap_angle(e[:, 2])
    return np.einsum("ni,ni->n", e, np.linalg.solve(covs, e[:, :, None])[..., 0])


def chi2_mean_bounds(n: int, dof: int, prob: float = 0.95) -> tuple[float, float]:
    """Two-sided bounds of the mean of n chi^2_dof samples."""
    a = (1.0 - prob) / 2.0
    return float(chi2.ppf(a, n * dof) / n), float(chi2.ppf(1.0 - a, n * dof) / n)


def sqrt_det(covs: Array) -> Array:
    """(N,) sqrt(det P) of the vehicle covariance (paper Fig. 7b)."""
    return np.sqrt(np.maximum(np.linalg.det(covs), 0.0))


def map_rmse(
    xy: Array, source: Array, true_xy: Array, true_ids: Array, T: Array | None = None
) -> tuple[float, int]:
    """RMSE [m] of the map landmarks against the true rocks (paired by source id, else the
    nearest rock) after the optional alignment T; and the number of landmarks paired."""
    if len(xy) == 0 or len(true_xy) == 0:
        return float("nan"), 0
    if T is not None:
        xy = apply_se2_points(T, xy)
    index = {int(i): k for k, i in enumerate(true_ids)}
    err = []
    for p, sid in zip(xy, source, strict=True):
        k = index.get(int(sid))
        if k is None:
            k = int(np.argmin(np.linalg.norm(true_xy - p, axis=1)))
        err.append(np.linalg.norm(true_xy[k] - p))
    return rmse(np.array(err)), len(err)


def trajectory_metrics(est: Array, truth: Array) -> dict[str, float]:
    """Final error and ATE unaligned, origin-aligned and SE(2)-aligned; RPE per 10 m, 100 m."""
    e = position_errors(est, truth)
    To = origin_alignment(est, truth)
    eo = position_errors(apply_se2(To, est), truth)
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
    }
