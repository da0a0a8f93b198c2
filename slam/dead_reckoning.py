"""Dead reckoning: wheel odometry and IMU yaw only, paper Eqs. (6)-(7) and Fig. 5."""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from roverslam.datasets.records import OdometryStep

from .estimate import Array, Epoch, Estimate
from .motion import (
    OdometryNoise,
    motion,
    motion_covariance,
    motion_jacobians,
    slip_odometry_inputs,
)


class DeadReckoning:
    """Propagates q = (x, y, psi) and P through odometry samples (Eqs. 6-7)."""

    def __init__(self, q0: Array, P0: Array, noise: OdometryNoise) -> None:
        self.q = np.array(q0, dtype=np.float64)
        self.P = np.array(P0, dtype=np.float64)
        self.noise = noise
        # the IMU's yaw before the first sample: its reference sample (dt == 0) when the data
        # have one, else the start heading
        self.prev_yaw = float(q0[2])
        self.prev_pitch = float("nan")  # the IMU's pitch before the next sample (slip table)

    def predict(self, steps: Sequence[OdometryStep]) -> None:
        nz = self.noise
        # the expected slip: the constant, or the slip table at the IMU's pitch
        us, sigmas, self.prev_yaw, self.prev_pitch = slip_odometry_inputs(
            steps, self.prev_yaw, self.prev_pitch, nz.yaw_mode, nz
        )
        for i, u in enumerate(us):
            F_q, F_v = motion_jacobians(self.q, u, nz.yaw_mode)
            Q = motion_covariance(
                self.q, u, nz, nz.yaw_mode, F_v, None if sigmas is None else sigmas[i]
            )
            self.q = motion(self.q, u, nz.yaw_mode)
            self.P = F_q @ self.P @ F_q.T + Q


def run_dead_reckoning(
    epochs: Sequence[Epoch], q0: Array, P0: Array, noise: OdometryNoise
) -> Estimate:
    """Dead reckoning at every epoch (observations ignored)."""
    t0 = time.perf_counter()
    dr = DeadReckoning(q0, P0, noise)
    poses = np.zeros((len(epochs), 3))
    covs = np.zeros((len(epochs), 3, 3))
    for k, ep in enumerate(epochs):
        dr.predict(ep.odometry)
        poses[k], covs[k] = dr.q, dr.P
    return Estimate(
        name="dr",
        times=np.array([e.t for e in epochs]),
        poses=poses,
        covariances=covs,
        online=poses,
        online_covariances=covs,
        runtime_s=time.perf_counter() - t0,
        n_steps=len(epochs),
    )
