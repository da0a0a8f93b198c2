"""What the estimators assume: the initial covariance (paper Sec. IV), the slip and
landmark-walk terms beyond the paper's noise model, KISS-ICP's settings."""

from __future__ import annotations

from pydantic import Field

from .base import _Model


class InitialCovariance(_Model):
    """Paper Sec. IV: P_0 = diag(sigma_x, sigma_y, sigma_yaw)^2."""

    sigma_x_m: float = Field(5.0, ge=0.0)
    sigma_y_m: float = Field(5.0, ge=0.0)
    sigma_yaw_deg: float = Field(0.001, ge=0.0)


class LidarOdometry(_Model):
    """KISS-ICP's settings for the LIDAR-odometry variants (``slam/lidar_odometry/``,
    ``KissOptions``; the ``kiss-icp-car`` variant keeps KISS-ICP's car default). Unset: the
    rover preset's value."""

    voxel_size_m: float | None = Field(None, gt=0.0, description="map voxel size")
    max_range_m: float | None = Field(None, gt=0.0, description="returns beyond are dropped")
    initial_threshold_m: float | None = Field(None, gt=0.0, description="adaptive threshold")
    fixed_threshold_m: float | None = Field(None, gt=0.0, description="fixed threshold")
    min_motion_m: float | None = Field(None, ge=0.0, description="threshold update gate")
    max_points_per_voxel: int | None = Field(None, ge=1)
    max_iterations: int | None = Field(None, ge=1, description="ICP iterations per scan")
    min_constraint: float | None = Field(None, ge=0.0, description="degeneracy gate")
    yaw_memory: float | None = Field(
        None, ge=0.0, lt=1.0, description="forgetting of the seed's yaw discrepancy sum"
    )
    tilt_gate_sigma: float | None = Field(
        None, gt=0.0, description="a pose's tilt past this many IMU sigma takes the IMU's"
    )


class Estimation(_Model):
    """What the estimators assume beyond the paper's noise model (slam/motion.py,
    ``OdometryNoise``): wheel odometry is blind to slip (paper Sec. IV), so the estimators
    expect a mean slip ``slip_mean`` and a spread ``slip_sigma`` per sample. Defaults from
    roverslam's own terramechanics (sim/terramechanics.py; ``roverslam slope --soil cloddy
    --steer 0 --slope S``): the steady slip on cloddy soil is 0.024 on level ground, 0.042 at
    3 deg and 0.062 at 6 deg uphill, less downhill; on the paper's gently rolling site (slopes
    of a few degrees either way) that is a mean of 0.024 and a spread of about 0.03. The
    paper's own model is 0 and 0 (``roverslam bench --paper``, or set them here).

    The rover also slips sideways: lateral shear on side slopes (Ishigami et al. 2007,
    "Terramechanics-based model for steering maneuver of planetary exploration rovers on loose
    soil", J. Field Robotics 24(3)) turns its motion off its heading by a slowly varying angle.
    On the paper's site the simulator's side slip is 0.0075 of the distance (std over 60 s
    samples, three traverses; its mean is under 0.002), and it changes slowly (lag-one
    correlation 0.94), while Eq. (6) has no input for it. ``slip_lateral_sigma`` adds it as
    white lateral noise (slam/motion.py ``lateral_covariance``) at twice that spread, the
    white equivalent over four samples (a sum of four samples of a slip correlated at 0.94
    spreads like a sum of four white ones of 1.9 times the spread): at the bare spread the
    filters' pose NEES stayed above its band on calibration seeds. Without the term the
    EKF's joint innovations on noise-free landmark observations ran at twice their chi^2 dof
    and JCBB refused one true pairing in fourteen.

    An extracted rock's centre errs partly by a share that repeats from scan to scan (the fit
    sees the rock's near side); the EKF takes it as a walk of the rock's apparent centre by
    ``landmark_walk_m`` at each re-observation (slam/ekf.py), and the factor graphs as a chain
    of the rock's variables (slam/graph/). Chosen on calibration datasets
    (seeds 2001-2010, two start draws each, not the benchmark's) with the extractor's
    calibrated covariance (perception/landmarks.py ``ExtractParams``): mean pose NEES (3 dof)
    of ekf-jcbb / ekf-all-jcbb / ekf-lo-jcbb 3.10 / 4.94 / 2.86 without the walk, 2.95 / 2.91 /
    2.71 at 5 mm, 2.75 / 2.44 / 2.62 at 1 cm; their mean landmark NIS (2 dof) 1.90 / 1.79 /
    1.85 at 5 mm."""

    slip_mean: float = Field(0.024, ge=0.0, lt=1.0, description="expected longitudinal slip")
    slip_sigma: float = Field(0.03, ge=0.0, lt=1.0, description="slip spread per sample")
    slip_lateral_sigma: float = Field(
        0.015, ge=0.0, lt=1.0, description="side slip spread per sample (lateral m per m)"
    )
    landmark_walk_m: float = Field(
        0.005,
        ge=0.0,
        lt=1.0,
        description="EKF and graphs: random walk of a rock's apparent centre per "
        "re-observation [m], on extracted observations (slam/ekf.py, slam/graph/)",
    )
    lidar_odometry: LidarOdometry = Field(default_factory=lambda: LidarOdometry())
