"""What the estimators assume: the initial covariance (paper Sec. IV), the slip and
landmark-walk terms beyond the paper's noise model, KISS-ICP's settings. How the defaults
were chosen: docs/design/scenario_defaults.md."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from .base import OURS, PAPER_SEC_IV, _Model, cite

_CALIBRATED = "calibrated on seeds 2001-2010 (docs/design/scenario_defaults.md)"
_KISS_PRESET = "unset: the rover preset of slam/lidar_odometry (KissOptions)"


class InitialCovariance(_Model):
    """Paper Sec. IV: P_0 = diag(sigma_x, sigma_y, sigma_yaw)^2 of the start pose."""

    sigma_x_m: float = Field(5.0, ge=0.0, json_schema_extra=cite(PAPER_SEC_IV))
    sigma_y_m: float = Field(5.0, ge=0.0, json_schema_extra=cite(PAPER_SEC_IV))
    sigma_yaw_deg: float = Field(0.001, ge=0.0, json_schema_extra=cite(PAPER_SEC_IV))


class LidarOdometry(_Model):
    """KISS-ICP's settings for the LIDAR-odometry variants (``slam/lidar_odometry/``,
    ``KissOptions``; the ``kiss-icp-car`` variant keeps KISS-ICP's car default). Unset (None):
    the rover preset's value."""

    voxel_size_m: float | None = Field(
        None, gt=0.0, description="map voxel size", json_schema_extra=cite(_KISS_PRESET)
    )
    max_range_m: float | None = Field(
        None, gt=0.0, description="returns beyond are dropped", json_schema_extra=cite(_KISS_PRESET)
    )
    initial_threshold_m: float | None = Field(
        None, gt=0.0, description="adaptive threshold", json_schema_extra=cite(_KISS_PRESET)
    )
    fixed_threshold_m: float | None = Field(
        None, gt=0.0, description="fixed threshold", json_schema_extra=cite(_KISS_PRESET)
    )
    min_motion_m: float | None = Field(
        None, ge=0.0, description="threshold update gate", json_schema_extra=cite(_KISS_PRESET)
    )
    max_points_per_voxel: int | None = Field(None, ge=1, json_schema_extra=cite(_KISS_PRESET))
    max_iterations: int | None = Field(
        None, ge=1, description="ICP iterations per scan", json_schema_extra=cite(_KISS_PRESET)
    )
    min_constraint: float | None = Field(
        None, ge=0.0, description="degeneracy gate", json_schema_extra=cite(_KISS_PRESET)
    )
    yaw_memory: float | None = Field(
        None,
        ge=0.0,
        lt=1.0,
        description="forgetting of the seed's yaw discrepancy sum",
        json_schema_extra=cite(_KISS_PRESET),
    )
    tilt_gate_sigma: float | None = Field(
        None,
        gt=0.0,
        description="a pose's tilt past this many IMU sigma takes the IMU's",
        json_schema_extra=cite(_KISS_PRESET),
    )


class Estimation(_Model):
    """What the estimators assume beyond the paper's noise model (slam/motion.py,
    ``OdometryNoise``). Wheel odometry is blind to slip (paper Sec. IV): the estimators expect
    a mean longitudinal slip ``slip_mean`` and a spread ``slip_sigma`` per sample, and a side
    slip as white lateral noise of ``slip_lateral_sigma`` per metre (slam/motion.py
    ``lateral_covariance``; Ishigami et al. 2007, "Terramechanics-based model for steering
    maneuver of planetary exploration rovers on loose soil", J. Field Robotics 24(3)). The
    paper's own model is 0 for all three (``roverslam bench --paper``). ``landmark_walk_m`` [m]
    is the random walk of a rock's apparent centre per re-observation, on extracted
    observations (slam/ekf.py; the factor graphs' chain of a rock's variables, slam/graph/)."""

    slip_mean: float = Field(
        0.024,
        ge=0.0,
        lt=1.0,
        description="expected longitudinal slip",
        json_schema_extra=cite(
            "roverslam slope --soil cloddy --slope 0: the steady slip (paper's model: 0)"
        ),
    )
    slip_sigma: float = Field(
        0.03,
        ge=0.0,
        lt=1.0,
        description="slip spread per sample",
        json_schema_extra=cite(
            "roverslam slope: the slip's spread over gentle slopes (paper's model: 0)"
        ),
    )
    slip_lateral_sigma: float = Field(
        0.015,
        ge=0.0,
        lt=1.0,
        description="side slip spread per sample (lateral m per m)",
        json_schema_extra=cite(
            "2x the simulator's side slip, its white equivalent (paper's model: 0)"
        ),
    )
    slip_prior: Literal["constant", "predicted"] = Field(
        "predicted",
        description="the expected slip per sample: constant (slip_mean, slip_sigma) or "
        "predicted (the rover's terramechanics on the site's soil at the IMU's pitch, "
        "its spread floored at slip_sigma; docs/design/ekf.md)",
        json_schema_extra=cite(OURS),
    )
    landmark_walk_m: float = Field(
        0.0,
        ge=0.0,
        lt=1.0,
        description="EKF and graphs: random walk of a rock's apparent centre per "
        "re-observation [m], on extracted observations (slam/ekf.py, slam/graph/); 0: none, "
        "the extractor's centres carrying no bias that moves with the view",
        json_schema_extra=cite(
            "0: the fit's biases removed at the extractor (docs/design/perception.md); "
            "benchmarks/bench_walk_calibration.py measures others"
        ),
    )
    lidar_odometry: LidarOdometry = Field(
        default_factory=lambda: LidarOdometry(),
        json_schema_extra=cite("KISS-ICP (Vizzo et al. 2023, RA-L), rover preset"),
    )
