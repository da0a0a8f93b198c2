"""The tilt gate: a registered pose whose roll or pitch parts from the IMU's
gravity-referenced tilt takes the IMU's (``TiltGate``).

An IMU's tilt from its accelerometers does not drift (as on the Mars Exploration Rovers: Ali
et al. 2005, "Attitude and position estimation on the Mars Exploration Rovers", IEEE SMC); a
registration's is only as good as its points constrain it. Why and what it buys:
docs/design/lidar_odometry.md.
"""

from __future__ import annotations

import math

import numpy as np
from roverslam.datasets.geometry import invert, rpy_to_matrix, se3

from ..estimate import Array


class TiltGate:
    """Holds a sequence of registered poses T_lidar0_lidark to the IMU's roll and pitch.

    The test is on d = registered tilt - IMU tilt (roll and pitch of the base [rad]), in the
    first scan's level frame (its IMU roll and pitch, yaw zero). While the registrations hold,
    d is the map frame's own tilt against gravity (a constant) plus the IMU's noise; its mean
    over the last ``WINDOW`` accepted scans estimates that constant. A pose whose d parts from
    the mean by more than ``gate_sigma`` sigma (sigma: ``imu_tilt_sigma_deg`` [deg] per
    sample, with the mean's own) takes the IMU's tilt plus the mean, its yaw and position
    kept (counted in ``resets``). ``gate_sigma`` infinite: the gate is off.
    ``T_base_lidar`` (4, 4): the mount.
    """

    WINDOW = 20  # scans in the running mean of the map frame's tilt

    def __init__(self, gate_sigma: float, imu_tilt_sigma_deg: float, T_base_lidar: Array) -> None:
        self.gate_sigma = gate_sigma
        self.imu_tilt_sigma_deg = imu_tilt_sigma_deg
        self.T_base_lidar = T_base_lidar
        self.resets = 0  # poses given the IMU's roll and pitch
        self._T_level_lidar0: Array | None = None  # the first scan's level frame
        self._offset = np.zeros(2)  # the map frame's roll and pitch against the IMU's [rad]
        self._n = 0  # the scans in that mean

    def level(self, pose: Array, roll_pitch: tuple[float, float] | None) -> Array:
        """``pose`` (T_lidar0_lidark, 4, 4) itself, or, where its roll or pitch fails the gate
        against the IMU's ``roll_pitch`` [rad], a new pose with the IMU's tilt plus the map
        frame's. Passes ``pose`` through where the gate is off or ``roll_pitch`` is None or
        not finite; the first gated call defines the level frame."""
        if not math.isfinite(self.gate_sigma):
            return pose
        if roll_pitch is None or not all(math.isfinite(a) for a in roll_pitch):
            return pose
        M = self.T_base_lidar
        if self._T_level_lidar0 is None:  # the first scan defines the level frame
            self._T_level_lidar0 = se3(rpy_to_matrix(*roll_pitch, 0.0)) @ M
        T = self._T_level_lidar0 @ pose @ invert(M)  # T_level_base_k
        R = T[:3, :3]
        roll, pitch = math.atan2(R[2, 1], R[2, 2]), math.asin(max(-1.0, min(1.0, -R[2, 0])))
        imu = np.asarray(roll_pitch, dtype=np.float64)
        d = np.array([roll, pitch]) - imu  # the map frame's tilt, plus the IMU's noise
        n = min(self._n, self.WINDOW)
        sigma = math.radians(self.imu_tilt_sigma_deg) * math.sqrt(1.0 + 1.0 / max(n, 1))
        if n and np.max(np.abs(d - self._offset)) > self.gate_sigma * sigma:
            self.resets += 1
            yaw = math.atan2(R[1, 0], R[0, 0])
            T_new = se3(rpy_to_matrix(*(imu + self._offset), yaw), T[:3, 3])
            return invert(self._T_level_lidar0) @ T_new @ M
        self._n += 1
        self._offset = self._offset + (d - self._offset) / min(self._n, self.WINDOW)
        return pose
