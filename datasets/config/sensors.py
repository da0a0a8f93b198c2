"""The sensors: wheel odometry, IMU and LIDAR (paper Sec. IV)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from .base import OURS, PAPER_SEC_IV, _Model, canonical_name, cite

_ALI = "MER accelerometer tilt knowledge (Ali et al. 2005, IEEE SMC)"
_PRESET = "unset: the preset's value (perception/lidar.py PRESETS)"
_SWITCH = "roverslam's renderer: the effect on (perception/lidar.py)"


class Odometry(_Model):
    """Wheel odometry, paper Sec. IV: sigma_d = 3 cm per sample."""

    sigma_d_m: float = Field(0.03, ge=0.0, json_schema_extra=cite(PAPER_SEC_IV))
    period_s: float = Field(
        60.0,
        gt=0.0,
        description="sample period; sigma_d is per sample",
        json_schema_extra=cite("roverslam's choice: the LIDAR's period (paper Sec. IV)"),
    )


class Imu(_Model):
    """IMU yaw, paper Sec. IV: sigma_psi per sample. Roll and pitch: the tilt the
    accelerometers give against gravity at rest or slow motion, sigma per sample (Ali et al.
    2005, "Attitude and position estimation on the Mars Exploration Rovers", IEEE SMC)."""

    sigma_yaw_deg: float = Field(0.8, ge=0.0, json_schema_extra=cite(PAPER_SEC_IV))
    sigma_tilt_deg: float = Field(
        0.2, ge=0.0, description="roll and pitch noise per sample", json_schema_extra=cite(_ALI)
    )
    yaw_mode: Literal["increment", "absolute"] = Field(
        "increment",
        description="noise on each yaw increment (random walk) or on the heading",
        json_schema_extra=cite("roverslam's reading of paper Sec. IV"),
    )


class LidarBeam(_Model):
    """One row of a custom LIDAR beam table (``sensors.lidar.beams``)."""

    elevation_deg: float = Field(ge=-90.0, le=90.0, description="beam elevation above horizontal")
    azimuth_offset_deg: float = Field(
        0.0,
        ge=-180.0,
        le=180.0,
        description="offset from column",
        json_schema_extra=cite("none: on the column"),
    )
    time_offset_us: float = Field(
        0.0,
        ge=0.0,
        description="firing time after the column start",
        json_schema_extra=cite("none: at the column start"),
    )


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

    preset: str = Field("paper", json_schema_extra=cite(PAPER_SEC_IV))
    max_range_m: float = Field(80.0, gt=0.0, json_schema_extra=cite(PAPER_SEC_IV))
    min_range_m: float = Field(0.5, ge=0.0, json_schema_extra=cite(OURS))
    sigma_r_m: float = Field(0.02, ge=0.0, json_schema_extra=cite(PAPER_SEC_IV))
    sigma_beta_deg: float = Field(0.3, ge=0.0, json_schema_extra=cite(PAPER_SEC_IV))
    period_s: float = Field(
        60.0, gt=0.0, description="time between scans", json_schema_extra=cite(PAPER_SEC_IV)
    )
    beams: tuple[LidarBeam, ...] | None = Field(
        None, description="custom beam table", json_schema_extra=cite(_PRESET)
    )
    columns: int | None = Field(
        None,
        ge=1,
        le=100000,
        description="firings per revolution",
        json_schema_extra=cite(_PRESET),
    )
    rotation_hz: float | None = Field(
        None, gt=0.0, le=100.0, description="spin rate", json_schema_extra=cite(_PRESET)
    )
    sigma_angle_deg: float | None = Field(
        None, ge=0.0, description="per-shot angular jitter", json_schema_extra=cite(_PRESET)
    )
    dropout_prob: float | None = Field(
        None, ge=0.0, le=1.0, description="random dropout", json_schema_extra=cite(_PRESET)
    )
    range_noise: bool = Field(True, json_schema_extra=cite(_SWITCH))
    angular_jitter: bool = Field(True, json_schema_extra=cite(_SWITCH))
    dropout: bool = Field(True, json_schema_extra=cite(_SWITCH))
    grazing_dropout: bool = Field(True, json_schema_extra=cite(_SWITCH))
    intensity_dropout: bool = Field(True, json_schema_extra=cite(_SWITCH))
    motion_distortion: bool = Field(True, json_schema_extra=cite(_SWITCH))
    mount_xyz_m: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0),
        description="offset from the mast top (rover.lidar_height_m), base frame",
        json_schema_extra=cite("roverslam's choice: on the mast top"),
    )
    mount_rpy_deg: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0),
        description="roll, pitch, yaw of the LIDAR on the mast",
        json_schema_extra=cite("roverslam's choice: level on the mast"),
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
    """What the rover senses: wheel odometry, IMU and LIDAR (paper Sec. IV)."""

    odometry: Odometry = Field(Odometry(), json_schema_extra=cite(PAPER_SEC_IV))
    imu: Imu = Field(Imu(), json_schema_extra=cite(PAPER_SEC_IV))
    lidar: Lidar = Field(Lidar(), json_schema_extra=cite(PAPER_SEC_IV))
