"""Proprioception sampled as the rover drives: the odometry and IMU samples of
``sensors.odometry_stream``, drawn epoch by epoch from a running ``stepping.RoverStepper``.

The noise model is ``sensors``' (wheel distance plus N(0, sigma_d^2) per sample; IMU yaw a
random walk of the true increments plus N(0, sigma_psi^2), or the true heading plus it;
roll and pitch the true tilt plus N(0, sigma_tilt^2)), with the reference sample at t = 0.
The draws differ from ``odometry_stream``'s (which draws every sample's distance noise, then
every yaw noise, ... at once): here each sample draws its own (distance, yaw, roll, pitch) in
turn from one generator, so a run cut into epochs at any times gives the same samples.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.config import Sensors
from roverslam.datasets.geometry import wrap_angle
from roverslam.datasets.records import OdometryStep

from .sensors import roll_pitch
from .stepping import StepRecord

Array = NDArray[np.float64]


class OnlineOdometry:
    """The samples of a running traverse's ``StepRecord``, noise from ``rng``."""

    def __init__(self, cfg: Sensors, rng: np.random.Generator) -> None:
        self.cfg, self.rng = cfg, rng
        self.k = 0  # samples taken (the reference sample is k = 0)
        self.meas_yaw = math.nan  # the IMU's running heading (increment mode)
        self.prev_yaw = math.nan  # the true heading at the previous sample
        self._i = self._j = 0  # where the record's dense and truth lists are still needed

    def samples_until(self, record: StepRecord, t_s: float) -> tuple[OdometryStep, ...]:
        """The samples with times in (last sample, ``t_s``] [s], from ``record`` (which must
        reach ``t_s``)."""
        period = self.cfg.odometry.period_s
        n_end = int(math.floor(t_s / period + 1e-9))
        if n_end < self.k:
            return ()
        # only the record's tail since the previous sample (the lists grow all run long)
        i, j = self._i, self._j
        times = np.array(record.times[i:])
        dist, yaw_true = np.array(record.dist[i:]), np.array(record.yaw[i:])
        ts = period * np.arange(self.k, n_end + 1, dtype=np.float64)
        d_now = np.interp(ts, times, dist)
        d_prev = np.interp(period * (self.k - 1), times, dist) if self.k else 0.0
        psi = np.interp(ts, times, yaw_true)
        tt = np.array(record.tt[j:])
        roll, pitch = roll_pitch(np.array(record.T[j:]))
        roll_t, pitch_t = np.interp(ts, tt, roll), np.interp(ts, tt, pitch)
        self._i = i + max(int(np.searchsorted(times, ts[-1], side="right")) - 2, 0)
        self._j = j + max(int(np.searchsorted(tt, ts[-1], side="right")) - 2, 0)
        sig_d = self.cfg.odometry.sigma_d_m
        sig_y = math.radians(self.cfg.imu.sigma_yaw_deg)
        sig_t = math.radians(self.cfg.imu.sigma_tilt_deg)
        out = []
        for m, t in enumerate(ts):
            ref = self.k == 0
            dd = 0.0 if ref else float(d_now[m] - (d_now[m - 1] if m else d_prev))
            dd += 0.0 if ref else float(self.rng.normal(0.0, sig_d))
            e_yaw = float(self.rng.normal(0.0, sig_y))
            if self.cfg.imu.yaw_mode == "increment":
                inc = 0.0 if ref else float(psi[m]) - self.prev_yaw
                self.meas_yaw = (float(psi[m]) if ref else self.meas_yaw) + inc + e_yaw
                yaw = self.meas_yaw
            else:
                yaw = float(psi[m]) + e_yaw
            self.prev_yaw = float(psi[m])
            r = float(roll_t[m]) + float(self.rng.normal(0.0, sig_t))
            p = float(pitch_t[m]) + float(self.rng.normal(0.0, sig_t))
            step = OdometryStep(
                t=float(t),
                dt=0.0 if ref else period,
                distance=dd,
                yaw=float(wrap_angle(yaw)),
                roll=r,
                pitch=p,
            )
            out.append(step)
            self.k += 1
        return tuple(out)
