"""Landmark extraction: rock returns -> clusters -> sphere fits -> the paper's z = (r, beta).

Per scan, in the level frame (LIDAR at the origin, z up, x along the rover heading):

1. Ground removal by local planes (``ground.segment_ground``), robust to slopes and hills.
   Returns whose range drops short of their ring's neighbours on both sides (``range_drop``:
   a body in front of the ground, by the height the drop implies on the beam) fit no plane:
   a plane through one ring's arc would otherwise follow a small rock that only that ring
   hits, and its returns would stand nowhere above "ground".
2. Clustering on the range image of the non-ground returns and of those standing at least
   ``grow_height_m`` above the ground (a rock's foot, which a beam grazing a small far rock
   often is most of its returns): neighbours (same ring, next columns; next rings, same
   column) join when their 3-D gap is below a threshold that grows with range and the local
   beam spacing (after Bogoslavskyi & Stachniss 2016, "Fast range image-based segmentation of
   sparse 3D laser scans"), then connected components. A cluster is a rock candidate when it
   has ``min_points`` returns (``min_points_rings`` when they span two rings or more: a
   multi-ring cluster is a body standing up, not a streak along one ring), ``min_core`` of
   them non-ground, and its top stands
   ``min_height_m`` above the ground (clusters of ground noise alone have no core). A cluster
   of one ring also needs ``min_core`` returns in front by the range drop (``drop_gate_m``: a
   swell of the terrain that the ring follows drops no range). Where ``min_core`` returns'
   range drop implies ``min_height_m`` and agrees with their height above the plane (within
   ``drop_over_height_max`` times it: a crest before a dip drops more than it stands), a body
   stands there, and where the beam table spaces its rings so that a ``tall_rock_m`` body
   spans fewer than two of them (``expected_rings``), ``min_points_tall`` returns suffice:
   far out a sparse sensor puts two or three returns on a rock (0.35 deg rings at 45 m are
   0.27 m apart), where a dense one puts more and keeps the stricter sizes.
3. Per cluster, a geometric sphere fit (Gauss-Newton on |p - c| - R, with a weak prior on R from
   the cluster's lateral extent): a LIDAR sees only a rock's near side, so the centroid sits
   ~R/2 too close; the sphere centre removes that bias. A cluster that one sphere explains
   poorly is split in two (two touching rocks) when two spheres explain it much better.
   With two returns (or three on one ring's arc) a sphere's four unknowns are not posed and
   the centre is ``behind_centroid``: the radius prior behind the returns along the ray, its
   width the depth variance.
   Fits too wide for the returns' spread, too far from them, or whose top return stands
   lower than ``min_top_over_radius`` R (a rock buried by a quarter of its diameter stands
   1.5 R: ``Rocks.burial_fraction``) are terrain swells, not rocks.
4. z = (r, beta): horizontal range and bearing (counter-clockwise from the heading) of the
   centre, covariance from the fit's (J^T J)^-1 sigma_r^2 plus a floor for shape error,
   calibrated against the truth (``ExtractParams.covariance_scale``; on one ring's arc only
   the returns' information is, the radius prior's width being the depth's there),
   propagated through the polar Jacobian (paper Sec. IV, z_j = (r_j, beta_j)).

The true rock id (majority label of the cluster's points) rides along for oracle association
only; nothing above uses it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.records import RangeBearing, Scan
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .ground import GroundParams, segment_ground
from .lidar import LidarModel

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class ExtractParams:
    # stiffer than the segmenter's planes: a plane through one ring's arc can follow the foot
    # of a small rock that only that ring hits (docs/design/perception.md)
    ground: GroundParams = GroundParams(min_spread=0.75)
    gap_m: float = 0.15  # base neighbour gap, plus gap_beams * range * angular spacing
    gap_beams: float = 2.5
    min_points: int = 5  # returns of a rock seen by one ring...
    min_points_rings: int = 3  # ...or by two rings or more (multi-ring clusters)
    min_height_m: float = 0.2  # the cluster's top must stand this far above the ground
    grow_height_m: float = 0.04  # returns this far above the ground join a rock's cluster...
    min_core: int = 2  # ...whose cluster holds this many non-ground returns
    max_radius_m: float = 3.0  # larger fits are terrain, not rocks
    max_radius_over_extent: float = 1.6  # so are fits much wider than the returns' spread
    max_rms_over_radius: float = 0.25  # and fits that miss the returns by a quarter radius
    min_top_over_radius: float = 0.5  # and spheres whose top return is this low for their size
    fit_iterations: int = 8
    # the radius prior: half the returns' lateral extent (plus half a column), 1 sigma
    # ``radius_prior_rel`` of it plus ``radius_prior_m``; it alone places the centre behind
    # one ring's arc, so its width is the depth variance reported there
    radius_prior_rel: float = 0.3
    radius_prior_m: float = 0.02
    split_min_points: int = 16
    split_gain: float = 0.35  # split when two spheres' residual variance < gain x one sphere's
    shape_floor_m: float = 0.01  # centre covariance floor for shape/model error [m]
    # Calibration of the reported covariance against the truth (the fit's own is conservative:
    # its residuals are not white across a rock's returns). The centre covariance is the fit's
    # plus the shape floor, times ``covariance_scale``; the (r, beta) covariance adds the floors
    # below. Chosen on calibration datasets (``roverslam generate --seed 2001..2004``, not the
    # benchmark's) so that the observations' NIS against the true rocks, inside the chi^2_2
    # 0.999 gate, averages its 2 dof with its range and bearing parts about equal
    # (``python -m benchmarks.bench_extraction_noise DATASET`` prints them and gates the mean);
    # the earlier, larger scale and floors left it far below. The repeating share of a rock's error
    # they were meant to absorb is the EKF's landmark walk now (``Estimation.landmark_walk_m``).
    # What the calibration did to the filters, and its heavy tails: docs/design/perception.md
    # ("The reported covariance")
    covariance_scale: float = 0.35
    range_floor_m: float = 0.01
    bearing_floor_deg: float = 0.0
    # the range drop along a ring (``range_drop``, searched ``drop_width_m`` either side; 0
    # switches it off): returns whose drop implies ``drop_height_m`` above flat ground stand
    # in front of the ground and fit no ground plane; a cluster on one ring needs ``min_core``
    # returns whose drop implies ``drop_gate_m`` (a swell of the terrain drops no range)
    drop_height_m: float = 0.1
    drop_width_m: float = 2.0
    drop_gate_m: float = 0.05
    drop_min_depression_deg: float = 2.0
    min_points_tall: int = 2  # returns of a cluster whose range drop shows a body (module doc)
    drop_over_height_max: float = 2.5
    tall_rock_m: float = 0.4  # ...where a body this tall spans fewer than two rings


@dataclass(frozen=True, slots=True)
class Detection:
    """One rock found in a scan, in the level frame."""

    centre: Array  # (3,) [m] sphere centre, level frame
    radius: float  # [m] fitted radius
    n_points: int
    rms_m: float  # fit residual rms [m]
    cov_xy: Array  # (2, 2) [m^2] horizontal centre covariance
    support: NDArray[np.int64] = field(repr=False)  # (n_points,) indices of its returns in the scan
    top_m: float = float("nan")  # [m] highest return above the local ground
    extent_m: float = float("nan")  # [m] lateral extent of the returns seen from the sensor

    @property
    def range_bearing(self) -> tuple[float, float]:
        return math.hypot(self.centre[0], self.centre[1]), math.atan2(
            self.centre[1], self.centre[0]
        )


def scan_rings(scan: Scan, model: LidarModel) -> NDArray[np.intp]:
    """(N,) beam index of each return: the scan's own, or, where the scan carries none (all
    zero, or out of the model's table, as in KITTI files), the beam nearest in elevation."""
    ring = scan.ring.astype(np.intp)
    if len(ring) and (ring.max() >= model.n_beams or (ring.max() == 0 and model.n_beams > 1)):
        p = scan.points.astype(np.float64)
        el = np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1]))
        edges = 0.5 * (model.elevation_rad[1:] + model.elevation_rad[:-1])
        ring = np.searchsorted(edges, el)
    return ring


def scan_columns(scan: Scan, model: LidarModel, ring: NDArray | None = None) -> NDArray[np.intp]:
    """(N,) column index of each return from its azimuth in the sensor frame."""
    ring = scan_rings(scan, model) if ring is None else ring
    az = np.arctan2(scan.points[:, 1], scan.points[:, 0]) - model.azimuth_offset_rad[ring]
    return np.rint(az * (model.columns / (2.0 * np.pi))).astype(np.intp) % model.columns


@nb.njit(cache=True)
def _window_max(image: Array, reach: NDArray[np.intp], ring: NDArray, col: NDArray[np.intp]):
    """(2, N) the largest value of ``image`` (B, C) along each return's ring over the ``reach``
    columns after its column (row 0) and over those before it (row 1), circular; -inf where
    every cell is empty (NaN): a sparse table of power-of-two windows (level j holds the
    maximum of 2^j cells from each column), two lookups per return. The maximum is exact, so
    the bits do not depend on how the windows overlap."""
    B, C = image.shape
    n = len(ring)
    kmax = 1
    for i in range(n):
        kmax = max(kmax, reach[i])
    L = 1
    while (1 << L) <= kmax:
        L += 1
    table = np.empty((L, B, C))
    for r in range(B):
        for c in range(C):
            v = image[r, c]
            table[0, r, c] = v if v == v else -np.inf  # NaN: empty
    for lv in range(1, L):
        h = 1 << (lv - 1)
        for r in range(B):
            for c in range(C):
                table[lv, r, c] = max(table[lv - 1, r, c], table[lv - 1, r, (c + h) % C])
    out = np.empty((2, n))
    for i in range(n):
        k = reach[i]
        j = 0
        while (2 << j) <= k:
            j += 1
        w = 1 << j
        r, c = ring[i], col[i]
        for side in range(2):
            start = c + 1 if side == 0 else c - k
            a = table[j, r, start % C]
            b = table[j, r, (start + k - w) % C]
            out[side, i] = max(a, b)
    return out


def range_drop(
    points: Array,
    points_level: Array,
    ring: NDArray,
    col: NDArray[np.intp],
    model: LidarModel,
    params: ExtractParams,
) -> Array:
    """(N,) [m] the height above the ground that the range drop along its ring implies for each
    return, 0 where there is none: a body between the sensor and the ground shortens the range
    of the returns it catches against the ring's ground returns beyond it on both sides, a cue
    that needs no ground fit. A beam at depression angle a below the level horizon (from the
    return's own direction in ``points_level``) that meets a point h above flat ground falls
    short of the ground by h / sin(a) along the beam. The drop taken is the smaller of the two
    sides' largest range within ``drop_width_m`` of the return (converted to columns at its
    range from ``model.columns``; a side without returns there, a shadow or the sky, takes the
    other's), less the return's range and 3 sqrt(2) sigma_r (two returns' noise); a is floored
    at ``drop_min_depression_deg`` (on an upslope a beam at the horizon still meets ground).
    ``points`` (N, 3) sensor frame, ``ring``/``col`` the returns' range-image cells."""
    n = len(points)
    if n == 0 or params.drop_width_m <= 0.0:
        return np.zeros(n)
    B, C = model.n_beams, model.columns
    rng_m = np.linalg.norm(points, axis=1)
    image = np.full((B, C), np.nan)
    image[ring, col] = rng_m
    rho = np.hypot(points_level[:, 0], points_level[:, 1])
    floor = math.sin(math.radians(params.drop_min_depression_deg))
    sin_a = np.clip(-points_level[:, 2] / np.maximum(rng_m, 1e-9), floor, 1.0)
    d_az = 2.0 * np.pi / C
    reach = np.ceil(params.drop_width_m / np.maximum(rho * d_az, 1e-9))
    reach = np.clip(reach, 1, C // 4).astype(np.intp)
    sides = _window_max(image, reach, ring, col)
    sides = np.where(np.isfinite(sides), sides, sides[::-1])  # a side with no return: the other
    far = sides.min(axis=0)
    drop = far - rng_m - 3.0 * math.sqrt(2.0) * model.sigma_r_m
    return np.where(np.isfinite(drop), np.maximum(drop, 0.0), 0.0) * sin_a


def expected_rings(model: LidarModel, ring: NDArray, rho_m: Array, height_m: float) -> Array:
    """(N,) how many of ``model``'s rings a body ``height_m`` tall standing at horizontal range
    ``rho_m`` [m] spans near each return's ``ring``: the height over the beam spacing there
    (the mean of the gaps to the rings below and above, from the beam table) at that range."""
    el = np.asarray(model.elevation_rad, np.float64)
    if len(el) < 2:
        return np.zeros(len(ring))
    gaps = np.diff(el)
    below = gaps[np.clip(ring - 1, 0, len(gaps) - 1)]
    above = gaps[np.clip(ring, 0, len(gaps) - 1)]
    step = np.where(ring <= 0, above, np.where(ring >= len(el) - 1, below, 0.5 * (below + above)))
    return height_m / np.maximum(np.asarray(rho_m) * step, 1e-9)


def cluster_range_image(
    points: Array, ring: NDArray, col: NDArray[np.intp], model: LidarModel, params: ExtractParams
) -> NDArray[np.intp]:
    """(N,) cluster id of each return (points in the sensor frame), range-image neighbours."""
    n = len(points)
    B, C = model.n_beams, model.columns
    image = np.full((B, C), -1, dtype=np.intp)
    image[ring, col] = np.arange(n)
    rng_m = np.linalg.norm(points, axis=1)
    d_az = 2.0 * np.pi / C
    rows, cols = [], []
    for db, dc in ((0, 1), (0, 2), (1, 0), (2, 0), (1, 1), (1, -1)):
        a = image[: B - db] if db else image
        b = np.roll(image, -dc, axis=1)[db:]
        ok = (a >= 0) & (b >= 0)
        i, j = a[ok], b[ok]
        step = np.hypot(abs(dc) * d_az, model.elevation_rad[ring[j]] - model.elevation_rad[ring[i]])
        gap = np.linalg.norm(points[i] - points[j], axis=1)
        near = gap < params.gap_m + params.gap_beams * np.minimum(rng_m[i], rng_m[j]) * step
        rows.append(i[near])
        cols.append(j[near])
    r, c = np.concatenate(rows), np.concatenate(cols)
    graph = coo_matrix((np.ones(len(r), np.int8), (r, c)), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def fit_sphere(
    P: Array,
    r_prior: float,
    sigma_prior: float,
    sigma_pt: float,
    iterations: int = 8,
    data_scale: float = 1.0,
) -> tuple[Array, float, float, Array]:
    """Geometric sphere fit: minimise sum(|p - c| - R)^2 / s^2 + (R - r_prior)^2 / sigma_prior^2.

    Starts behind the points' centroid (seen from the origin, i.e. the sensor). Returns the
    centre (3,), radius, residual rms and the (4, 4) covariance of (c, R): the inverse of the
    returns' information times ``1 / data_scale`` plus the prior's, both widened by the
    residual rms where it exceeds ``sigma_pt``. ``data_scale`` < 1 calibrates the returns'
    share alone (their residuals are not white), so where few returns leave the centre to the
    radius prior (one ring's arc: the depth behind it), the prior's width stays as it is.
    """
    cen = P.mean(axis=0)
    u = cen[:2] / max(np.hypot(cen[0], cen[1]), 1e-9)
    c = np.array(
        [cen[0] + 0.5 * r_prior * u[0], cen[1] + 0.5 * r_prior * u[1], P[:, 2].max() - r_prior]
    )
    R = r_prior
    w_pt, w_pr = 1.0 / sigma_pt, 1.0 / sigma_prior
    for _ in range(iterations):
        d = P - c
        dist = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
        res = np.concatenate([(dist - R) * w_pt, [(R - r_prior) * w_pr]])
        J = np.zeros((len(P) + 1, 4))
        J[:-1, :3] = -d / dist[:, None] * w_pt
        J[:-1, 3] = -w_pt
        J[-1, 3] = w_pr
        H = J.T @ J
        step = np.linalg.solve(H + 1e-9 * np.eye(4), -J.T @ res)
        c, R = c + step[:3], max(R + step[3], 0.02)
        if np.abs(step).max() < 1e-5:
            break
    dist = np.linalg.norm(P - c, axis=1)
    rms = float(np.sqrt(np.mean((dist - R) ** 2)))
    d = P - c
    J = np.zeros((len(P) + 1, 4))
    J[:-1, :3] = -d / np.maximum(dist, 1e-9)[:, None] * w_pt
    J[:-1, 3] = -w_pt
    J[-1, 3] = w_pr
    if data_scale == 1.0:
        cov = np.linalg.inv(J.T @ J + 1e-12 * np.eye(4)) * max(rms / sigma_pt, 1.0) ** 2
        return c, float(R), rms, cov
    H_data = J[:-1].T @ J[:-1]
    H_prior = np.zeros((4, 4))
    H_prior[3, 3] = w_pr**2
    info = (H_data / data_scale + H_prior) / max(rms / sigma_pt, 1.0) ** 2
    cov = np.linalg.inv(info + 1e-12 * np.eye(4))
    return c, float(R), rms, cov


def _radius_prior(P: Array, d_az: float) -> float:
    """Half the cluster's lateral extent seen from the sensor, plus half a column."""
    cen = P[:, :2].mean(axis=0)
    rr = max(np.hypot(*cen), 1e-6)
    lat = (P[:, 0] * -cen[1] + P[:, 1] * cen[0]) / rr
    return 0.5 * (np.ptp(lat) + rr * d_az)


def behind_centroid(
    P: Array, r_prior: float, sigma_prior: float, lateral_sigma_m: float
) -> tuple[Array, float, float, Array]:
    """The centre of a rock too sparsely hit for a sphere (fewer returns than its four
    unknowns): ``r_prior`` behind the returns' horizontal centroid along the sensor's ray,
    with ``sigma_prior`` along the ray and ``lateral_sigma_m`` across it (1 sigma, [m]).
    Returns what ``fit_sphere`` does: centre (3,) (z: the returns' mean height), radius
    ``r_prior``, residual rms 0 (no shape is tested) and the (4, 4) covariance of (c, R)
    (z: 1e6 m^2, unobserved)."""
    cen = P.mean(axis=0)
    rho = max(float(np.hypot(cen[0], cen[1])), 1e-9)
    u = cen[:2] / rho
    v = np.array([-u[1], u[0]])
    cov = np.zeros((4, 4))
    cov[:2, :2] = sigma_prior**2 * np.outer(u, u) + lateral_sigma_m**2 * np.outer(v, v)
    cov[2, 2] = 1e6
    cov[3, 3] = sigma_prior**2
    c = np.array([cen[0] + r_prior * u[0], cen[1] + r_prior * u[1], cen[2]])
    return c, float(r_prior), 0.0, cov


def _fit(P: Array, d_az: float, sigma_r: float, p: ExtractParams, one_ring: bool = False):
    r0 = max(_radius_prior(P, d_az), 0.05)
    # a sphere's four unknowns: two returns and the prior leave it singular, three on one
    # ring's arc (one height) barely posed
    if len(P) < (4 if one_ring else 3):
        rho = float(np.hypot(*P[:, :2].mean(axis=0)))
        lateral = math.hypot(rho * d_az / math.sqrt(12.0), max(sigma_r, 0.01))
        return behind_centroid(P, r0, p.radius_prior_rel * r0 + p.radius_prior_m, lateral)
    # the returns' covariance calibrated (``covariance_scale``): on one ring's arc the
    # returns' share alone, the depth behind it being the radius prior's; elsewhere all of it
    scale = p.covariance_scale
    c, R, rms, cov = fit_sphere(
        P,
        r0,
        p.radius_prior_rel * r0 + p.radius_prior_m,
        max(sigma_r, 0.01),
        p.fit_iterations,
        scale if one_ring else 1.0,
    )
    return c, R, rms, (cov if one_ring else scale * cov)


def _split(P: Array) -> NDArray[np.bool_]:
    """Two-means on the horizontal position, started from the extremes of the main axis."""
    xy = P[:, :2] - P[:, :2].mean(axis=0)
    axis = np.linalg.svd(xy, full_matrices=False)[2][0]
    s = xy @ axis
    a, b = xy[np.argmin(s)], xy[np.argmax(s)]
    side = s > 0
    for _ in range(8):
        side = np.sum((xy - b) ** 2, axis=1) < np.sum((xy - a) ** 2, axis=1)
        if side.all() or not side.any():
            break
        a, b = xy[~side].mean(axis=0), xy[side].mean(axis=0)
    return side


def _detect_cluster(
    P: Array,
    index: NDArray,
    top: Array,
    rings: NDArray,
    d_az: float,
    sigma_r: float,
    p: ExtractParams,
    depth: int = 0,
) -> list[Detection]:
    c, R, rms, cov = _fit(P, d_az, sigma_r, p, bool(np.all(rings == rings[0])))
    if len(P) >= p.split_min_points and depth < 3 and rms > max(3.0 * sigma_r, 0.03):
        side = _split(P)
        if min(side.sum(), (~side).sum()) >= p.min_points:
            parts = [(P[m], index[m], top[m], rings[m]) for m in (~side, side)]
            fits = [_fit(q[0], d_az, sigma_r, p) for q in parts]
            var2 = sum(f[2] ** 2 * len(q[0]) for f, q in zip(fits, parts, strict=True))
            if var2 / len(P) < p.split_gain * rms**2:
                return [
                    d
                    for q, idx, h, rg in parts
                    for d in _detect_cluster(q, idx, h, rg, d_az, sigma_r, p, depth + 1)
                ]
    extent = 2.0 * _radius_prior(P, d_az)
    if R > p.max_radius_m or R > p.max_radius_over_extent * extent / 2.0 + 0.05:
        return []  # a flat patch of terrain: no sphere as small as the returns' spread
    if rms > p.max_rms_over_radius * R + 3.0 * sigma_r:
        return []  # nothing like a rock
    if top.max() < p.min_top_over_radius * R:
        return []  # a wide, low swell: a rock that size stands higher
    cov_xy = cov[:2, :2] + p.covariance_scale * np.eye(2) * p.shape_floor_m**2
    return [
        Detection(
            c,
            R,
            len(P),
            rms,
            cov_xy,
            np.asarray(index, np.int64),
            float(top.max()),
            extent,
        )
    ]


def level_from_pose(T_world_lidar: Array, T_world_base: Array | None = None) -> Array:
    """(4, 4) T_level_lidar: the rotation from the LIDAR frame to the level frame (z up, x
    along the rover heading = the base's x axis projected on the horizontal; the LIDAR's own x
    axis when no base pose is given), no translation."""
    ref = T_world_lidar if T_world_base is None else T_world_base
    yaw = math.atan2(ref[1, 0], ref[0, 0])
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ T_world_lidar[:3, :3]
    return T


def detect_rocks(
    scan: Scan,
    model: LidarModel,
    params: ExtractParams | None = None,
    T_level_lidar: Array | None = None,
) -> list[Detection]:
    """Every rock found in ``scan`` (rendered by ``model``), centres in the level frame."""
    p = params or ExtractParams()
    pts_s = scan.points.astype(np.float64)
    R = np.eye(3) if T_level_lidar is None else np.asarray(T_level_lidar)[:3, :3]
    pts = pts_s @ R.T
    ring = scan_rings(scan, model)
    col = scan_columns(scan, model, ring)
    drop = range_drop(pts_s, pts, ring, col, model, p)
    ground, height = segment_ground(pts, p.ground, exclude=drop >= p.drop_height_m)
    keep = np.flatnonzero(~ground | (height >= p.grow_height_m))
    if len(keep) < min(p.min_points, p.min_points_rings, p.min_points_tall):
        return []
    ids = cluster_range_image(pts_s[keep], ring[keep], col[keep], model, p)
    order = np.argsort(ids, kind="stable")
    bounds = np.flatnonzero(np.diff(ids[order])) + 1
    d_az = 2.0 * np.pi / model.columns
    rho = np.hypot(pts[:, 0], pts[:, 1])
    out: list[Detection] = []
    for members in np.split(order, bounds):
        if len(members) < min(p.min_points, p.min_points_rings, p.min_points_tall):
            continue
        sel = keep[members]
        d, h = drop[sel], height[sel]
        # the tests that need no beam table first (each rejects on its own)
        if h.max() < p.min_height_m or (~ground[sel]).sum() < p.min_core:
            continue
        one_ring = len(np.unique(ring[sel])) < 2
        if one_ring and (d >= p.drop_gate_m).sum() < p.min_core:
            continue  # one ring's arc with no range drop: a swell of the terrain it follows
        # too few rings for a rock there (the beam table) and a range drop a body explains
        sparse = np.median(expected_rings(model, ring[sel], rho[sel], p.tall_rock_m)) < 2.0
        body = (d >= p.min_height_m) & (d <= p.drop_over_height_max * h)
        tall = bool(sparse) and int(body.sum()) >= p.min_core
        need = p.min_points if one_ring else p.min_points_rings
        if len(sel) < (min(need, p.min_points_tall) if tall else need):
            continue
        out += _detect_cluster(pts[sel], sel, h, ring[sel], d_az, model.sigma_r_m, p)
    return out


def to_range_bearing(
    det: Detection,
    t: float,
    params: ExtractParams | None = None,
    offset_xy: Array | None = None,
) -> RangeBearing:
    """The paper's z = (r, beta) of a detection (anything with ``centre`` and ``cov_xy``) with
    its covariance through the polar Jacobian, plus the floors of ``params``
    (``ExtractParams.range_floor_m``, ``bearing_floor_deg``); ``offset_xy`` (see
    ``offset_from_attitude``) moves the centre from the LIDAR to the rover base."""
    p = params or ExtractParams()
    x, y = float(det.centre[0]), float(det.centre[1])
    if offset_xy is not None:
        x, y = x + float(offset_xy[0]), y + float(offset_xy[1])
    r = math.hypot(x, y)
    J = np.array([[x / r, y / r], [-y / r**2, x / r**2]])
    cov = J @ det.cov_xy @ J.T + np.diag(
        [p.range_floor_m**2, math.radians(p.bearing_floor_deg) ** 2]
    )
    return RangeBearing(
        t=t,
        range=r,
        bearing=math.atan2(y, x),
        covariance=0.5 * (cov + cov.T),
    )


def lidar_offset_xy(T_world_lidar: Array, T_world_base: Array) -> Array:
    """(2,) [m] the LIDAR's horizontal position relative to the base, in the level frame of
    ``level_from_pose`` (x along the heading). On a tilted rover a 1.8 m mast leans the sensor
    by ~9 cm per 3 deg of roll or pitch, several times the paper's sigma_r = 2 cm, so
    observations of the paper's state q = (x, y, psi) of the base must add it back."""
    yaw = math.atan2(T_world_base[1, 0], T_world_base[0, 0])
    d = np.asarray(T_world_lidar)[:2, 3] - np.asarray(T_world_base)[:2, 3]
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


def level_from_attitude(roll: float, pitch: float, T_base_lidar: Array) -> Array:
    """(4, 4) T_level_lidar from the IMU's roll and pitch [rad] (ZYX Euler angles of the base,
    yaw removed: R_level_base = R_y(pitch) R_x(roll)) and the LIDAR mount; the sensor-side
    counterpart of ``level_from_pose``. NaN angles (no attitude measured) count as level."""
    r = 0.0 if not math.isfinite(roll) else float(roll)
    p = 0.0 if not math.isfinite(pitch) else float(pitch)
    cr, sr, cp, sp = math.cos(r), math.sin(r), math.cos(p), math.sin(p)
    R_lb = np.array([[cp, sp * sr, sp * cr], [0.0, cr, -sr], [-sp, cp * sr, cp * cr]])
    T = np.eye(4)
    T[:3, :3] = R_lb @ np.asarray(T_base_lidar)[:3, :3]
    return T


def offset_from_attitude(roll: float, pitch: float, T_base_lidar: Array) -> Array:
    """(2,) [m] the LIDAR's horizontal offset from the base in the level frame, from the IMU's
    roll and pitch and the mount (the sensor-side counterpart of ``lidar_offset_xy``)."""
    R_ll = level_from_attitude(roll, pitch, np.eye(4))[:3, :3]
    return (R_ll @ np.asarray(T_base_lidar)[:3, 3])[:2]


def extract_observations(
    scan: Scan,
    model: LidarModel,
    params: ExtractParams | None = None,
    T_level_lidar: Array | None = None,
    offset_xy: Array | None = None,
) -> tuple[list[RangeBearing], list[NDArray[np.int64]]]:
    """``extract_landmarks`` plus each observation's support: the indices of the scan points
    it was fitted to (what the scoring side joins with the truth's point labels)."""
    dets = detect_rocks(scan, model, params, T_level_lidar)
    obs = [to_range_bearing(d, scan.t, params, offset_xy) for d in dets]
    return obs, [d.support for d in dets]


def extract_landmarks(
    scan: Scan,
    model: LidarModel,
    params: ExtractParams | None = None,
    T_level_lidar: Array | None = None,
    offset_xy: Array | None = None,
) -> list[RangeBearing]:
    """Range/bearing observations of the rocks in ``scan`` at ``scan.t``; ``T_level_lidar``
    (see ``level_from_attitude``, from the IMU) levels the sensor frame (identity: the LIDAR is
    level and faces the heading, the default mount on level ground); ``offset_xy`` (see
    ``offset_from_attitude``) moves the origin from the LIDAR to the rover base, the point the
    paper's Eq. (8) observes."""
    return extract_observations(scan, model, params, T_level_lidar, offset_xy)[0]
