"""Proprioception: wheel odometry and IMU yaw, as the rover measures them (paper Sec. IV).

- Wheel odometry: the distance the wheels' angular speeds imply over each sample,
  d = R_w int mean_i(Omega_i) dt, so it cannot see slip (paper Sec. IV: "WO does not include any
  information on the wheel slippage"), plus N(0, sigma_d^2) per sample (sigma_d = 3 cm).
- IMU yaw (``imu.yaw_mode``): ``increment``: the measured heading is a random walk, each
  sample's true yaw increment plus N(0, sigma_psi^2); ``absolute``: the true heading plus
  N(0, sigma_psi^2) (sigma_psi = 0.8 deg). Yaw is wrapped to [-pi, pi).
The first sample ends at t = period_s (contracts.md).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.config import Sensors
from roverslam.datasets.geometry import wrap_angle
from roverslam.datasets.records import OdometryStep

Array = NDArray[np.float64]


def odometry_stream(
    t: Array, wheel_distance: Array, yaw: Array, cfg: Sensors, rng: np.random.Generator
) -> tuple[OdometryStep, ...]:
    """Odometry samples every ``cfg.odometry.period_s`` from dense truth.

    ``t`` (N,) [s] increasing from 0, ``wheel_distance`` (N,) [m] cumulative distance implied by
    the wheel speeds, ``yaw`` (N,) [rad] true unwrapped heading, all at the same times.
    """
    period = cfg.odometry.period_s
    n = int(math.floor(t[-1] / period + 1e-9))
    if n <= 0:
        return ()
    ts = period * np.arange(1, n + 1)
    d = np.interp(ts, t, wheel_distance)
    psi = np.interp(ts, t, yaw)
    dd = np.diff(np.concatenate([[np.interp(0.0, t, wheel_distance)], d]))
    dd = dd + rng.normal(0.0, cfg.odometry.sigma_d_m, n)
    sig = math.radians(cfg.imu.sigma_yaw_deg)
    noise = rng.normal(0.0, sig, n)
    if cfg.imu.yaw_mode == "increment":
        meas = float(np.interp(0.0, t, yaw)) + np.cumsum(
            np.diff(np.concatenate([[yaw[0]], psi])) + noise
        )
    else:
        meas = psi + noise
    meas = wrap_angle(meas)
    return tuple(
        OdometryStep(t=float(ti), dt=period, distance=float(di), yaw=float(yi))
        for ti, di, yi in zip(ts, dd, meas, strict=True)
    )
