"""LIDAR odometry with KISS-ICP (Vizzo et al. 2023, "KISS-ICP: In Defense of Point-to-Point
ICP", IEEE RA-L 8(2)); the only package importing ``kiss_icp``.

- ``options``: ``KissOptions`` (the rover and car presets) and KISS-ICP's config of them.
- ``preprocess``: the ground removed, the per-point times passed on or not.
- ``seeding``: the odometry as a LIDAR motion and the initial guess it gives.
- ``checks``: a registration's own quality and the check of a seeded one.
- ``tilt``: the tilt gate against the IMU's roll and pitch.
- ``driver``: ``KissOdometry``, KISS-ICP's steps one scan at a time with the above.
- ``increments``: registered increments as planar motions with a covariance.
- ``pipeline``: a run over a dataset's frames as an ``Estimate``.

Design notes, rejected alternatives and measured figures: docs/design/lidar_odometry.md.
"""

from .checks import (
    Registration,
    check_registration,
    registration_quality,
    residual_jacobian,
    rotation_angle,
)
from .driver import KissOdometry
from .increments import lidar_increments, planar_motion
from .options import Guess, KissOptions, kiss_config
from .pipeline import kiss_estimate, map_frame_poses, odometry_notes, rover_poses, run_kiss_icp
from .preprocess import GroundMask, deskew_stamps, needs_deskew, remove_ground
from .seeding import InitialGuess, base_yaw, lidar_motion, odometry_motion, seeded_increment
from .tilt import TiltGate

__all__ = [
    "GroundMask",
    "Guess",
    "InitialGuess",
    "KissOdometry",
    "KissOptions",
    "Registration",
    "TiltGate",
    "base_yaw",
    "check_registration",
    "deskew_stamps",
    "kiss_config",
    "kiss_estimate",
    "lidar_increments",
    "lidar_motion",
    "map_frame_poses",
    "needs_deskew",
    "odometry_motion",
    "odometry_notes",
    "planar_motion",
    "registration_quality",
    "remove_ground",
    "residual_jacobian",
    "rotation_angle",
    "rover_poses",
    "run_kiss_icp",
    "seeded_increment",
]
