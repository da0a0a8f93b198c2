"""The sensors: wheel odometry, IMU and LIDAR (paper Sec. IV)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from .base import _Model, canonical_name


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
