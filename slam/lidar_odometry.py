"""LIDAR odometry with KISS-ICP (Vizzo et al. 2023, RA-L; the only module importing kiss_icp).

The raw point clouds go through KISS-ICP's Python API (``kiss_icp.kiss_icp.KissICP`` with a
``KISSConfig``): max range 80 m (the paper's LIDAR), min range 1 m (the rover's own mast and
deck), voxel size max_range / 100 = 0.8 m (KISS-ICP's own rule). Per-point timestamps are passed
only when the scan was distorted (some ``time_offset`` is non-zero); otherwise deskewing is off.

``remove_ground`` is the "no-ground" variant: on flat ground the rings of a LIDAR fixed to the
rover sweep the same circles around it whatever it does, so point-to-point ICP matches them to
themselves and "stands still". A grid filter (cell min-z + a height band, no truth labels)
drops the ground before registration.

KISS-ICP returns T_lidar0_lidark; the rover's estimate is
T_world_base_k = T_world_base_0 T_base_lidar T_lidar0_lidark T_lidar_base (planar view), with
T_world_base_0 the initial pose estimate. It gives no covariance.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from kiss_icp.config import KISSConfig
from kiss_icp.kiss_icp import KissICP
from roverslam.datasets.dataset import Frame
from roverslam.datasets.geometry import invert, planar_from_se3, se3_from_planar
from roverslam.datasets.records import Scan

from .estimate import Array, Estimate


@dataclass(frozen=True, slots=True)
class KissOptions:
    max_range_m: float = 80.0
    min_range_m: float = 1.0
    voxel_size_m: float | None = None  # None: max_range / 100 (KISS-ICP's default rule)
    no_ground: bool = False
    ground_cell_m: float = 2.0  # grid cell of the ground filter
    ground_band_m: float = 0.25  # points within this height above the cell's lowest are ground


def kiss_config(opt: KissOptions, deskew: bool) -> KISSConfig:
    """The KISS-ICP configuration of our options (what ``load_config`` would build)."""
    cfg = KISSConfig()
    cfg.data.max_range = opt.max_range_m
    cfg.data.min_range = opt.min_range_m
    cfg.data.deskew = deskew
    cfg.mapping.voxel_size = opt.voxel_size_m or opt.max_range_m / 100.0
    return cfg


def ground_mask(points: Array, cell_m: float = 2.0, band_m: float = 0.25) -> Array:
    """(N,) bool: True for points more than ``band_m`` above the lowest point of their cell.

    Cells are ``cell_m`` wide in x-y of the sensor frame (levelled enough for rover slopes);
    a cell holding only ground loses all but its noise, a rock keeps what rises above the band.
    """
    if len(points) == 0:
        return np.zeros(0, bool)
    ij = np.floor(points[:, :2] / cell_m).astype(np.int64)
    _, inv = np.unique(ij, axis=0, return_inverse=True)
    inv = inv.ravel()
    zmin = np.full(inv.max() + 1, np.inf)
    np.minimum.at(zmin, inv, points[:, 2])
    return points[:, 2] > zmin[inv] + band_m


class KissOdometry:
    """KISS-ICP over a sequence of scans; poses T_lidar0_lidark.

    Deskewing: KISS-ICP 1.3 normalises the per-point times of a scan to [0, 1] and moves each
    point by (tau - 0.5) times the last scan-to-scan motion, i.e. it assumes that sweeps follow
    each other (a spinning LIDAR at 10 Hz). ``deskew`` is therefore only right when a sweep
    spans (most of) the scan interval; see ``needs_deskew``. A no-ground cloud with fewer than
    ``MIN_POINTS`` left is registered whole (counted in ``fallbacks``).
    """

    MIN_POINTS = 100

    def __init__(self, options: KissOptions = KissOptions(), deskew: bool = False) -> None:
        self.opt = options
        self.deskew = deskew
        self.icp = KissICP(config=kiss_config(options, deskew))
        self.fallbacks = 0

    def register(
        self, points: Array, time_offset: Array | None = None, t: float | None = None
    ) -> Array:
        """Register one scan (N, 3) [m], lidar frame, taken at ``t`` [s]; returns
        T_lidar0_lidark (4, 4)."""
        pts = np.asarray(points, dtype=np.float64)
        ts = None if time_offset is None else np.asarray(time_offset, dtype=np.float64)
        if self.opt.no_ground:
            keep = ground_mask(pts, self.opt.ground_cell_m, self.opt.ground_band_m)
            if keep.sum() >= self.MIN_POINTS:
                pts = pts[keep]
                ts = None if ts is None else ts[keep]
            else:
                self.fallbacks += 1
        stamps = np.array([])
        if self.deskew and ts is not None and len(ts) and ts.max() > ts.min():
            stamps = ts  # KISS-ICP normalises them to [0, 1] itself (equal times give NaN)
        self.icp.register_frame(pts, stamps)
        return self.icp.last_pose.copy()


def needs_deskew(scan: Scan, scan_interval_s: float) -> bool:
    """Pass per-point times to KISS-ICP only when the scan was distorted *in KISS-ICP's sense*:
    its sweep (the spread of ``time_offset``) covers at least half the interval between scans.

    A rover LIDAR sweeping 0.1 s every 60 s moves ~1 mm during a sweep; KISS-ICP would smear
    the whole 60 s motion over it, so such scans are registered as they are.
    """
    if len(scan) == 0 or not np.isfinite(scan_interval_s) or scan_interval_s <= 0:
        return False
    sweep = float(scan.time_offset.max() - scan.time_offset.min())
    return sweep >= 0.5 * scan_interval_s


def rover_poses(T_lidar0_lidar: Array, q0: Array, T_base_lidar: Array) -> Array:
    """Planar rover poses (N, 3) from KISS-ICP's (N, 4, 4) poses and the initial pose q0."""
    T0 = se3_from_planar(q0[0], q0[1], q0[2]) @ T_base_lidar
    return planar_from_se3(T0 @ T_lidar0_lidar @ invert(T_base_lidar))


def run_kiss_icp(
    frames: Iterable[Frame],
    q0: Array,
    T_base_lidar: Array,
    options: KissOptions = KissOptions(),
    name: str = "kiss-icp",
) -> Estimate:
    """KISS-ICP over the frames' scans, as rover poses from the initial pose q0."""
    frames = list(frames)
    interval = float(np.median(np.diff([f.t for f in frames]))) if len(frames) > 1 else 0.0
    odo: KissOdometry | None = None
    Ts, times = [], []
    runtime = 0.0
    for f in frames:
        if odo is None:
            odo = KissOdometry(options, deskew=needs_deskew(f.scan, interval))
        t0 = time.perf_counter()
        Ts.append(odo.register(f.scan.points, f.scan.time_offset, f.t))
        runtime += time.perf_counter() - t0
        times.append(f.t)
    poses = rover_poses(np.array(Ts).reshape(-1, 4, 4), q0, T_base_lidar)
    return Estimate(
        name=name,
        times=np.array(times),
        poses=poses,
        online=poses,
        runtime_s=runtime,
        n_steps=len(poses),
        notes={
            "deskew": bool(odo and odo.deskew),
            "no_ground": options.no_ground,
            "no_ground_fallbacks": odo.fallbacks if odo else 0,
        },
    )
