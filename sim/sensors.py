"""Proprioception: wheel odometry and the IMU, as the rover measures them (paper Sec. IV).

- Wheel odometry: the distance the wheels' angular speeds imply over each sample,
  d = R_w int mean_i(Omega_i) dt, so it cannot see slip (paper Sec. IV: "WO does not include any
  information on the wheel slippage"), plus N(0, sigma_d^2) per sample (sigma_d = 3 cm).
- IMU yaw (``imu.yaw_mode``): ``increment``: the measured heading is a random walk from the
  IMU's own reading at t = 0, each sample's true yaw increment plus N(0, sigma_psi^2);
  ``absolute``: the true heading plus N(0, sigma_psi^2) (sigma_psi = 0.8 deg). Yaw is wrapped to
  [-pi, pi). The reading at t = 0 (true heading plus N(0, sigma_psi^2)) is the stream's first
  sample, with dt = 0 and no distance: estimators take their heading increments from it, so
  nothing in the stream is referenced to the true initial pose.
- IMU roll and pitch (ZYX Euler angles of the base): the gravity-referenced tilt from the
  accelerometers, the true angles plus N(0, sigma_tilt^2) per sample, independent (a tilt
  estimate is not integrated, so its error does not grow).
The samples after the reference end at t = k period_s, k = 1, 2, ...
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.config import Sensors
from roverslam.datasets.geometry import wrap_angle
from roverslam.datasets.records import OdometryStep

Array = NDArray[np.float64]


def roll_pitch(poses: Array) -> tuple[Array, Array]:
    """(N,) roll and (N,) pitch [rad], ZYX Euler angles of (N, 4, 4) poses."""
    R = np.asarray(poses)[:, :3, :3]
    return np.arctan2(R[:, 2, 1], R[:, 2, 2]), np.arcsin(np.clip(-R[:, 2, 0], -1.0, 1.0))


def odometry_stream(
    t: Array,
    wheel_distance: Array,
    yaw: Array,
    cfg: Sensors,
    rng: np.random.Generator,
    attitude: tuple[Array, Array, Array] | None = None,
) -> tuple[OdometryStep, ...]:
    """The reference sample at t = 0, then a sample every ``cfg.odometry.period_s``, from dense
    truth.

    ``t`` (N,) [s] increasing from 0, ``wheel_distance`` (N,) [m] cumulative distance implied by
    the wheel speeds, ``yaw`` (N,) [rad] true unwrapped heading, all at the same times;
    ``attitude`` (times [s], roll [rad], pitch [rad]) the true tilt (None: not measured, NaN).
    """
    period = cfg.odometry.period_s
    n = int(math.floor(t[-1] / period + 1e-9))
    ts = period * np.arange(0, max(n, 0) + 1)
    d = np.interp(ts, t, wheel_distance)
    psi = np.interp(ts, t, yaw)
    dd = np.diff(d, prepend=d[0])  # 0 for the reference sample
    dd[1:] += rng.normal(0.0, cfg.odometry.sigma_d_m, n)
    sig = math.radians(cfg.imu.sigma_yaw_deg)
    noise = rng.normal(0.0, sig, n + 1)
    if cfg.imu.yaw_mode == "increment":
        meas = psi[0] + np.cumsum(np.diff(psi, prepend=psi[0]) + noise)
    else:
        meas = psi + noise
    meas = wrap_angle(meas)
    roll = pitch = np.full(n + 1, np.nan)
    if attitude is not None:
        sig_tilt = math.radians(cfg.imu.sigma_tilt_deg)
        t_a, r_a, p_a = attitude
        roll = np.interp(ts, t_a, r_a) + rng.normal(0.0, sig_tilt, n + 1)
        pitch = np.interp(ts, t_a, p_a) + rng.normal(0.0, sig_tilt, n + 1)
    dts = np.full(n + 1, period)
    dts[0] = 0.0
    return tuple(
        OdometryStep(
            t=float(ti),
            dt=float(h),
            distance=float(di),
            yaw=float(yi),
            roll=float(r),
            pitch=float(p),
        )
        for ti, h, di, yi, r, p in zip(ts, dts, dd, meas, roll, pitch, strict=True)
    )
