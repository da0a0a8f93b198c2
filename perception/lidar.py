"""LIDAR sensor models: beam tables, presets citing their sources, and the mount on the rover.

A spinning LIDAR fires ``columns`` times per revolution; each firing (a column) sends one ray
per beam of the table (elevation, azimuth offset from the column's azimuth, firing time after
the column starts). Beams are stored sorted by elevation, so ``ring`` 0 is the lowest beam (the
Velodyne/Ouster driver convention). Ray order everywhere is column-major: ray ``c * B + b`` is
beam ``b`` of column ``c``, so one column's rays are contiguous.

Presets (each cites its source in ``source``):

- ``paper``: the seed paper's "omnidirectional LIDAR" (Sec. IV: 80 m maximum range,
  sigma_r = 2 cm, one scan every 60 s). The paper gives no beam table, so we choose one: 360 deg
  azimuth in 1,024 columns at 10 Hz and 64 beams; 56 of them point at flat ground intercepts
  spaced geometrically from 2.5 m to 80 m for a LIDAR 1.8 m above the ground (the ExoMars
  mast height, ``Rover.lidar_height_m``), i.e. elevations -35.8 deg to -1.29 deg, densest near
  the horizon where distant rocks subtend the least; 8 more from -1 deg to +6 deg see rising
  ground and tall rocks. 65,536 rays per scan.
- ``VLP-16``, ``HDL-32E``, ``HDL-64E``: Velodyne user manuals (see each preset).
- ``OS1-64``, ``OS1-128``: Ouster OS1 Rev 7 datasheet (uniform 45 deg vertical field of view,
  1,024 x 10 Hz mode; all channels of a column fire together). Per-unit beam azimuth offsets
  come from each sensor's calibration; use ``sensors.lidar.beams`` to supply them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.config import Lidar, Scenario, canonical_name
from roverslam.datasets.errors import ConfigError
from roverslam.datasets.geometry import rpy_to_matrix, se3

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class LidarModel:
    """A spinning LIDAR: beam table, timing, ranges, noise parameters and effect switches."""

    name: str
    elevation_rad: Array  # (B,) [rad], ascending (ring 0 lowest)
    azimuth_offset_rad: Array  # (B,) [rad], added to the column azimuth
    beam_time_s: Array  # (B,) [s], firing time after the column start
    columns: int  # firings per revolution
    rotation_hz: float  # revolutions per second
    min_range_m: float
    max_range_m: float
    sigma_r_m: float  # Gaussian range noise (1 sigma)
    sigma_angle_rad: float = math.radians(0.01)  # per-shot jitter of elevation and azimuth
    dropout_prob: float = 1e-3  # random loss of a return
    grazing_max_incidence_deg: float = 89.5  # returns hitting steeper than this are lost
    min_intensity: float = 1e-4  # returns weaker than this (see renderer intensity) are lost
    source: str = ""
    range_noise: bool = True
    angular_jitter: bool = True
    dropout: bool = True
    grazing_dropout: bool = True
    intensity_dropout: bool = True
    motion_distortion: bool = True

    def __post_init__(self) -> None:
        b = len(self.elevation_rad)
        if b == 0 or self.azimuth_offset_rad.shape != (b,) or self.beam_time_s.shape != (b,):
            raise ConfigError(f"lidar {self.name!r}: the beam table needs equal, non-empty columns")
        if self.columns < 1 or self.rotation_hz <= 0:
            raise ConfigError(f"lidar {self.name!r}: columns and rotation_hz must be positive")
        if not 0.0 <= self.min_range_m < self.max_range_m:
            raise ConfigError(f"lidar {self.name!r}: need 0 <= min_range_m < max_range_m")

    @property
    def n_beams(self) -> int:
        return int(len(self.elevation_rad))

    @property
    def n_rays(self) -> int:
        return self.n_beams * self.columns

    @property
    def sweep_s(self) -> float:
        """[s] one revolution."""
        return 1.0 / self.rotation_hz

    def column_times(self) -> Array:
        """(C,) [s] firing time of each column after the sweep start."""
        return np.arange(self.columns) * (self.sweep_s / self.columns)

    def column_azimuths(self) -> Array:
        """(C,) [rad] azimuth of each column, counter-clockwise from the sensor's +x."""
        return np.arange(self.columns) * (2.0 * np.pi / self.columns)

    def ideal(self) -> LidarModel:
        """The same sensor with every noise and loss effect switched off (exact geometry)."""
        return replace(
            self,
            range_noise=False,
            angular_jitter=False,
            dropout=False,
            grazing_dropout=False,
            intensity_dropout=False,
        )

    def with_(self, **changes: object) -> LidarModel:
        """A copy with fields changed (e.g. ``motion_distortion=False``)."""
        return replace(self, **changes)


def beam_angles(model: LidarModel) -> tuple[Array, Array]:
    """(R,) elevation and (R,) azimuth [rad] of every ray, column-major."""
    el = np.tile(model.elevation_rad, model.columns)
    az = (model.column_azimuths()[:, None] + model.azimuth_offset_rad[None, :]).ravel()
    return el, az


def ray_directions(model: LidarModel) -> NDArray[np.float32]:
    """(R, 3) float32 unit ray directions in the sensor frame (x forward, z up), column-major."""
    el, az = beam_angles(model)
    ce = np.cos(el)
    return np.column_stack([ce * np.cos(az), ce * np.sin(az), np.sin(el)]).astype(np.float32)


def ray_times(model: LidarModel) -> Array:
    """(R,) [s] firing time of every ray after the sweep start, column-major."""
    return (model.column_times()[:, None] + model.beam_time_s[None, :]).ravel()


def _table(
    name: str,
    elev_deg,
    time_us,
    columns: int,
    hz: float,
    rmin: float,
    rmax: float,
    sigma_r: float,
    source: str,
    az_deg=None,
) -> LidarModel:
    elev = np.asarray(elev_deg, dtype=np.float64)
    t = np.broadcast_to(np.asarray(time_us, dtype=np.float64), elev.shape) * 1e-6
    az = np.zeros_like(elev) if az_deg is None else np.asarray(az_deg, dtype=np.float64)
    order = np.argsort(elev, kind="stable")
    return LidarModel(
        name,
        np.radians(elev[order]),
        np.radians(az[order]),
        t[order].copy(),
        columns,
        hz,
        rmin,
        rmax,
        sigma_r,
        source=source,
    )


def _paper_elevations(height_m: float = 1.8) -> Array:
    ground = np.geomspace(2.5, 80.0, 56)  # flat-ground intercepts [m], see the module docstring
    below = -np.degrees(np.arctan2(height_m, ground))
    return np.concatenate([below, np.linspace(-1.0, 6.0, 8)])


# Velodyne VLP-16 User Manual (63-9243 Rev. E), Sec. 9: laser IDs 0-15 at these elevations,
# fired 2.304 us apart in a 55.296 us cycle; 0.2 deg azimuth steps at 600 rpm (1,800 columns).
_VLP16 = [-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15]
# Velodyne HDL-32E User Manual (63-9113 Rev. M), Appendix A: laser IDs 0-31, +10.67 to -30.67 deg
# in 1.33 deg steps, fired 1.152 us apart in a 46.08 us cycle (2,170 firings per rev at 10 Hz).
_HDL32 = [
    -30.67,
    -9.33,
    -29.33,
    -8.00,
    -28.00,
    -6.67,
    -26.67,
    -5.33,
    -25.33,
    -4.00,
    -24.00,
    -2.67,
    -22.67,
    -1.33,
    -21.33,
    0.00,
    -20.00,
    1.33,
    -18.67,
    2.67,
    -17.33,
    4.00,
    -16.00,
    5.33,
    -14.67,
    6.67,
    -13.33,
    8.00,
    -12.00,
    9.33,
    -10.67,
    10.67,
]
# Velodyne HDL-64E S2 User Manual (63-HDL64ES2 Rev. F): vertical field of view +2 to -24.33 deg;
# upper block 32 lasers +2 to -8.33 deg (~1/3 deg), lower block 32 lasers -8.83 to -24.33 deg
# (~1/2 deg); per-unit calibration refines them. 1.33 M points/s at 10 Hz: 2,083 columns.
_HDL64 = np.concatenate([np.linspace(2.0, -8.33, 32), np.linspace(-8.83, -24.33, 32)])

PRESETS: dict[str, LidarModel] = {
    "paper": _table(
        "paper",
        _paper_elevations(),
        0.0,
        1024,
        10.0,
        0.5,
        80.0,
        0.02,
        "seed paper Sec. IV (omnidirectional, 80 m, sigma_r 2 cm); beam table chosen here",
    ),
    "VLP-16": _table(
        "VLP-16",
        _VLP16,
        2.304 * np.arange(16),
        1800,
        10.0,
        0.5,
        100.0,
        0.03,
        "Velodyne VLP-16 User Manual 63-9243 Rev. E (+-3 cm accuracy, 100 m)",
    ),
    "HDL-32E": _table(
        "HDL-32E",
        _HDL32,
        1.152 * np.arange(32),
        2170,
        10.0,
        1.0,
        100.0,
        0.02,
        "Velodyne HDL-32E User Manual 63-9113 Rev. M (+-2 cm accuracy, 100 m)",
    ),
    "HDL-64E": _table(
        "HDL-64E",
        _HDL64,
        0.0,
        2083,
        10.0,
        0.9,
        120.0,
        0.02,
        "Velodyne HDL-64E S2 User Manual (< 2 cm accuracy, 120 m)",
    ),
    "OS1-64": _table(
        "OS1-64",
        np.linspace(-22.5, 22.5, 64),
        0.0,
        1024,
        10.0,
        0.5,
        120.0,
        0.03,
        "Ouster OS1 Rev 7 datasheet (45 deg uniform, +-3 cm precision, 120 m at 80 % target)",
    ),
    "OS1-128": _table(
        "OS1-128",
        np.linspace(-22.5, 22.5, 128),
        0.0,
        1024,
        10.0,
        0.5,
        120.0,
        0.03,
        "Ouster OS1 Rev 7 datasheet (45 deg uniform, +-3 cm precision, 120 m at 80 % target)",
    ),
}


def preset(name: str) -> LidarModel:
    """The named preset, the name in any case (``os1-128`` is ``OS1-128``; the model carries
    the canonical name); raises ConfigError listing the known names."""
    canonical = canonical_name(name, PRESETS)
    if canonical is None:
        known = ", ".join(PRESETS)
        msg = f"sensors.lidar.preset: unknown LIDAR {name!r} (known: {known})"
        raise ConfigError(msg)
    return PRESETS[canonical]


def lidar_model(cfg: Lidar) -> LidarModel:
    """The scenario's LIDAR: the preset (or ``cfg.beams``) with the config's ranges and noise.

    ``max_range_m``, ``min_range_m`` and ``sigma_r_m`` always come from the config; the optional
    fields override the preset only where set; the switches always apply.
    """
    if cfg.beams is not None:
        base = _table(
            "custom",
            [b.elevation_deg for b in cfg.beams],
            [b.time_offset_us for b in cfg.beams],
            cfg.columns or 1024,
            cfg.rotation_hz or 10.0,
            cfg.min_range_m,
            cfg.max_range_m,
            cfg.sigma_r_m,
            "sensors.lidar.beams",
            [b.azimuth_offset_deg for b in cfg.beams],
        )
    else:
        base = preset(cfg.preset)
    changes: dict[str, object] = dict(
        min_range_m=cfg.min_range_m,
        max_range_m=cfg.max_range_m,
        sigma_r_m=cfg.sigma_r_m,
        range_noise=cfg.range_noise,
        angular_jitter=cfg.angular_jitter,
        dropout=cfg.dropout,
        grazing_dropout=cfg.grazing_dropout,
        intensity_dropout=cfg.intensity_dropout,
        motion_distortion=cfg.motion_distortion,
    )
    if cfg.columns is not None:
        changes["columns"] = cfg.columns
    if cfg.rotation_hz is not None:
        changes["rotation_hz"] = cfg.rotation_hz
    if cfg.sigma_angle_deg is not None:
        changes["sigma_angle_rad"] = math.radians(cfg.sigma_angle_deg)
    if cfg.dropout_prob is not None:
        changes["dropout_prob"] = cfg.dropout_prob
    return base.with_(**changes)


def mount_from_config(scenario: Scenario) -> Array:
    """(4, 4) T_base_lidar: ``rover.lidar_height_m`` straight up, plus the config's mount offset.

    By default a pure vertical offset, so the LIDAR's planar position is the rover's.
    """
    lc = scenario.sensors.lidar
    mx, my, mz = lc.mount_xyz_m
    R = rpy_to_matrix(*np.radians(lc.mount_rpy_deg))
    return se3(R, [mx, my, scenario.rover.lidar_height_m + mz])
