"""A KISS-ICP run over a dataset's frames as an ``Estimate`` (``run_kiss_icp``,
``kiss_estimate``), and KISS-ICP's poses as the rover's planar poses (``rover_poses``,
``map_frame_poses``).

KISS-ICP returns T_lidar0_lidark; the rover's pose is
T_world_base_k = T_world_base_0 T_base_lidar T_lidar0_lidark T_lidar_base, with T_world_base_0
the initial pose estimate, and its planar view (x [m], y [m], yaw [rad]).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Sequence

import numpy as np
from roverslam.datasets.dataset import Frame
from roverslam.datasets.geometry import (
    invert,
    planar_from_se3,
    rpy_to_matrix,
    se3,
    se3_from_planar,
)

from ..estimate import Array, Estimate
from .driver import KissOdometry
from .options import KissOptions
from .preprocess import GroundMask, needs_deskew


def map_frame_poses(
    T_lidar0_lidar: Array, T_base_lidar: Array, roll_pitch0: tuple[float, float] | None = None
) -> Array:
    """Planar base poses (N, 3) in the registration's map frame (the first base pose, levelled
    by its IMU roll and pitch [rad] where given and finite) from KISS-ICP's poses
    (N, 4, 4): ekf-lo's pose measurements (``lo_pose``)."""
    T = T_base_lidar @ np.asarray(T_lidar0_lidar).reshape(-1, 4, 4) @ invert(T_base_lidar)
    if roll_pitch0 is not None and all(math.isfinite(a) for a in roll_pitch0):
        T = se3(rpy_to_matrix(roll_pitch0[0], roll_pitch0[1], 0.0)) @ T
    return planar_from_se3(T)


def rover_poses(T_lidar0_lidar: Array, q0: Array, T_base_lidar: Array) -> Array:
    """Planar rover poses (N, 3), world frame, from KISS-ICP's poses (N, 4, 4) and the initial
    planar pose q0 (3,)."""
    T0 = se3_from_planar(q0[0], q0[1], q0[2]) @ T_base_lidar
    return planar_from_se3(T0 @ T_lidar0_lidar @ invert(T_base_lidar))


def odometry_notes(odo: KissOdometry) -> dict[str, object]:
    """What an estimate records of a run: the options, fallbacks, seed switches, tilt resets
    and the median registration points a scan."""
    n = len(odo.source_points)
    return {
        "kiss_options": odo.opt.notes(),
        "deskew": odo.deskew,
        "no_ground": odo.opt.no_ground,
        "no_ground_fallbacks": odo.fallbacks,
        "odometry_fallbacks": odo.odometry_fallbacks,
        "seed_switches": dict(odo.seed_switches),
        "tilt_resets": odo.tilt_resets,
        "scans": n,
        "source_points_median": float(np.median(odo.source_points)) if n else 0.0,
    }


def kiss_estimate(
    name: str,
    odo: KissOdometry,
    times: Sequence[float],
    T_lidar0_lidar: Array,
    q0: Array,
    T_base_lidar: Array,
    runtime_s: float,
) -> Estimate:
    """A KISS-ICP run as an Estimate: the scans' times [s], rover poses from q0
    (``rover_poses``; online and final alike), the runtime [s] and ``odometry_notes``."""
    poses = rover_poses(np.asarray(T_lidar0_lidar).reshape(-1, 4, 4), q0, T_base_lidar)
    return Estimate(
        name=name,
        times=np.asarray(times, dtype=np.float64),
        poses=poses,
        online=poses,
        runtime_s=runtime_s,
        n_steps=len(poses),
        notes=odometry_notes(odo),
    )


def run_kiss_icp(
    frames: Iterable[Frame],
    q0: Array,
    T_base_lidar: Array,
    options: KissOptions = KissOptions(),  # noqa: B008 (frozen)
    name: str = "kiss-icp",
    ground_mask: GroundMask | None = None,
) -> Estimate:
    """KISS-ICP over the frames that hold a scan, as rover poses from the initial pose q0 (3,)
    (``KissOdometry.register_frame`` each; deskewed where ``needs_deskew`` says so for the
    first scan and the median interval). ``ground_mask``: as ``KissOdometry`` takes it."""
    frames = [f for f in frames if f.scan is not None]
    t = [f.t for f in frames]
    interval = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    deskew = bool(frames) and needs_deskew(frames[0].scan, interval)  # type: ignore[arg-type]
    odo = KissOdometry(options, deskew, ground_mask=ground_mask, T_base_lidar=T_base_lidar)
    t0 = time.perf_counter()
    Ts = [odo.register_frame(f) for f in frames]
    return kiss_estimate(name, odo, t, np.array(Ts), q0, T_base_lidar, time.perf_counter() - t0)
