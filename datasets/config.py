"""Scenario configuration: pydantic v2 models (``extra="forbid"``), read from and written to YAML.

The defaults are the seed paper's scenario ("Numerical Simulations for Planetary Rovers Safe
Navigation and LIDAR Based Localization"): Table I (rover), Table II (soils), Sec. III (mission)
and Sec. IV (sensors, initial covariance). The scenario lives in ``datasets`` because every
domain package reads it and ``datasets`` is the only package they all may import.

Reading is strict (``load_yaml``): a regular UTF-8 file of at most ``MAX_YAML_BYTES``, one
non-empty document, no key twice in a mapping, aliases expanding to at most
``MAX_YAML_VALUES`` values nested at most ``MAX_YAML_DEPTH`` deep. Numbers are numbers (a
``true`` is not 1), and the models check what would break the run before it starts: the
samples a traverse takes and the LIDAR preset's name; every read (``scenario_from_dict``)
also checks the mission lies on the site, the planner's grid and that the rocks fit. ``soils``
extends the presets, and a preset's entry may give only the fields it changes.
"""

from __future__ import annotations

import difflib
import hashlib
import math
import reprlib
import types
import typing
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from . import validate
from .errors import ConfigError, RoverslamError


def _allows_bool(tp: Any) -> bool:
    """Whether annotation ``tp`` names ``bool`` anywhere (``bool``, ``bool | None``, ...)."""
    if tp is bool:
        return True
    return any(_allows_bool(a) for a in typing.get_args(tp))


def _holds_bool(value: Any, depth: int = 0) -> bool:
    """Whether ``value`` is a bool or a list/tuple holding one (mappings are the nested
    models' to check)."""
    if isinstance(value, bool):
        return True
    if isinstance(value, (list, tuple)) and depth < 4:
        return any(_holds_bool(v, depth + 1) for v in value)
    return False


class _Model(BaseModel):
    """Base of every scenario model: unknown keys are errors, and so is any float that is NaN
    or infinite (YAML's ``.nan``, ``.inf``, ``-.inf``), in plain, optional and tuple fields,
    and a boolean where a number belongs (pydantic would take ``true`` as 1)."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False
    )

    @field_validator("*", mode="before")
    @classmethod
    def _no_bool_for_numbers(cls, value: Any, info: ValidationInfo) -> Any:
        field = cls.model_fields.get(info.field_name or "")
        if field is not None and _holds_bool(value) and not _allows_bool(field.annotation):
            raise ValueError("expected a number, got a boolean (true/false)")
        return value


class Soil(_Model):
    """Bekker/Janosi-Hanamoto soil parameters (paper Table II units). The upper bounds keep the
    terramechanics in floating point, far beyond any soil: Wong's ("Theory of Ground
    Vehicles", Table 2.3) heavy clay has c = 69 kPa, k_c = 13 kN/m^(n+1), k_phi = 1.6 MN/m^(n+2),
    LETE sand k_phi = 5.3 MN/m^(n+2); a bulk density past 10^4 kg/m^3 is denser than any rock;
    shear moduli K are centimetres (Wong: 1-5 cm), at most 10 m here."""

    c_Pa: float = Field(ge=0.0, le=1e6, description="cohesion c [Pa]")
    phi_deg: float = Field(gt=0.0, lt=90.0, description="internal friction angle [deg]")
    n: float = Field(gt=0.0, le=3.0, description="sinkage exponent n [-]")
    k_c: float = Field(ge=0.0, le=1e10, description="cohesive modulus k_c [N/m^(n+1)]")
    k_phi: float = Field(gt=0.0, le=1e12, description="frictional modulus k_phi [N/m^(n+2)]")
    K_x_m: float = Field(
        gt=0.0, le=10.0, description="longitudinal shear deformation modulus K_x [m]"
    )
    K_y_m: float = Field(gt=0.0, le=10.0, description="lateral shear deformation modulus K_y [m]")
    rho_kg_m3: float = Field(gt=0.0, le=1e4, description="bulk density rho [kg/m^3]")


# Paper Table II ("Terrain parameters"): Martian soil simulants after Patel et al. (2010) [21]
# and Bauer et al. (2005) [22]. "mixed" is the paper's mixed drift-cloddy soil.
# fmt: off
SOIL_PRESETS: dict[str, Soil] = {
    "cloddy": Soil(c_Pa=170, phi_deg=37.0, n=1, k_c=1400, k_phi=820000, K_x_m=0.016,
                   K_y_m=0.016, rho_kg_m3=1550),
    "mixed": Soil(c_Pa=220, phi_deg=33.1, n=1, k_c=1400, k_phi=820000, K_x_m=0.016,
                  K_y_m=0.016, rho_kg_m3=1350),
    "drift": Soil(c_Pa=530, phi_deg=26.4, n=1, k_c=1400, k_phi=820000, K_x_m=0.016,
                  K_y_m=0.016, rho_kg_m3=1150),
}
# fmt: on


def canonical_name(name: str, known: Iterable[str]) -> str | None:
    """The entry of ``known`` that ``name`` spells, ignoring case (``os1-128`` -> ``OS1-128``):
    the exact spelling first, then the one entry equal under ``str.casefold``; ``None`` when
    there is none, or when two entries differ only in case and neither is spelled exactly."""
    known = tuple(known)
    if name in known:
        return name
    matches = [k for k in known if k.casefold() == name.casefold()]
    return matches[0] if len(matches) == 1 else None


class Rover(_Model):
    """ExoMars-class rover, paper Table I (and the ExoMars mast for the LIDAR height). The
    upper bounds keep the model's forces finite, ten times past the heaviest planetary rover
    (Perseverance, 1,025 kg, NASA JPL's mission facts) and its dimensions."""

    mass_kg: float = Field(310.0, gt=0.0, le=1e4, description="m, Table I")
    p_gr_Pa: float = Field(
        14600.0, gt=0.0, le=1e7, description="tyre ground pressure p_gr, Table I"
    )
    wheel_radius_m: float = Field(0.1425, gt=0.0, le=5.0, description="R_w, Table I")
    wheel_width_m: float = Field(0.12, gt=0.0, le=5.0, description="b, Table I")
    wheelbase_m: float = Field(1.35, gt=0.0, le=20.0, description="L, Table I")
    track_m: float = Field(1.2, gt=0.0, le=20.0, description="t, Table I")
    v_max_m_per_h: float = Field(100.0, gt=0.0, description="v_max, Table I")
    v_c_m_per_h: float = Field(40.0, gt=0.0, description="nominal speed v_c, Table I")
    n_wheels: int = Field(6, ge=4, le=8, description="ExoMars has 6 wheels")
    lidar_height_m: float = Field(
        1.8, gt=0.0, le=5.0, description="LIDAR above the base frame (ExoMars mast, about 2 m)"
    )
    cg_height_m: float = Field(0.5, gt=0.0, description="centre of mass above the ground")

    @model_validator(mode="after")
    def _speeds(self) -> Rover:
        if self.v_c_m_per_h > self.v_max_m_per_h:
            raise ValueError("v_c_m_per_h must not exceed v_max_m_per_h")
        return self


class Planet(_Model):
    name: str = "Mars"
    gravity_m_s2: float = Field(3.71, gt=0.0, le=30.0, description="Mars: 3.71 m/s^2")


class Rocks(_Model):
    """Rock population. ``golombek``: Golombek & Rapp (1997) cumulative fractional area
    F_k(D) = k exp(-q(k) D), q(k) = 1.79 + 0.152 / k, giving the count from the abundance k;
    ``count``: exactly ``count`` rocks with diameters drawn from the same size-frequency law."""

    model: Literal["golombek", "count"] = "count"
    count: int = Field(200, ge=0, le=100000)
    abundance_k: float = Field(0.05, gt=0.0, lt=0.5, description="Golombek-Rapp k")
    min_diameter_m: float = Field(0.4, gt=0.0)
    max_diameter_m: float = Field(2.0, gt=0.0)
    on_path: int = Field(3, ge=0, description="rocks placed on the straight start-target line")
    clearance_m: float = Field(0.3, ge=0.0, description="minimum gap between rocks")
    burial_fraction: float = Field(0.25, ge=0.0, lt=0.9, description="diameter fraction buried")
    keep_clear_m: float = Field(4.0, ge=0.0, description="rock-free radius at start and target")
    irregularity: float = Field(0.0, ge=0.0, lt=0.5, description="radial noise of rock shape")

    @model_validator(mode="after")
    def _diameters(self) -> Rocks:
        if self.max_diameter_m < self.min_diameter_m:
            raise ValueError("max_diameter_m must be >= min_diameter_m")
        return self


# The heightfield's memory: building a site (sim/terrain.py: the relief's FFT, the heights, the
# terrain mesh's vertices and two triangles per cell) peaks at about 220 bytes per grid node,
# measured on a 2001 x 2001 grid. A site whose estimate passes the limit is refused before
# anything is allocated (4 GiB: about 19.5 M nodes, a 2.2 km square at 0.5 m or 440 m at 0.1 m;
# the paper's site is 0.64 M nodes, 0.14 GB).
HEIGHTFIELD_BYTES_PER_NODE = 220
HEIGHTFIELD_MEMORY_LIMIT_BYTES = 4 * 1024**3


def heightfield_shape(
    extent_m: tuple[float, float, float, float], resolution_m: float
) -> tuple[int, int]:
    """(ny, nx) nodes of the heightfield grid over ``extent_m`` at ``resolution_m``."""
    x0, x1, y0, y1 = extent_m
    nx = int(math.floor((x1 - x0) / resolution_m + 1e-9)) + 1
    ny = int(math.floor((y1 - y0) / resolution_m + 1e-9)) + 1
    return ny, nx


def _bytes(n: float) -> str:
    """``n`` bytes in GiB, TiB, PiB or EiB, three significant figures."""
    for power, unit in ((4, "EiB"), (3, "PiB"), (2, "TiB")):
        if n >= 1024 ** (power + 2):
            return f"{n / 1024 ** (power + 2):.3g} {unit}"
    return f"{n / 1024**3:.3g} GiB"


def heightfield_too_large(
    extent_m: tuple[float, float, float, float], resolution_m: float
) -> str | None:
    """Why a heightfield over ``extent_m`` at ``resolution_m`` is refused (its grid, its
    estimated memory and the limit, naming the two fields), or ``None`` when it fits."""
    ny, nx = heightfield_shape(extent_m, resolution_m)
    nodes = float(nx) * float(ny)
    need = nodes * HEIGHTFIELD_BYTES_PER_NODE
    if need <= HEIGHTFIELD_MEMORY_LIMIT_BYTES:
        return None
    x0, x1, y0, y1 = extent_m
    return (
        f"extent_m {x1 - x0:g} m x {y1 - y0:g} m at resolution_m {resolution_m:g} m is a "
        f"{nx:,} x {ny:,} heightfield grid ({nodes:.3g} nodes), about {_bytes(need)} to build; "
        f"the limit is {_bytes(HEIGHTFIELD_MEMORY_LIMIT_BYTES)} "
        f"({HEIGHTFIELD_MEMORY_LIMIT_BYTES // HEIGHTFIELD_BYTES_PER_NODE:,} nodes): shrink "
        "extent_m or coarsen resolution_m"
    )


class SiteConfig(_Model):
    """The terrain: a heightfield over ``extent_m`` with optional slope and fractal relief."""

    extent_m: tuple[float, float, float, float] = Field(
        (-150.0, 250.0, -25.0, 375.0), description="(x_min, x_max, y_min, y_max), 400 m x 400 m"
    )
    resolution_m: float = Field(0.5, gt=0.0, le=10.0)
    slope_deg: float = Field(0.0, ge=0.0, lt=60.0, description="uniform slope angle")
    slope_azimuth_deg: float = Field(
        90.0, description="direction the slope rises towards, from +x counter-clockwise"
    )
    roughness_m: float = Field(0.1, ge=0.0, description="rms height of the fractal relief")
    hurst: float = Field(0.8, gt=0.0, lt=1.0, description="Hurst exponent of the relief")
    roughness_wavelength_m: float = Field(40.0, gt=0.0, description="longest relief wavelength")
    soil: str = "cloddy"
    rocks: Rocks = Rocks()

    @model_validator(mode="after")
    def _extent(self) -> SiteConfig:
        x0, x1, y0, y1 = self.extent_m
        if not (x1 > x0 and y1 > y0):
            raise ValueError("extent_m must be (x_min, x_max, y_min, y_max) with max > min")
        too_large = heightfield_too_large(self.extent_m, self.resolution_m)
        if too_large:
            raise ValueError(too_large)
        return self


class Odometry(_Model):
    """Wheel odometry, paper Sec. IV: sigma_d = 3 cm per sample."""

    sigma_d_m: float = Field(0.03, ge=0.0)
    period_s: float = Field(60.0, gt=0.0, description="sample period; sigma_d is per sample")


class Imu(_Model):
    """IMU yaw, paper Sec. IV: sigma_psi = 0.8 deg per sample. Roll and pitch (the tilt the
    accelerometers give against gravity at rest or slow motion): sigma 0.2 deg per sample, the
    order of the MER rovers' accelerometer tilt knowledge (Ali et al. 2005, "Attitude and
    position estimation on the Mars Exploration Rovers", IEEE SMC)."""

    sigma_yaw_deg: float = Field(0.8, ge=0.0)
    sigma_tilt_deg: float = Field(0.2, ge=0.0, description="roll and pitch noise per sample")
    yaw_mode: Literal["increment", "absolute"] = Field(
        "increment", description="noise on each yaw increment (random walk) or on the heading"
    )


class LidarBeam(_Model):
    """One row of a custom LIDAR beam table (``sensors.lidar.beams``)."""

    elevation_deg: float = Field(ge=-90.0, le=90.0, description="beam elevation above horizontal")
    azimuth_offset_deg: float = Field(0.0, ge=-180.0, le=180.0, description="offset from column")
    time_offset_us: float = Field(0.0, ge=0.0, description="firing time after the column start")


# The names of the beam tables in ``roverslam.perception.lidar.PRESETS`` (which holds the tables;
# a test keeps the two lists equal). A scenario's ``sensors.lidar.preset`` is stored under its
# canonical spelling whatever case the user typed; an unknown name is refused here, listing
# these (so ``config check`` catches it, not ``generate``).
LIDAR_PRESET_NAMES: tuple[str, ...] = ("paper", "VLP-16", "HDL-32E", "HDL-64E", "OS1-64", "OS1-128")


class Lidar(_Model):
    """LIDAR, paper Sec. IV: omnidirectional, 80 m max range, sigma_r 2 cm, sigma_beta 0.3 deg,
    one scan every 60 s. ``preset`` names a beam table in ``roverslam.perception.lidar``;
    ``beams`` (with ``columns`` and ``rotation_hz``) replaces the preset's table. The range
    fields and sigma_r_m always apply to the chosen preset; the ``None`` fields take the
    preset's values. The switches turn each rendering effect on or off."""

    preset: str = "paper"
    max_range_m: float = Field(80.0, gt=0.0)
    min_range_m: float = Field(0.5, ge=0.0)
    sigma_r_m: float = Field(0.02, ge=0.0)
    sigma_beta_deg: float = Field(0.3, ge=0.0)
    period_s: float = Field(60.0, gt=0.0, description="time between scans")
    beams: tuple[LidarBeam, ...] | None = Field(None, description="custom beam table")
    columns: int | None = Field(None, ge=1, le=100000, description="firings per revolution")
    rotation_hz: float | None = Field(None, gt=0.0, le=100.0, description="spin rate")
    sigma_angle_deg: float | None = Field(None, ge=0.0, description="per-shot angular jitter")
    dropout_prob: float | None = Field(None, ge=0.0, le=1.0, description="random dropout")
    range_noise: bool = True
    angular_jitter: bool = True
    dropout: bool = True
    grazing_dropout: bool = True
    intensity_dropout: bool = True
    motion_distortion: bool = True
    mount_xyz_m: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="offset from the mast top (rover.lidar_height_m), base frame"
    )
    mount_rpy_deg: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="roll, pitch, yaw of the LIDAR on the mast"
    )

    @field_validator("preset", mode="after")
    @classmethod
    def _canonical_preset(cls, name: str) -> str:
        canonical = canonical_name(name, LIDAR_PRESET_NAMES)
        if canonical is None:
            known = ", ".join(LIDAR_PRESET_NAMES)
            raise ValueError(f"unknown LIDAR preset {name[:40]!r} (known: {known})")
        return canonical

    @model_validator(mode="after")
    def _ranges(self) -> Lidar:
        if self.min_range_m >= self.max_range_m:
            raise ValueError("min_range_m must be below max_range_m")
        if self.beams is not None and len(self.beams) == 0:
            raise ValueError("beams must list at least one beam")
        return self


class Sensors(_Model):
    odometry: Odometry = Odometry()
    imu: Imu = Imu()
    lidar: Lidar = Lidar()


class Mission(_Model):
    """Paper Sec. III: start at the origin, target (100, 350) m, initial speed 38 m/h."""

    start_m: tuple[float, float] = (0.0, 0.0)
    start_heading_deg: float = Field(90.0, description="from +x (east) counter-clockwise")
    target_m: tuple[float, float] = (100.0, 350.0)
    v0_m_per_h: float = Field(38.0, ge=0.0)
    approach_radius_m: float = Field(20.0, gt=0.0, description="proportional steering inside")
    via_m: tuple[tuple[float, float], ...] = Field(
        (), description="points the route passes through, in order, before the target"
    )
    laps: int = Field(1, ge=1, le=100, description="times the via points and target are driven")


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


class Dynamics(_Model):
    """Rover dynamics (``roverslam.sim``): integration, wheel model, speed and steering control,
    planner. See sim/vehicle.py for why the body velocities are integrated implicitly."""

    dt_s: float = Field(1.0, gt=0.0, le=10.0, description="integration step (backward Euler)")
    wheel_model: Literal["auto", "flexible", "rigid"] = Field(
        "auto",
        description="auto = flexible: the flexible tyre, Wong's critical pressure picks its "
        "elastic or rigid mode; rigid: the Wong-Reece rigid wheel",
    )
    load_model: Literal["equal", "lateral", "transfer", "bogie"] = Field(
        "bogie",
        description="equal: F_z = m g cos(i) / n_w (paper Eq. 1); transfer: plus the "
        "static load transfer of the in-plane gravity at the centre-of-mass height; lateral: "
        "Eq. (1) along the rover, the roll load transfer across it; bogie: the ExoMars 3-bogie "
        "statics",
    )
    wheel_speed_policy: Literal["shared", "kinematic"] = Field(
        "shared",
        description="shared: all wheels at the one commanded Omega R_w (paper Eq. 5); "
        "kinematic: each wheel at its own arc speed",
    )
    speed_kp_per_s: float = Field(0.15, ge=0.0, description="PD gain on the speed error")
    speed_kd: float = Field(0.3, ge=0.0, description="PD gain on the speed-error rate")
    min_rim_speed_m_per_h: float = Field(2.0, gt=0.0, description="never lock the wheels")
    max_rim_speed_m_per_h: float = Field(400.0, gt=0.0, description="wheel-speed limit")
    steer_max_deg: float = Field(12.0, gt=0.0, lt=45.0, description="guidance steering limit")
    steer_gain: float = Field(2.0, gt=0.0, description="steering per heading error [-]")
    lookahead_m: float = Field(2.0, gt=0.0, description="pure-pursuit lookahead on the legs")
    planner_clearance_m: float = Field(0.6, ge=0.0, description="margin beyond the footprint")
    planner_resolution_m: float = Field(0.5, gt=0.0, le=5.0)
    arrive_radius_m: float = Field(0.15, gt=0.0, description="stop commanding speed inside")
    max_time_s: float = Field(60000.0, gt=0.0, description="traverse time limit")


# Samples a traverse may take over ``dynamics.max_time_s``: each is a Python-level step (the
# integration) or a record kept in memory and on disk (scans, odometry). Past these a run
# would not finish (the paper's traverse: 60,000 steps, 1,000 scans, 1,000 odometry samples).
MAX_DYNAMICS_STEPS = 10_000_000
MAX_SCANS = 100_000
MAX_ODOMETRY_SAMPLES = 10_000_000
# The planner's grid (sim/planner.py ``plan_path``) spans a leg's end points (start, via points,
# target, lap after lap) plus 40 m each side at ``dynamics.planner_resolution_m``; its arrays
# (the free mask, the node index, four edge directions of two int64 indices and a float64
# weight, the sparse graph) come to about 240 bytes a node by their sizes, not measured.
# Refused past the heightfield's 4 GiB.
PLANNER_MARGIN_M = 40.0
PLANNER_BYTES_PER_NODE = 240
# Random sequential addition of disks jams at a covered fraction of 0.547 (Hinrichsen, Feder
# and Jossang 1986, J. Stat. Phys. 44, "Geometry of random sequential adsorption"): the rock
# placer (sim/terrain.py ``place_rocks``) is such a process, so past it the rocks asked for
# cannot all be placed.
RSA_JAMMING_COVERAGE = 0.547


def rock_footprint_m2(rocks: Rocks) -> float:
    """Expected area [m^2] one rock keeps to itself: pi (D/2 + clearance/2)^2 averaged over the
    Golombek-Rapp size law on [min, max] diameter (the law sim/terrain.py draws from)."""
    n = 2049
    lo, hi = rocks.min_diameter_m, rocks.max_diameter_m
    D = [lo + (hi - lo) * i / (n - 1) for i in range(n)]
    q = 1.79 + 0.152 / rocks.abundance_k
    w = [math.exp(-q * (d - lo)) / (d * d) for d in D]  # density up to a constant factor
    area = [math.pi * (d / 2 + rocks.clearance_m / 2) ** 2 for d in D]
    total = sum(w)
    return sum(a * x for a, x in zip(area, w, strict=True)) / total if total else area[0]


def _count(n: float) -> str:
    return f"{n:,.0f}" if n < 1e15 else f"{n:.3g}"


class Scenario(_Model):
    """A whole scenario. ``Scenario()`` is the seed paper's."""

    name: str = "paper"
    rover: Rover = Rover()
    planet: Planet = Planet()
    soils: dict[str, Soil] = Field(default_factory=lambda: dict(SOIL_PRESETS))
    site: SiteConfig = SiteConfig()
    sensors: Sensors = Sensors()
    mission: Mission = Mission()
    initial_covariance: InitialCovariance = InitialCovariance()
    estimation: Estimation = Estimation()
    dynamics: Dynamics = Dynamics()
    seed: int = Field(0, ge=0)

    @model_validator(mode="before")
    @classmethod
    def _canonical_soil(cls, data: Any) -> Any:
        """``soils`` over the presets (an entry named like a preset changes only the fields it
        gives), then ``site.soil`` under the spelling of its entry in ``soils``, ignoring
        case."""
        if not isinstance(data, dict):
            return data
        if isinstance(data.get("soils"), dict):
            merged: dict[Any, Any] = {k: v.model_dump() for k, v in SOIL_PRESETS.items()}
            for k, v in data["soils"].items():
                preset = merged.get(k) if k in SOIL_PRESETS else None
                merged[k] = {**preset, **v} if preset and isinstance(v, dict) else v
            data = {**data, "soils": merged}
        site, soils = data.get("site"), data.get("soils", SOIL_PRESETS)
        if isinstance(site, dict) and isinstance(site.get("soil"), str) and isinstance(soils, dict):
            name = canonical_name(site["soil"], [k for k in soils if isinstance(k, str)])
            if name is not None and name != site["soil"]:
                data = {**data, "site": {**site, "soil": name}}
        return data

    @model_validator(mode="after")
    def _soil_known(self) -> Scenario:
        if self.site.soil not in self.soils:
            known = ", ".join(sorted(self.soils))
            raise ValueError(f"site.soil: unknown soil {self.site.soil!r} (known: {known})")
        return self

    @model_validator(mode="after")
    def _bounded_samples(self) -> Scenario:
        T = self.dynamics.max_time_s
        for field, period, limit, what in (
            ("dynamics.dt_s", self.dynamics.dt_s, MAX_DYNAMICS_STEPS, "integration steps"),
            ("sensors.lidar.period_s", self.sensors.lidar.period_s, MAX_SCANS, "scans"),
            (
                "sensors.odometry.period_s",
                self.sensors.odometry.period_s,
                MAX_ODOMETRY_SAMPLES,
                "odometry samples",
            ),
        ):
            n = T / period
            if n > limit:
                raise ValueError(
                    f"{field}: {period:g} s over dynamics.max_time_s {T:g} s is {_count(n)} "
                    f"{what}; the limit is {limit:,}: lengthen {field.rsplit('.', 1)[1]} or "
                    "shorten dynamics.max_time_s"
                )
        return self

    def soil_name(self, name: str, field: str = "soil") -> str:
        """The key of soil ``name`` (any case) in ``soils``; a ConfigError naming ``field`` (the
        option or key the name came from) when there is none."""
        canonical = canonical_name(name, self.soils)
        if canonical is None:
            known = ", ".join(sorted(self.soils))
            raise ConfigError(f"{field}: unknown soil {name!r} (known: {known})")
        return canonical

    @property
    def soil(self) -> Soil:
        return self.soils[self.site.soil]

    def to_yaml(self) -> str:
        return dump_yaml(self)

    def digest(self) -> str:
        """SHA-256 of the canonical YAML: the config hash written into dataset manifests."""
        return hashlib.sha256(self.to_yaml().encode()).hexdigest()


_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 40
_REPR.maxlist = _REPR.maxtuple = 4
_REPR.maxlevel = 2
MAX_ERRORS_SHOWN = 20


def _field_names(tp: Any, seen: set[Any] | None = None) -> set[str]:
    """Every field name of the models under annotation ``tp``."""
    seen = set() if seen is None else seen
    if tp in seen:
        return set()
    seen.add(tp)
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        names = set(tp.model_fields)
        for f in tp.model_fields.values():
            names |= _field_names(f.annotation, seen)
        return names
    if isinstance(tp, types.UnionType) or typing.get_origin(tp) is not None:
        return {n for a in typing.get_args(tp) for n in _field_names(a, seen)}
    return set()


def _suggest(name: object) -> str:
    """`` (did you mean X?)`` for a misspelled key, from every scenario field name."""
    if not isinstance(name, str):
        return ""
    known = sorted(_field_names(Scenario))
    same = [k for k in known if k.casefold() == name.casefold()]
    close = same or difflib.get_close_matches(name, known, n=1, cutoff=0.8)
    return f" (did you mean {close[0]}?)" if close else ""


def _format_errors(err: ValidationError, source: str) -> str:
    """One line per error: the source, the dotted field, the reason, and the value given (cut
    short: never the whole input, which an alias may have expanded)."""
    lines = []
    errors = err.errors()
    for e in errors[:MAX_ERRORS_SHOWN]:
        loc = ".".join(str(p)[:40] for p in e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = "unknown field (misspelled key?)" + _suggest(e["loc"][-1] if e["loc"] else None)
        inp = e.get("input")
        shown = e["type"] == "extra_forbidden" or isinstance(inp, (dict, list, tuple))
        got = "" if shown else f" (got {_REPR.repr(inp)})"
        where = f"{loc}: " if e["loc"] else ""
        lines.append(f"{source}: {where}{msg}{got}")
    if len(errors) > MAX_ERRORS_SHOWN:
        lines.append(f"{source}: ... and {len(errors) - MAX_ERRORS_SHOWN} more errors")
    return "\n".join(lines)


def _planner_grid_too_large(scenario: Scenario) -> str | None:
    """Why the planner's grid over the longest leg passes the memory limit, or None."""
    m, res = scenario.mission, scenario.dynamics.planner_resolution_m
    pts = [m.start_m] + ([*m.via_m, m.target_m] * min(m.laps, 2))
    worst = (0, 0)
    for (ax, ay), (bx, by) in zip(pts[:-1], pts[1:], strict=True):
        nx = math.ceil((abs(bx - ax) + 2 * PLANNER_MARGIN_M) / res) + 1
        ny = math.ceil((abs(by - ay) + 2 * PLANNER_MARGIN_M) / res) + 1
        worst = max(worst, (nx, ny), key=lambda s: float(s[0]) * float(s[1]))
    nx, ny = worst
    need = float(nx) * float(ny) * PLANNER_BYTES_PER_NODE
    if need > HEIGHTFIELD_MEMORY_LIMIT_BYTES:
        return (
            f"dynamics.planner_resolution_m: {res:g} m over the mission's longest leg (plus "
            f"{PLANNER_MARGIN_M:g} m each side) is a {nx:,} x {ny:,} planner grid, about "
            f"{_bytes(need)}; the limit is {_bytes(HEIGHTFIELD_MEMORY_LIMIT_BYTES)}: coarsen "
            "planner_resolution_m or split the leg with mission.via_m"
        )
    return None


def _rocks_do_not_fit(scenario: Scenario) -> str | None:
    """Why ``site.rocks.count`` rocks cannot all be placed (past RSA jamming), or None."""
    rocks = scenario.site.rocks
    if rocks.model != "count":  # Golombek-Rapp covers a fraction k < 0.5 of the site
        return None
    x0, x1, y0, y1 = scenario.site.extent_m
    n = rocks.count + rocks.on_path
    footprint = rock_footprint_m2(rocks)
    area = (x1 - x0) * (y1 - y0)
    if n * footprint > RSA_JAMMING_COVERAGE * area:
        fit = int(RSA_JAMMING_COVERAGE * area / footprint)
        return (
            f"site.rocks.count: {rocks.count:,} rocks (plus on_path {rocks.on_path}) with "
            f"their clearance_m would cover {n * footprint / area:.0%} of the site; random "
            f"placement jams at {RSA_JAMMING_COVERAGE:.1%}: at most about {fit:,} fit on "
            f"{x1 - x0:g} m x {y1 - y0:g} m"
        )
    return None


def mission_off_site(scenario: Scenario) -> str | None:
    """Why the mission's start, target or a via point is off the site (naming it), or None."""
    x0, x1, y0, y1 = scenario.site.extent_m
    m = scenario.mission
    points = [("mission.start_m", m.start_m), ("mission.target_m", m.target_m)]
    points += [(f"mission.via_m.{i}", p) for i, p in enumerate(m.via_m)]
    for field, (x, y) in points:
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            return (
                f"{field}: ({x:g}, {y:g}) m is off the site (site.extent_m: x {x0:g} to "
                f"{x1:g} m, y {y0:g} to {y1:g} m)"
            )
    return None


def run_refusal(scenario: Scenario) -> str | None:
    """Why ``scenario`` cannot be run, naming the field, or None: the mission off the site,
    the planner's grid past its memory limit, more rocks than fit. Checked on every scenario
    read (``scenario_from_dict``: config check, generate, sweep, a dataset's scenario.yaml),
    not by ``Scenario`` itself, so a scenario that only builds a site or a heightfield (its
    default mission and rocks unused) can still be made in code."""
    for check in (mission_off_site, _planner_grid_too_large, _rocks_do_not_fit):
        why = check(scenario)
        if why:
            return why
    return None


def scenario_from_dict(data: object, source: str = "scenario") -> Scenario:
    """Validate a mapping as a Scenario; raises ConfigError naming each bad field."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: the top level must be a mapping, got {type(data).__name__}")
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as err:
        raise ConfigError(_format_errors(err, source)) from None
    why = run_refusal(scenario)
    if why:
        raise ConfigError(f"{source}: {why}")
    return scenario


MAX_YAML_BYTES = validate.MAX_YAML_BYTES
MAX_YAML_VALUES = 100_000  # a scenario holds a few hundred; a 128-beam table about 500
MAX_YAML_DEPTH = 32  # a scenario nests 4 deep


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader refusing a key given twice in one mapping (merge keys ``<<``
    excepted: what they bring in may be overridden, as YAML defines)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.get(key)
            except TypeError:
                continue  # unhashable: the base class reports it
            if first is not None:
                raise _DuplicateKey(key, key_node.start_mark.line + 1, first)
            seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)


class _DuplicateKey(Exception):
    def __init__(self, key: object, line: int, first: int) -> None:
        super().__init__(key, line, first)
        self.key, self.line, self.first = key, line, first


def _expanded_size(root: yaml.Node, source: str, error: type[RoverslamError]) -> None:
    """Refuse a document whose aliases expand to more than ``MAX_YAML_VALUES`` values, nest
    deeper than ``MAX_YAML_DEPTH``, or refer to themselves (counted on the node graph, whose
    aliases are shared nodes, so a billion-laughs document costs its own size to check)."""
    size: dict[int, int] = {}
    open_: set[int] = set()

    def walk(node: yaml.Node, depth: int) -> int:
        key = id(node)
        if key in size:
            return size[key]
        line = node.start_mark.line + 1
        if depth > MAX_YAML_DEPTH:
            raise error(f"{source}: line {line}: nested deeper than {MAX_YAML_DEPTH} levels")
        if key in open_:
            raise error(f"{source}: line {line}: an alias refers to its own anchor")
        open_.add(key)
        total = 1
        if isinstance(node, yaml.SequenceNode):
            total += sum(walk(child, depth + 1) for child in node.value)
        elif isinstance(node, yaml.MappingNode):
            total += sum(walk(k, depth + 1) + walk(v, depth + 1) for k, v in node.value)
        open_.discard(key)
        if total > MAX_YAML_VALUES:
            raise error(
                f"{source}: line {line}: expands to more than {MAX_YAML_VALUES:,} values "
                "(aliases repeating anchors: refused)"
            )
        size[key] = total
        return total

    walk(root, 1)


def load_yaml(text: str, source: str, error: type[RoverslamError] = ConfigError) -> Any:
    """One YAML document, strictly (the module's rules); ``error`` naming ``source`` and, where
    known, the line: not YAML, empty, a key twice, aliases expanding past the limits."""
    loader = None
    try:
        loader = _StrictLoader(text)  # its reader refuses control characters here
        node = loader.get_single_node()
        if node is None:
            raise error(f"{source}: empty (no scenario in it; write {{}} for the paper's scenario)")
        _expanded_size(node, source, error)
        return loader.construct_document(node)
    except _DuplicateKey as dup:
        raise error(
            f"{source}: line {dup.line}: duplicate key {_REPR.repr(dup.key)} (first on line "
            f"{dup.first})"
        ) from None
    except yaml.YAMLError as err:
        raise error(f"{source}: not valid YAML: {str(err)[:300]}") from None
    except RecursionError:
        raise error(f"{source}: nested too deeply") from None
    finally:
        if loader is not None:
            loader.dispose()


def read_yaml_file(path: Path, error: type[RoverslamError] = ConfigError) -> Any:
    """``load_yaml`` of the file ``path`` (regular, UTF-8, at most ``MAX_YAML_BYTES``)."""
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        raise error(f"{path}: cannot read: No such file or directory")
    return load_yaml(validate.read_text_file(path, MAX_YAML_BYTES, error), str(path), error)


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Read and validate a scenario YAML; ``None`` gives the paper's scenario. ConfigError
    naming the file, and the line or the field, on anything ``read_yaml_file`` or the models
    refuse (an empty file included: write ``{}`` for the paper's scenario)."""
    if path is None:
        return Scenario()
    path = Path(path)
    data = read_yaml_file(path)
    if data is None:
        raise ConfigError(f"{path}: holds no scenario (null); write {{}} for the paper's")
    return scenario_from_dict(data, str(path))


def _plain(obj: object) -> object:
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def dump_yaml(scenario: Scenario) -> str:
    """Canonical YAML of a scenario (sorted keys off: fields in declaration order)."""
    return yaml.safe_dump(_plain(scenario.model_dump(mode="python")), sort_keys=False)
