"""Scenario configuration: pydantic v2 models (``extra="forbid"``), read from and written to YAML.

The defaults are the seed paper's scenario ("Numerical Simulations for Planetary Rovers Safe
Navigation and LIDAR Based Localization"): Table I (rover), Table II (soils), Sec. III (mission)
and Sec. IV (sensors, initial covariance). The scenario lives in ``datasets`` because every
domain package reads it and ``datasets`` is the only package they all may import.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from .errors import ConfigError


class _Model(BaseModel):
    """Base of every scenario model: unknown keys are errors, and so is any float that is NaN
    or infinite (YAML's ``.nan``, ``.inf``, ``-.inf``), in plain, optional and tuple fields."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False
    )


class Soil(_Model):
    """Bekker/Janosi-Hanamoto soil parameters (paper Table II units)."""

    c_Pa: float = Field(ge=0.0, description="cohesion c [Pa]")
    phi_deg: float = Field(gt=0.0, lt=90.0, description="internal friction angle [deg]")
    n: float = Field(gt=0.0, le=3.0, description="sinkage exponent n [-]")
    k_c: float = Field(ge=0.0, description="cohesive modulus k_c [N/m^(n+1)]")
    k_phi: float = Field(gt=0.0, description="frictional modulus k_phi [N/m^(n+2)]")
    K_x_m: float = Field(gt=0.0, description="longitudinal shear deformation modulus K_x [m]")
    K_y_m: float = Field(gt=0.0, description="lateral shear deformation modulus K_y [m]")
    rho_kg_m3: float = Field(gt=0.0, description="bulk density rho [kg/m^3]")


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
    """ExoMars-class rover, paper Table I (and the ExoMars mast for the LIDAR height)."""

    mass_kg: float = Field(310.0, gt=0.0, description="m, Table I")
    p_gr_Pa: float = Field(14600.0, gt=0.0, description="tyre ground pressure p_gr, Table I")
    wheel_radius_m: float = Field(0.1425, gt=0.0, description="R_w, Table I")
    wheel_width_m: float = Field(0.12, gt=0.0, description="b, Table I")
    wheelbase_m: float = Field(1.35, gt=0.0, description="L, Table I")
    track_m: float = Field(1.2, gt=0.0, description="t, Table I")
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
# canonical spelling whatever case the user typed; an unknown name is left for the renderer to
# refuse.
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
        return canonical_name(name, LIDAR_PRESET_NAMES) or name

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
    """KISS-ICP's settings for the LIDAR-odometry variants (``slam/lidar_odometry.py``,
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
    of the rock's variables (slam/graph.py). Chosen on calibration datasets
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
        "re-observation [m], on extracted observations (slam/ekf.py, slam/graph.py)",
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
        """``site.soil`` under the spelling of its entry in ``soils``, ignoring case."""
        if not isinstance(data, dict):
            return data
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


def _format_errors(err: ValidationError, source: str) -> str:
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = "unknown field (misspelled key?)"
        inp = e.get("input")
        got = "" if e["type"] == "extra_forbidden" or isinstance(inp, dict) else f" (got {inp!r})"
        where = f"{loc}: " if e["loc"] else ""
        lines.append(f"{source}: {where}{msg}{got}")
    return "\n".join(lines)


def scenario_from_dict(data: object, source: str = "scenario") -> Scenario:
    """Validate a mapping as a Scenario; raises ConfigError naming each bad field."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: the top level must be a mapping, got {type(data).__name__}")
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ConfigError(_format_errors(err, source)) from None


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Read and validate a scenario YAML; ``None`` gives the paper's scenario."""
    if path is None:
        return Scenario()
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ConfigError(f"{path}: cannot read: {err.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from None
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
