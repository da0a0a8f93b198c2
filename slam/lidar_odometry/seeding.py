"""The initial guess of a registration from the rover's own sensors: the odometry increment
(wheels and IMU) as a LIDAR motion, and the rule of ``guess="odometry"`` that corrects
KISS-ICP's constant-velocity prediction with it (``seeded_increment``, ``InitialGuess``).

Frames: poses and motions are (4, 4) SE(3) arrays, ``T_a_b`` mapping b into a; a motion
``T_x_a_x_b`` is frame x at time a to x at time b; ``T_base_lidar`` is the mount. Yaw is taken
about the base's z axis. The switch is a two-model test on the innovation between the models
(after multiple-model estimation, Blom & Bar-Shalom 1988, "The interacting multiple model
algorithm for systems with Markovian switching coefficients", IEEE TAC 33(8), reduced to a
hard 3-sigma test), with a CUSUM of the registrations' yaw against the IMU's (Page 1954,
"Continuous inspection schemes", Biometrika 41). Why: docs/design/lidar_odometry.md.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from roverslam.datasets.geometry import invert, planar_from_se3, rpy_to_matrix, se3, wrap_angle
from roverslam.datasets.records import OdometryStep

from ..estimate import Array
from .options import KissOptions


def _roll_pitch(step: OdometryStep) -> tuple[float, float]:
    roll = step.roll if math.isfinite(step.roll) else 0.0
    pitch = step.pitch if math.isfinite(step.pitch) else 0.0
    return float(roll), float(pitch)


def odometry_motion(steps: Sequence[OdometryStep], previous: OdometryStep | None = None) -> Array:
    """T_base_a_base_b (4, 4): the base's motion over a run of odometry samples.

    ``previous`` is the last sample before the run (its IMU yaw, roll and pitch are the attitude
    at a); without it the run's first sample is taken as the start (a reference sample,
    ``dt == 0``, at t = 0 is exactly that). Each sample moves the base by its wheel distance
    [m] along the base's x axis at the mid-sample attitude (mid yaw as in Eq. (6) of the
    paper's odometry model; the wheels are blind to slip); a sample with ``dt == 0`` is a
    reading with no motion. Roll and pitch [rad] enter where the IMU gives them (NaN: level).
    No steps: the identity.
    """
    if not steps:
        return np.eye(4)
    start = previous if previous is not None else steps[0]
    roll, pitch = roll0, pitch0 = _roll_pitch(start)
    yaw = 0.0  # relative to the start's IMU yaw
    p = np.zeros(3)
    for s in steps:
        yaw_b = yaw + float(wrap_angle(s.yaw - start.yaw - yaw))
        roll_b, pitch_b = _roll_pitch(s)
        if s.dt > 0:
            mid = rpy_to_matrix(0.5 * (roll + roll_b), 0.5 * (pitch + pitch_b), 0.5 * (yaw + yaw_b))
            p = p + float(s.distance) * mid[:, 0]
        roll, pitch, yaw = roll_b, pitch_b, yaw_b
    T_a = se3(rpy_to_matrix(roll0, pitch0, 0.0))
    return invert(T_a) @ se3(rpy_to_matrix(roll, pitch, yaw), p)


def lidar_motion(T_base_motion: Array, T_base_lidar: Array) -> Array:
    """The LIDAR's motion T_lidar_a_lidar_b (4, 4) of a base motion T_base_a_base_b (4, 4),
    under the mount T_base_lidar (4, 4)."""
    return invert(T_base_lidar) @ T_base_motion @ T_base_lidar


def base_yaw(T_lidar_motion: Array, T_base_lidar: Array | None = None) -> float:
    """The yaw [rad] about the base's z axis of a LIDAR motion (4, 4) (mount None: the
    identity)."""
    M = np.eye(4) if T_base_lidar is None else np.asarray(T_base_lidar)
    return float(planar_from_se3(M @ T_lidar_motion @ invert(M))[2])


def seeded_increment(
    velocity: Array,
    odometry: Array,
    turn_deg: float,
    speed_change: float,
    T_base_lidar: Array | None = None,
    drifted: bool = False,
) -> Array:
    """The initial increment (4, 4, lidar frame) of ``guess="odometry"``.

    KISS-ICP's constant-velocity increment ``velocity``, with the rotation of the odometry
    increment ``odometry`` (wheels and IMU, lidar frame) where their yaws about the base's z
    axis differ by more than ``turn_deg`` [deg] or ``drifted`` (the registrations' yaw has
    drifted from the IMU's), and with its translation where their distances [m] differ by
    more than ``speed_change`` of the larger. ``T_base_lidar``: the mount (None: identity).
    """
    inc = np.array(velocity, dtype=np.float64, copy=True)
    yaw_v, yaw_o = (base_yaw(T, T_base_lidar) for T in (velocity, odometry))
    if drifted or abs(float(wrap_angle(yaw_o - yaw_v))) > math.radians(turn_deg):
        inc[:3, :3] = odometry[:3, :3]
    d_v, d_o = float(np.linalg.norm(velocity[:3, 3])), float(np.linalg.norm(odometry[:3, 3]))
    if abs(d_o - d_v) > speed_change * max(d_o, d_v):
        inc[:3, 3] = odometry[:3, 3]
    return inc


class InitialGuess:
    """The initial increment of each registration under ``options.guess``, with its state:
    the last odometry sample, the yaw CUSUM and the counts of switched seeds.

    ``guess="odometry"`` tests the prediction's yaw against the IMU's twice, each at 3 sigma
    of the IMU's yaw increment noise (``imu_yaw_sigma_deg``): this scan's difference, and
    ``yaw_drift``, the sum of the IMU's yaw increments less the registered ones, forgotten
    at lambda = ``yaw_memory`` (white noise of sigma s summed so has sigma
    s / sqrt(1 - lambda^2)). Either takes the IMU's rotation and resets the sum.
    ``switches`` counts the scans whose seed took the odometry's rotation or translation.
    """

    def __init__(self, options: KissOptions, T_base_lidar: Array) -> None:
        self.opt = options
        self.T_base_lidar = T_base_lidar
        self.switches = {"rotation": 0, "translation": 0}
        self.yaw_drift = 0.0  # [rad]
        self._last_step: OdometryStep | None = None

    def odometry(self, steps: Sequence[OdometryStep], first: bool) -> Array | None:
        """The LIDAR's motion (4, 4) over the odometry samples since the previous scan (None
        for the ``first`` scan); keeps the last sample as the next call's start."""
        T = (
            None
            if first
            else lidar_motion(odometry_motion(steps, self._last_step), self.T_base_lidar)
        )
        if steps:
            self._last_step = steps[-1]
        return T

    def seed(self, velocity: Array, increment: Array | None) -> Array | None:
        """The initial increment (4, 4) from KISS-ICP's constant-velocity ``velocity`` and the
        odometry ``increment``: ``increment`` itself unless ``guess="odometry"`` (None:
        KISS-ICP's prediction), else ``seeded_increment`` at 3 sigma."""
        if increment is None or self.opt.guess != "odometry":
            return increment
        opt = self.opt
        sigma = opt.imu_yaw_sigma_deg
        drifted = abs(math.degrees(self.yaw_drift)) > 3 * sigma / math.sqrt(1.0 - opt.yaw_memory**2)
        inc = seeded_increment(
            velocity, increment, 3 * sigma, opt.speed_change, self.T_base_lidar, drifted
        )
        if not np.array_equal(inc[:3, :3], velocity[:3, :3]):
            self.switches["rotation"] += 1
            self.yaw_drift = 0.0
        self.switches["translation"] += not np.array_equal(inc[:3, 3], velocity[:3, 3])
        return inc

    def track(self, odometry: Array | None, registered: Array) -> None:
        """Add one scan's IMU yaw increment less the ``registered`` one to the forgotten sum
        (``guess="odometry"`` with an odometry increment only)."""
        if odometry is None or self.opt.guess != "odometry":
            return
        M = self.T_base_lidar
        d = float(wrap_angle(base_yaw(odometry, M) - base_yaw(registered, M)))
        self.yaw_drift = self.opt.yaw_memory * self.yaw_drift + d
