"""What a scan goes through before KISS-ICP's own preprocessing: the ground removed for the
no-ground variants (``remove_ground``), and the per-point times passed on only where KISS-ICP's
deskewing applies (``needs_deskew``, ``deskew_stamps``).

KISS-ICP 1.3 normalises a scan's per-point times to [0, 1] and moves each point by
(tau - 0.5) times the last scan-to-scan motion: it assumes sweeps follow each other (a
spinning LIDAR at 10 Hz; Vizzo et al. 2023, RA-L 8(2), Sec. III-A).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.records import Scan

from ..estimate import Array

GroundMask = Callable[[Array], NDArray[np.bool_]]  # (N, 3) level-frame points -> (N,) ground


def remove_ground(
    points: Array,
    time_offset: Array | None,
    ground_mask: GroundMask,
    R_level_lidar: Array,
    max_range_m: float,
) -> tuple[Array, Array | None]:
    """The points (N, 3) [m, lidar frame] within ``max_range_m`` and off the ground, with their
    times (N,) [s] where given. ``ground_mask`` sees the points in the level frame (rotated by
    ``R_level_lidar`` (3, 3): z up, origin at the sensor) and returns their ground mask."""
    pts, ts = points, time_offset
    rng2 = np.einsum("ij,ij->i", pts, pts)
    near = rng2 <= max_range_m**2  # KISS-ICP drops the rest anyway
    pts, ts = pts[near], None if ts is None else ts[near]
    keep = ~np.asarray(ground_mask(pts @ R_level_lidar.T), bool)
    return pts[keep], None if ts is None else ts[keep]


def deskew_stamps(time_offset: Array | None, deskew: bool) -> Array:
    """The per-point times handed to KISS-ICP: ``time_offset`` where ``deskew`` and the times
    differ (KISS-ICP normalises them itself, and equal times would give NaN), else empty."""
    ts = time_offset
    if deskew and ts is not None and len(ts) and ts.max() > ts.min():
        return ts
    return np.array([])


def needs_deskew(scan: Scan, scan_interval_s: float) -> bool:
    """Whether KISS-ICP should deskew a sequence of such scans: the scan's sweep (the spread
    of its ``time_offset`` [s]) covers at least half ``scan_interval_s`` [s], the time
    between scans. False for an empty scan or an interval that is not finite and positive.

    A sweep much shorter than the interval is registered as it is: KISS-ICP would smear the
    whole interval's motion over the sweep.
    """
    if len(scan) == 0 or not np.isfinite(scan_interval_s) or scan_interval_s <= 0:
        return False
    sweep = float(scan.time_offset.max() - scan.time_offset.min())
    return sweep >= 0.5 * scan_interval_s
