"""Registered LIDAR increments as planar motions of the base with a covariance
(``planar_motion``, ``lidar_increments``): the motion input of a filter taking LIDAR
odometry.

A planar motion u = (dx [m], dy [m], dyaw [rad]) is the base's motion between two scans in the
earlier base frame; its covariance is (3, 3) in those units.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from roverslam.datasets.geometry import invert, planar_from_se3

from ..estimate import Array
from .checks import Registration

FLOOR = (0.01, 0.01, float(np.deg2rad(0.05)))  # (dx [m], dy [m], dyaw [rad]) std added


def _skew(v: Array) -> Array:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def planar_motion(
    T_prev_cur_lidar: Array,
    registration: Registration | None,
    T_base_lidar: Array,
    inflation: float = 4.0,
    floor: tuple[float, float, float] = FLOOR,
) -> tuple[Array, Array]:
    """Planar motion u (3,) of the base between two scans, in the earlier base frame, and its
    covariance (3, 3), from one registered LIDAR increment T_prev_cur_lidar (4, 4) under the
    mount T_base_lidar (4, 4).

    Covariance: the registration minimises sum_i (n_i . (T p_i - q_i))^2 over T; at the
    solution, with independent residuals of variance sigma^2, the Gauss-Newton (Laplace)
    approximation gives Cov(xi) = sigma^2 (JᵀJ)^-1 for the right perturbation xi of the
    scan's pose (``Registration.H``; the map taken as fixed). That ignores correspondence
    errors and the correlation of neighbouring residuals, so it is optimistic (Censi 2007,
    "An accurate closed-form estimate of ICP's covariance", ICRA): it is multiplied by
    ``inflation`` (roughly the registration points sharing one surface patch) and ``floor``
    standard deviations are added. xi maps to the base by the adjoint of T_base_lidar, and to
    (dx, dy, dyaw) by d(t)/d(v) = R, d(yaw)/d(w) = R[2]. A missing registration, one with
    fewer than 6 correspondences or an ill-conditioned H (cond > 1e12) gives the floor plus
    an infinite diagonal: use the odometry's covariance then.
    """
    T_base = T_base_lidar @ T_prev_cur_lidar @ invert(T_base_lidar)
    u = planar_from_se3(T_base)
    cov = np.diag(np.square(floor))
    if registration is None or registration.n < 6:
        return u, cov + np.diag([np.inf, np.inf, np.inf])
    H = registration.H
    C_l = registration.sigma2_m2 * np.linalg.pinv(H) * inflation
    if np.linalg.cond(H) > 1e12:
        return u, cov + np.diag([np.inf, np.inf, np.inf])
    # right perturbation of the lidar increment -> of the base increment: Ad(T_base_lidar)
    Rm, tm = T_base_lidar[:3, :3], T_base_lidar[:3, 3]
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = Rm
    Ad[:3, 3:] = _skew(tm) @ Rm
    Ad[3:, 3:] = Rm
    C_b = Ad @ C_l @ Ad.T
    R = T_base[:3, :3]
    G = np.zeros((3, 6))
    G[:2, :3] = R[:2]
    G[2, 3:] = R[2]
    return u, G @ C_b @ G.T + cov


def lidar_increments(
    T_lidar0_lidar: Array,
    registrations: Sequence[Registration | None],
    T_base_lidar: Array,
    floor: tuple[float, float, float] = FLOOR,
) -> list[tuple[Array, Array] | None]:
    """Per scan: the base's planar increment since the previous scan and its covariance
    (``planar_motion`` with ``floor``) from KISS-ICP's poses T_lidar0_lidar (N, 4, 4) and the
    scans' checked registrations (N,); None for the first scan and wherever the registration
    was not checked, fell back to the odometry, or leaves a direction unconstrained."""
    out: list[tuple[Array, Array] | None] = [None]
    for k in range(1, len(T_lidar0_lidar)):
        reg = registrations[k]
        if reg is None or reg.fallback:
            out.append(None)
            continue
        T = invert(T_lidar0_lidar[k - 1]) @ T_lidar0_lidar[k]
        u, C = planar_motion(T, reg, T_base_lidar, floor=floor)
        out.append((u, C) if np.all(np.isfinite(C)) else None)
    return out
