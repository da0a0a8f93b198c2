"""KISS-ICP's settings and our variants' switches (``KissOptions``, two presets), and the
KISS-ICP configuration object they stand for (``kiss_config``).

KISS-ICP: Vizzo et al. 2023, "KISS-ICP: In Defense of Point-to-Point ICP", IEEE RA-L 8(2);
its configuration is ``kiss_icp.config.KISSConfig`` (KISS-ICP 1.3).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

from kiss_icp.config import KISSConfig

Guess = Literal["velocity", "odometry", "wheel"]


@dataclass(frozen=True, slots=True)
class KissOptions:
    """KISS-ICP's settings (defaults: the rover preset, ``rover``) and our variants' switches.

    Units are in the names (m, deg). ``guess`` picks each registration's initial guess:
    ``"velocity"`` KISS-ICP's constant-velocity prediction, ``"odometry"`` that prediction
    corrected by the wheels and IMU (``seeding.InitialGuess``), ``"wheel"`` the odometry
    increment alone. ``no_ground`` registers without the ground (``KissOdometry`` then needs a
    ground mask). ``min_constraint`` and ``max_deviation_*`` check seeded registrations
    (``checks.check_registration``); ``tilt_gate_sigma`` gates every pose's roll and pitch
    (``tilt.TiltGate``). Why the preset's values: docs/design/lidar_odometry.md.
    """

    max_range_m: float = 80.0  # returns beyond are dropped (data.max_range), map radius too
    min_range_m: float = 1.0  # the rover's own mast and deck (data.min_range)
    voxel_size_m: float | None = None  # map voxel (mapping.voxel_size); None: max_range / 100
    initial_threshold_m: float = 2.0  # adaptive threshold before any motion was seen
    fixed_threshold_m: float | None = None  # a fixed threshold instead of the adaptive one
    min_motion_m: float = 0.1  # model deviations below this do not update the threshold
    max_points_per_voxel: int = 5  # map points per voxel (the car preset keeps 20)
    max_iterations: int = 500  # ICP iterations per scan (registration.max_num_iterations)
    convergence: float = 1e-4  # ICP stops when the update's norm falls below this
    max_threads: int = 1  # one: the same scans give the same bits (threaded sums reorder)
    no_ground: bool = False
    guess: Guess = "velocity"  # constant velocity, it corrected by the odometry, or the odometry
    imu_yaw_sigma_deg: float = 0.8  # "odometry": the IMU's yaw increment noise per scan
    yaw_memory: float = 0.8  # "odometry": forgetting factor of the yaw discrepancy's sum
    speed_change: float = 0.5  # "odometry": the wheels' translation past this relative change
    # the checks of a seeded registration; the deviation limits are off by default
    min_constraint: float = 1e-4  # degenerate below: see ``Registration.constraint``
    max_deviation_m: float = math.inf  # registration this far from the guess: rejected
    max_deviation_deg: float = math.inf  # or turned this far from it
    # the tilt gate: a pose whose roll or pitch parts from the IMU's by more than
    # tilt_gate_sigma sigma takes the IMU's (``tilt.TiltGate``)
    imu_tilt_sigma_deg: float = 0.2  # the IMU's roll and pitch noise per sample
    tilt_gate_sigma: float = math.inf  # off by default

    @classmethod
    def rover(cls, **changes: object) -> KissOptions:
        """The preset for the paper's rover scene (the defaults), with ``changes``."""
        return dataclasses.replace(cls(), **changes)

    @classmethod
    def car_default(cls, **changes: object) -> KissOptions:
        """KISS-ICP 1.3's own defaults for a car LIDAR (``kiss_icp.config``: 20 points per
        voxel, initial threshold 2 m; ``load_config``: voxel = max_range / 100), with the
        paper's 80 m range and ``changes``."""
        car = cls(
            max_range_m=80.0,
            voxel_size_m=None,  # max_range / 100
            initial_threshold_m=2.0,
            fixed_threshold_m=None,
            min_motion_m=0.1,
            max_points_per_voxel=20,
            max_iterations=500,
            convergence=1e-4,
        )
        return dataclasses.replace(car, **changes)

    @property
    def voxel_m(self) -> float:
        """The voxel size in effect [m]."""
        return self.voxel_size_m or self.max_range_m / 100.0

    def notes(self) -> dict[str, object]:
        """The options as plain values (for an estimate's notes), the voxel size in effect."""
        d = dataclasses.asdict(self)
        d["voxel_size_m"] = self.voxel_m
        return d


def kiss_config(opt: KissOptions, deskew: bool) -> KISSConfig:
    """KISS-ICP's configuration of ``opt`` (what its ``load_config`` would build), with
    per-point deskewing on where ``deskew``."""
    cfg = KISSConfig()
    cfg.data.max_range = opt.max_range_m
    cfg.data.min_range = opt.min_range_m
    cfg.data.deskew = deskew
    cfg.mapping.voxel_size = opt.voxel_m
    cfg.mapping.max_points_per_voxel = opt.max_points_per_voxel
    cfg.registration.max_num_iterations = opt.max_iterations
    cfg.registration.convergence_criterion = opt.convergence
    cfg.registration.max_num_threads = opt.max_threads
    cfg.adaptive_threshold.initial_threshold = opt.initial_threshold_m
    cfg.adaptive_threshold.min_motion_th = opt.min_motion_m
    cfg.adaptive_threshold.fixed_threshold = opt.fixed_threshold_m
    return cfg
