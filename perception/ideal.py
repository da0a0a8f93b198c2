"""The seed paper's ideal range/bearing sensor (Sec. IV), with occlusion by raycasting.

The paper observes z_j = (r_j, beta_j) for every landmark within the LIDAR's field of view and
its 80 m maximum range, with zero-mean Gaussian noise sigma_r = 2 cm and sigma_beta = 0.3 deg.
We add what the paper leaves implicit: a rock is observed only if a ray actually reaches it.
Rays go from the LIDAR to the rock's centre and to three points at 0.7 R from it (above, and
either side across the line of sight); the rock is visible when any of them first hits that
rock, not the terrain or another rock. Range is horizontal, from the LIDAR to the true centre;
bearing is counter-clockwise from the rover heading.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.config import Lidar
from roverslam.datasets.geometry import wrap_angle
from roverslam.datasets.records import Landmark, RangeBearing

from .lidar import lidar_model
from .scene import LidarScene

Array = NDArray[np.float64]
PROBE_FRACTION = 0.7  # probe points at this fraction of the radius from the centre


def _limits(sensor: Lidar) -> tuple[float, float, float, float, float, float]:
    """Range gate, sigma_r, sigma_beta and the beam table's elevation span, all from the
    scenario's LIDAR config (so ``sigma_beta_deg`` is the one the scenario states)."""
    if not isinstance(sensor, Lidar):
        raise TypeError("the ideal sensor takes the scenario's LIDAR config (sensors.lidar)")
    m = lidar_model(sensor)
    return (
        sensor.min_range_m,
        sensor.max_range_m,
        sensor.sigma_r_m,
        math.radians(sensor.sigma_beta_deg),
        float(m.elevation_rad.min()),
        float(m.elevation_rad.max()),
    )


def visible_rocks(
    scene: LidarScene, T_world_lidar: Array, rocks: tuple[Landmark, ...], sensor: Lidar
) -> NDArray[np.bool_]:
    """(K,) True where rock k is within range and field of view and a ray reaches it."""
    rmin, rmax, _, _, el_lo, el_hi = _limits(sensor)
    if not rocks:
        return np.zeros(0, dtype=bool)
    o = np.asarray(T_world_lidar, dtype=np.float64)[:3, 3]
    c = np.array([r.centre for r in rocks])
    rad = np.array([r.radius for r in rocks])
    d = c - o
    horiz = np.hypot(d[:, 0], d[:, 1])
    dist = np.linalg.norm(d, axis=1)
    # elevation relative to the LIDAR's own horizontal plane (its z axis), +- the rock's size
    z_axis = np.asarray(T_world_lidar)[:3, 2]
    el = np.arcsin(np.clip(d @ z_axis / dist, -1.0, 1.0))
    half = np.arcsin(np.clip(rad / np.maximum(dist, rad), 0.0, 1.0))
    cand = (horiz <= rmax) & (dist >= rmin) & (el + half >= el_lo) & (el - half <= el_hi)
    out = np.zeros(len(rocks), dtype=bool)
    idx = np.flatnonzero(cand)
    if len(idx) == 0:
        return out
    u = d[idx] / dist[idx, None]
    up = np.array([0.0, 0.0, 1.0])
    side = np.cross(u, up)
    side /= np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-12)
    r = PROBE_FRACTION * rad[idx, None]
    probes = np.stack([c[idx], c[idx] + r * up, c[idx] + r * side, c[idx] - r * side], axis=1)
    labels = scene.first_label(np.broadcast_to(o, (len(idx) * 4, 3)), probes.reshape(-1, 3))
    ids = np.array([rocks[i].id for i in idx])
    out[idx] = (labels.reshape(-1, 4) == ids[:, None]).any(axis=1)
    return out


def ideal_observations(
    scene: LidarScene,
    T_world_lidar: Array,
    rocks: tuple[Landmark, ...],
    lidar_cfg: Lidar,
    t: float,
    rng: np.random.Generator,
    T_world_base: Array | None = None,
) -> tuple[list[RangeBearing], list[int]]:
    """The paper's z = (r, beta) of every visible rock, noisy, in rock-id order, and apart (the
    truth stream) the rock id of each.

    Visibility is raycast from the LIDAR. Range and bearing are those of the paper's Eq. (8)
    from the rover's state q = (x, y, psi): from the base's position along the base's heading
    when ``T_world_base`` is given, else from the LIDAR's position along its x axis (the
    default mount has no yaw).
    """
    _, _, sigma_r, sigma_beta, _, _ = _limits(lidar_cfg)
    vis = visible_rocks(scene, T_world_lidar, rocks, lidar_cfg)
    ref = np.asarray(T_world_lidar if T_world_base is None else T_world_base)
    heading = math.atan2(ref[1, 0], ref[0, 0])
    o = ref[:3, 3]
    W = np.diag([sigma_r**2, sigma_beta**2])
    out, ids = [], []
    for k in np.flatnonzero(vis):
        rock = rocks[k]
        dx, dy = rock.centre[0] - o[0], rock.centre[1] - o[1]
        n_r, n_b = rng.standard_normal(2)
        r = math.hypot(dx, dy) + sigma_r * n_r
        b = float(wrap_angle(math.atan2(dy, dx) - heading + sigma_beta * n_b))
        out.append(RangeBearing(t=t, range=r, bearing=b, covariance=W.copy()))
        ids.append(int(rock.id))
    return out, ids
