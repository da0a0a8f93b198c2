"""A level LIDAR over an analytic relief and spherical rocks, ray-marched in numpy.

The scans of the kinematic synthetic dataset (roverslam/synthetic.py), whose ground is a height
function rather than a mesh: rings x azimuths from a level sensor, each ray marched in 0.5 m
steps to the first point below the relief and refined by bisection, spheres intersected in
closed form; undistorted (time_offset = 0). Meshes go through ``LidarRenderer`` instead.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from roverslam.datasets.records import Landmark, Scan

Height = Callable[[np.ndarray, np.ndarray], np.ndarray]  # terrain height [m] at (x, y) [m]


def _ground_hits(origin: np.ndarray, dirs: np.ndarray, height: Height, steps: np.ndarray):
    """Range (R,) [m] of each ray's first hit on the relief (inf where none within ``steps``)."""
    hit_t = np.full(len(dirs), np.inf)
    down = np.flatnonzero(dirs[:, 2] < 0.05)
    P = origin + steps[None, :, None] * dirs[down, None, :]
    above = P[..., 2] - height(P[..., 0], P[..., 1]) > 0
    first = np.argmax(~above, axis=1)
    ok = ~above[np.arange(len(down)), first] & (first > 0)
    lo, hi = steps[first[ok] - 1], steps[first[ok]]
    d = dirs[down[ok]]
    for _ in range(12):  # bisection on the height difference
        mid = 0.5 * (lo + hi)
        p = origin + mid[:, None] * d
        a = p[:, 2] - height(p[:, 0], p[:, 1]) > 0
        lo, hi = np.where(a, mid, lo), np.where(a, hi, mid)
    hit_t[down[ok]] = 0.5 * (lo + hi)
    return hit_t


def render_relief_scan(
    q: np.ndarray,
    t: float,
    rocks: tuple[Landmark, ...],
    height: Height,
    lidar_height_m: float,
    n_rings: int = 16,
    n_azimuth: int = 360,
    elevation_deg: tuple[float, float] = (-30.0, 10.0),
    max_range_m: float = 80.0,
    min_range_m: float = 0.5,
    sigma_r_m: float = 0.0,
    rng: np.random.Generator | None = None,
) -> tuple[Scan, np.ndarray]:
    """A level LIDAR ``lidar_height_m`` above the relief at planar pose q = (x, y, psi), over
    spheres standing on the relief at the rocks' centres. Returns the scan (lidar frame) and,
    apart (truth), each point's label (0 ground, k rock k)."""
    z0 = float(height(np.array(q[0]), np.array(q[1]))) + lidar_height_m
    el = np.deg2rad(np.linspace(*elevation_deg, n_rings))
    az = np.linspace(-np.pi, np.pi, n_azimuth, endpoint=False)
    E, A = np.meshgrid(el, az, indexing="ij")
    ring = np.repeat(np.arange(n_rings), n_azimuth).astype(np.uint16)
    dirs_l = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
    c, s = np.cos(q[2]), np.sin(q[2])
    dirs = dirs_l @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]).T
    origin = np.array([q[0], q[1], z0])
    hit_t = _ground_hits(origin, dirs, height, np.arange(min_range_m, max_range_m + 0.5, 0.5))
    label = np.zeros(len(dirs), np.uint32)
    for rk in rocks:
        cz = float(height(np.array(rk.centre[0]), np.array(rk.centre[1])))
        oc = origin - np.array([rk.centre[0], rk.centre[1], cz])
        if np.linalg.norm(oc) > max_range_m + rk.radius:
            continue
        b = dirs @ oc
        disc = b * b - (oc @ oc - rk.radius**2)
        tt = -b - np.sqrt(np.maximum(disc, 0.0))
        closer = (disc > 0) & (tt > min_range_m) & (tt < hit_t)
        hit_t[closer], label[closer] = tt[closer], rk.id
    keep = np.isfinite(hit_t) & (hit_t <= max_range_m)
    r = hit_t[keep]
    if sigma_r_m > 0 and rng is not None:
        r = r + sigma_r_m * rng.standard_normal(len(r))
    pts = (dirs_l[keep] * r[:, None]).astype(np.float32)
    n = len(pts)
    scan = Scan(
        t=t,
        points=pts,
        intensity=np.ones(n, np.float32),
        ring=ring[keep],
        time_offset=np.zeros(n, np.float32),
    )
    return scan, label[keep]
