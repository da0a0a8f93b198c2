"""Planar motion from a measured relative pose (LIDAR odometry as the EKF's motion input).

State q = (x [m], y [m], psi [rad]); an increment u = (dx [m], dy [m], dpsi [rad]) is the
base's motion between two epochs expressed in the earlier base frame (what
``lidar_odometry.planar_motion`` returns), with covariance C (3, 3). The motion model is the
pose composition q' = q (+) u (Smith, Self & Cheeseman 1990, "Estimating uncertain spatial
relationships in robotics", Eq. for the compounding operator; Lu & Milios 1997 use the same
model for scan-matching odometry):

    x' = x + cos(psi) dx - sin(psi) dy
    y' = y + sin(psi) dx + cos(psi) dy
    psi' = psi + dpsi

with Jacobians F_q = d q' / d q and F_u = d q' / d u, so P' = F_q P F_q^T + F_u C F_u^T.

The wheel and IMU samples of the same epoch give a second increment (``wheel_increment``:
the samples' Eq. (6) composed from the origin, their Eq. (7) covariances propagated);
``fuse`` combines two independent Gaussian increments by their information (the product of
the two densities; the yaw difference wrapped).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
from roverslam.datasets.geometry import wrap_angle
from roverslam.datasets.records import OdometryStep

from .estimate import Array, Epoch
from .lo_pose import LoPose, LoPoseModel, lo_pose_inputs
from .motion import OdometryNoise, compose_odometry, slip_odometry_inputs


def compose(q: Array, u: Array) -> Array:
    """q (+) u: the pose (3,) reached from q (3,) by the increment u (3,) in q's frame."""
    c, s = np.cos(q[2]), np.sin(q[2])
    return np.array(
        [q[0] + c * u[0] - s * u[1], q[1] + s * u[0] + c * u[1], wrap_angle(q[2] + u[2])]
    )


def compose_jacobians(q: Array, u: Array) -> tuple[Array, Array]:
    """F_q = d(q (+) u)/dq (3, 3) and F_u = d(q (+) u)/du (3, 3)."""
    c, s = np.cos(q[2]), np.sin(q[2])
    F_q = np.array(
        [
            [1.0, 0.0, -s * u[0] - c * u[1]],
            [0.0, 1.0, c * u[0] - s * u[1]],
            [0.0, 0.0, 1.0],
        ]
    )
    F_u = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return F_q, F_u


def wheel_increment(
    steps: Sequence[OdometryStep],
    prev_yaw: float,
    noise: OdometryNoise,
    prev_pitch: float = float("nan"),
) -> tuple[Array, Array, float, float]:
    """The wheel-odometry and IMU-yaw increment u (3,) of an epoch's samples, its covariance
    (3, 3) and the yaw and pitch references after them: Eqs. (6)-(7) from the origin in
    increment mode (``motion.compose_odometry``), distances scaled by (1 - s_bar), the noise
    model's expected slip (``motion.slip_odometry_inputs``)."""
    us, sigmas, yaw, pitch = slip_odometry_inputs(steps, prev_yaw, prev_pitch, "increment", noise)
    u, C = compose_odometry(us, noise, sigmas)
    return u, C, yaw, pitch


def fuse(u_a: Array, C_a: Array, u_b: Array, C_b: Array) -> tuple[Array, Array]:
    """The combination of two independent Gaussian estimates of one increment, a (finite
    covariance, possibly singular: one wheel sample leaves no lateral freedom) and b (an
    infinite variance marks a direction b does not constrain): b taken as a measurement of a,
    K = C_a (C_a + C_b)^-1, u = u_a + K (u_b - u_a) (yaw difference wrapped),
    C = C_a - K C_a, over b's finite directions. Equal to the information-weighted mean
    (C_a^-1 + C_b^-1)^-1 (C_a^-1 u_a + C_b^-1 u_b) where both are invertible."""
    u_a, C_a = np.asarray(u_a, float), np.asarray(C_a, float)
    C_b = np.asarray(C_b, float)
    ok = np.isfinite(np.diag(C_b))
    if not ok.any():
        return u_a.copy(), C_a.copy()
    d = (np.asarray(u_b, float) - u_a)[ok]
    d[-1] = wrap_angle(d[-1]) if ok[2] else d[-1]
    S = C_a[np.ix_(ok, ok)] + C_b[np.ix_(ok, ok)]
    K = np.linalg.solve(S, C_a[ok, :]).T  # C_a[:, ok] S^-1 (S symmetric)
    u = u_a + K @ d
    u[2] = wrap_angle(u[2])
    C = C_a - K @ C_a[ok, :]
    return u, 0.5 * (C + C.T)


def consistency_d2(u_a: Array, C_a: Array, u_b: Array, C_b: Array) -> float:
    """The squared Mahalanobis distance of two estimates of one increment, over b's finite
    directions (yaw difference wrapped): d^T (C_a + C_b)^-1 d, chi-square with as many degrees
    of freedom as those directions when both are right (the test of two sensors' agreement
    before fusing them; Bar-Shalom, Li & Kirubarajan 2001, Sec. 5.4)."""
    ok = np.isfinite(np.diag(np.asarray(C_b, float)))
    if not ok.any():
        return 0.0
    d = (np.asarray(u_b, float) - np.asarray(u_a, float))[ok]
    d[-1] = wrap_angle(d[-1]) if ok[2] else d[-1]
    S = (np.asarray(C_a, float) + np.asarray(C_b, float))[np.ix_(ok, ok)]
    return float(d @ np.linalg.lstsq(S, d, rcond=None)[0])


# chi-square 0.999 quantile with 3 degrees of freedom: the agreement gate of LIDAR and wheels
AGREEMENT_D2 = 16.27


def wheel_agreement(
    epochs: Sequence[Epoch],
    lidar: Sequence[tuple[Array, Array] | None],
    noise: OdometryNoise,
    prev_yaw: float,
    gate_d2: float = AGREEMENT_D2,
) -> list[tuple[Array, Array, bool]]:
    """Per epoch, the wheel increment (u, C) (``wheel_increment``) and whether the LIDAR
    increment agrees with it within ``gate_d2`` (``consistency_d2``; False where there is no
    LIDAR increment, or a registration failed). ``prev_yaw``: the filter's initial yaw
    reference (q0's heading; an IMU reference sample replaces it)."""
    out = []
    prev_pitch = float("nan")
    for ep, lo in zip(epochs, lidar, strict=True):
        u_w, C_w, prev_yaw, prev_pitch = wheel_increment(ep.odometry, prev_yaw, noise, prev_pitch)
        out.append((u_w, C_w, lo is not None and consistency_d2(u_w, C_w, *lo) <= gate_d2))
    return out


def lidar_motion_inputs(
    epochs: Sequence[Epoch],
    lidar: Sequence[tuple[Array, Array] | None],
    noise: OdometryNoise,
    prev_yaw: float,
    fusion: Literal["replace", "fuse"] = "fuse",
    gate_d2: float = AGREEMENT_D2,
) -> list[tuple[Array, Array] | None]:
    """Per epoch, the motion input of an EKF on LIDAR odometry: the LIDAR increment (u, C)
    (``replace``) or its fusion with the epoch's wheel increment (``fuse``); None (the
    wheel odometry's Eqs. 6-7) where there is no LIDAR increment, or where it disagrees with
    the wheel increment beyond ``gate_d2`` (``wheel_agreement``: a registration that failed)."""
    agree = wheel_agreement(epochs, lidar, noise, prev_yaw, gate_d2)
    out: list[tuple[Array, Array] | None] = []
    for lo, (u_w, C_w, ok) in zip(lidar, agree, strict=True):
        if not ok or lo is None:
            out.append(None)
        else:
            out.append(lo if fusion == "replace" else fuse(u_w, C_w, *lo))
    return out


def lidar_pose_inputs(
    epochs: Sequence[Epoch],
    lidar: Sequence[tuple[Array, Array] | None],
    y: Array,
    noise: OdometryNoise,
    prev_yaw: float,
    model: LoPoseModel | None = None,
    gate_d2: float = AGREEMENT_D2,
) -> list[LoPose]:
    """Per epoch, the LIDAR odometry as a pose measurement in its map frame (``lo_pose``):
    ``y`` (N, 3) the registration's planar base poses, ``lidar`` its increments (None where
    it was not registered or checked). A registration is accepted where its increment agrees
    with the wheel increment (``wheel_agreement``), as in ``lidar_motion_inputs``; elsewhere
    the map frame takes the wheels' increment error."""
    agree = wheel_agreement(epochs, lidar, noise, prev_yaw, gate_d2)
    accepted = [ok for _, _, ok in agree]
    C_wheel = [C_w for _, C_w, _ in agree]
    disagreement = [
        None if lo is None or ok else np.asarray(lo[0]) - u_w
        for lo, (u_w, _, ok) in zip(lidar, agree, strict=True)
    ]
    return lo_pose_inputs(np.asarray(y), accepted, C_wheel, disagreement, model or LoPoseModel())
