"""The seed paper's ideal range/bearing sensor (Sec. IV), with occlusion by raycasting.

The paper observes z_j = (r_j, beta_j) for every landmark within the LIDAR's field of view and
its 80 m maximum range, with zero-mean Gaussian noise sigma_r = 2 cm and sigma_beta = 0.3 deg.
We add what the paper leaves implicit: a rock is observed only if a ray actually reaches it.
Rays go from the LIDAR to the rock's centre and to three points at 0.7 R from it (above, and
either side across the line of sight); the rock is visible when any of them first hits that
rock, not the terrain or another rock. Range is horizontal, from the rover base (the LIDAR when
no base pose is given) to the true centre; bearing is counter-clockwise from the rover heading.
``gated_observations`` is the paper's sensor as the paper states it, without occlusion: every
rock centre within the range gate (for the kinematic synthetic dataset, roverslam/synthetic.py,
which has no meshes to raycast).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.config import Lidar
from roverslam.datasets.geometry import wrap_angle
from roverslam.datasets.records import Landmark, RangeBearing

from .lidar import lidar_model

if TYPE_CHECKING:  # the scene (Open3D) is only raycast by ``visible_rocks``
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


def range_bearing(
    origin_xy: Array,
    heading: float,
    centres_xy: Array,
    t: float,
    rng: np.random.Generator,
    sigma_r: float,
    sigma_beta: float,
    noisy: bool = True,
) -> list[RangeBearing]:
    """The paper's z = (r, beta) (Sec. IV) of each centre (K, 2) [m] seen from ``origin_xy``
    (2,) along ``heading`` [rad]: horizontal range plus N(0, sigma_r), bearing counter-clockwise
    from the heading plus N(0, sigma_beta) (no noise when not ``noisy``; the reported
    covariance W is always the sensor's, and the random stream is drawn either way)."""
    W = np.diag([sigma_r**2, sigma_beta**2])
    centres_xy = np.asarray(centres_xy, dtype=np.float64).reshape(-1, 2)
    noise = rng.standard_normal((len(centres_xy), 2)) * [sigma_r, sigma_beta]
    if not noisy:
        noise[:] = 0.0
    o = np.asarray(origin_xy, dtype=np.float64)
    # per element with libm's hypot and atan2 (numpy's vectorised ones can differ in the last
    # bit, and the same seed must keep giving the same bits)
    d = [(float(c[0] - o[0]), float(c[1] - o[1])) for c in centres_xy]
    r = [math.hypot(dx, dy) + n for (dx, dy), n in zip(d, noise[:, 0], strict=True)]
    b = [
        float(wrap_angle(math.atan2(dy, dx) - heading + n))
        for (dx, dy), n in zip(d, noise[:, 1], strict=True)
    ]
    return [
        RangeBearing(t=t, range=float(r[k]), bearing=float(b[k]), covariance=W.copy())
        for k in range(len(d))
    ]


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
    vis = np.flatnonzero(visible_rocks(scene, T_world_lidar, rocks, lidar_cfg))
    ref = np.asarray(T_world_lidar if T_world_base is None else T_world_base)
    heading = math.atan2(ref[1, 0], ref[0, 0])
    centres = np.array([rocks[k].centre[:2] for k in vis]).reshape(-1, 2)
    out = range_bearing(ref[:2, 3], heading, centres, t, rng, sigma_r, sigma_beta)
    return out, [int(rocks[k].id) for k in vis]


def gated_observations(
    q: Array,
    rocks: tuple[Landmark, ...],
    lidar_cfg: Lidar,
    t: float,
    rng: np.random.Generator,
    noisy: bool = True,
) -> tuple[list[RangeBearing], list[int]]:
    """The paper's sensor without occlusion: z = (r, beta) of every rock centre whose
    horizontal range from the planar state q = (x, y, psi) is within [min_range, max_range],
    and apart (the truth stream) the rock id of each. No noise when not ``noisy`` (the
    covariance stays the sensor's)."""
    sigma_r, sigma_beta = lidar_cfg.sigma_r_m, math.radians(lidar_cfg.sigma_beta_deg)
    if not rocks:
        return [], []
    c = np.array([r.centre[:2] for r in rocks])
    d = c - np.asarray(q[:2], dtype=np.float64)
    rng_true = np.hypot(d[:, 0], d[:, 1])
    vis = np.flatnonzero((rng_true >= lidar_cfg.min_range_m) & (rng_true <= lidar_cfg.max_range_m))
    out = range_bearing(q[:2], float(q[2]), c[vis], t, rng, sigma_r, sigma_beta, noisy)
    return out, [int(rocks[i].id) for i in vis]
