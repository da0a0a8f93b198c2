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
   0.27 m apart), where a dense one puts more and keeps the stricter sizes. With
   ``clutter_budget`` (off by default; the registry's ``ours-rocks-low-clutter``), a cluster
   these tests reject for its size or height is a rock where a body shows and its top stands
   above the scan's clutter floor (``clutter_floor``: a CFAR threshold from the exponential
   tail of the scan's clusters' tops; docs/design/perception.md).
3. Per cluster, a geometric sphere fit (Gauss-Newton on |p - c| - R, with a prior on R): a
   LIDAR sees only a rock's near side, so the centroid sits ~R/2 too close; the sphere centre
   removes that bias. The prior on R is the posterior of the rock's size (``size_posterior``)
   given the columns its returns span, the height of its highest return (the rock reaches it)
   and the site's size-frequency law (Golombek & Rapp 1997; ``ExtractParams.population_k``):
   far out a rock spans one or two columns whatever its size, and the column count alone
   would make every such rock a column wide. With noise along
   the rays the fit still sits a few millimetres short; a parametric bootstrap
   (``debias_centre``) removes that. A cluster that one sphere explains poorly is split in two
   (two touching rocks) when two spheres explain it much better. On one ring's arc the
   returns lie on that ring's chord through the rock, whose centre is the rock's axis: a
   circle fit in the level plane (``fit_circle``), its radius prior the chord's posterior.
   Returns of one column on several rings lie in that column's vertical plane, which cuts the
   rock in a circle centred at the foot of its centre: a circle fit there gives the depth, and
   the centre stays on the plane, the column's width its spread across it (``_one_column``;
   a sphere fit would put it a radius to one side or the other).
   With two returns (one ring) or fewer than three (several rings) the centre is
   ``behind_centroid``: the prior's depth behind the returns along the ray, its width the
   depth variance.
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
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numba as nb
import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.records import RangeBearing, Scan
from roverslam.datasets.rock_population import golombek_rapp_density
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .ground import GroundParams, segment_ground
from .lidar import LidarModel

Array = NDArray[np.float64]

# Bumped by every change that moves the extracted observations; ``roverslam generate`` records
# it in a dataset's manifest (``extraction``), so a resumed run never mixes two extractors and a
# benchmark's cache made by another one is made again (benchmarks/common.py ``generated``).
EXTRACTOR_VERSION = 5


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
    # the radius prior (``radius_prior``): the site's rock sizes (the Golombek-Rapp law of
    # abundance ``population_k`` on ``population_diameter_m``, the scenario's defaults) given
    # the number of columns the returns span; its 1 sigma is the posterior's spread and
    # ``radius_prior_m`` (shape) together. It alone places the centre behind one ring's arc,
    # so its width is the depth variance reported there
    population_k: float = 0.05
    population_diameter_m: tuple[float, float] = (0.4, 2.0)
    population_burial_fraction: float = 0.25
    radius_prior_m: float = 0.02
    # the size posterior's rock reaches the cluster's highest return less this [m] (the local
    # ground's height error under a rock: ``size_posterior``'s ``top_m``)
    top_slack_m: float = 0.03
    shape_prior_rel: float = 0.3  # the shape tests' fit: 1 sigma of its extent radius prior
    split_min_points: int = 16
    split_gain: float = 0.35  # split when two spheres' residual variance < gain x one sphere's
    shape_floor_m: float = 0.01  # centre covariance floor for shape/model error [m]
    # Calibration of the reported covariance against the truth (the fit's own is conservative:
    # its residuals are not white across a rock's returns). The centre covariance is the fit's
    # plus the shape floor, times ``covariance_scale``; the (r, beta) covariance adds the floors
    # below. Chosen on calibration scenes (``roverslam.perceive.scenario_scans`` at seed 2001,
    # the paper scenario and ``scenarios/ci.yaml``, not the benchmarks') so that the detections'
    # NEES against the true rocks, inside the chi^2_2 0.999 gate, averages its 2 dof between
    # the two sensors (``python -m benchmarks.bench_perception`` gates it on the benchmark's
    # scenes, ``python -m benchmarks.bench_extraction_noise DATASET`` on a dataset's
    # observations). What the calibration does to the filters, and its heavy tails:
    # docs/design/perception.md ("The reported covariance")
    covariance_scale: float = 0.35
    covariance_scale_one_ring: float = 0.5  # the same for a circle fit to one ring's arc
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
    # the low-clutter tests (``clutter_budget`` 0: off, the tests above alone): a cluster the
    # tests above reject for its size or height, where a body shows (``low_clutter_accepts``),
    # is a rock when its top stands where the scan's terrain is expected to raise at most
    # ``clutter_budget`` clusters (``clutter_floor``: the exponential tail of the scan's
    # clusters' tops, fitted on ``clutter_fit_m``, as a CFAR detector sets its threshold from
    # the clutter around it), and at least ``low_clutter_min_height_m``; its centre covariance
    # times ``low_clutter_covariance_scale`` (calibrated as ``covariance_scale``)
    clutter_budget: float = 0.0
    low_clutter_min_height_m: float = 0.15
    clutter_fit_m: tuple[float, float] = (0.06, 0.16)
    low_clutter_covariance_scale: float = 1.0
    # a centre placed behind one or two returns (``behind_centroid``) at the depth their
    # height above the rock's centre leaves (the centre (1 - 2 b) R above the ground), not a
    # radius or the chord posterior's (the returns of a far rock lie on its upper side)
    height_aware_depth: bool = False
    # the sphere fit's bias under range noise, removed by a parametric bootstrap
    # (``debias_centre``): this many noisy copies of the fitted rock's returns, refitted
    # (0: the fit as it is); ``debias_seed`` seeds them, so a scan's centres are the same
    # bits every run
    debias_draws: int = 16
    debias_seed: int = 0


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
    returns' information times ``1 / data_scale`` plus the prior's, widened by the residual rms
    where it exceeds ``sigma_pt`` (``data_scale`` calibrates the returns' share alone: where
    few returns leave the depth to the radius prior, the prior's width is the depth's).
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
    J = np.empty((len(P), 4))  # the returns' rows alone: the prior's information is added below
    J[:, :3] = -d / np.maximum(dist, 1e-9)[:, None] * w_pt
    J[:, 3] = -w_pt
    info = J.T @ J / data_scale
    info[3, 3] += w_pr**2
    cov = np.linalg.inv(info / max(rms / sigma_pt, 1.0) ** 2 + 1e-12 * np.eye(4))
    return c, float(R), rms, cov


def _radius_prior(P: Array, d_az: float) -> float:
    """Half the cluster's lateral extent seen from the sensor, plus half a column."""
    cen = P[:, :2].mean(axis=0)
    rr = max(np.hypot(*cen), 1e-6)
    lat = (P[:, 0] * -cen[1] + P[:, 1] * cen[0]) / rr
    return 0.5 * (np.ptp(lat) + rr * d_az)


def _line_of_sight(P: Array) -> tuple[Array, float, Array, Array]:
    """The returns' centroid (3,), its horizontal range from the sensor [m], and the horizontal
    unit vectors along the ray to it and across it (counter-clockwise)."""
    cen = P.mean(axis=0)
    rho = max(float(np.hypot(cen[0], cen[1])), 1e-9)
    u = cen[:2] / rho
    return cen, rho, u, np.array([-u[1], u[0]])


def behind_centroid(
    P: Array,
    r_prior: float,
    sigma_prior: float,
    lateral_sigma_m: float,
    dz: Array | None = None,
) -> tuple[Array, float, float, Array]:
    """The centre of a rock too sparsely hit for a sphere (fewer returns than its four
    unknowns): behind the returns' horizontal centroid along the sensor's ray by the depth a
    sphere of radius ``r_prior`` puts there (the mean of sqrt(r_prior^2 - lat^2) over the
    returns, ``lat`` each one's offset across the ray from their middle; with ``dz``, each
    return's height above the centre [m], sqrt(r_prior^2 - lat^2 - dz^2): a return above
    the centre lies nearer to its axis), with ``sigma_prior`` along the ray and
    ``lateral_sigma_m`` across it (1 sigma, [m]).
    Returns what ``fit_sphere`` does: centre (3,) (z: the returns' mean height), radius
    ``r_prior``, residual rms 0 (no shape is tested) and the (4, 4) covariance of (c, R)
    (z: 1e6 m^2, unobserved)."""
    cen, _, u, v = _line_of_sight(P)
    cov = np.zeros((4, 4))
    cov[:2, :2] = sigma_prior**2 * np.outer(u, u) + lateral_sigma_m**2 * np.outer(v, v)
    cov[2, 2] = 1e6
    cov[3, 3] = sigma_prior**2
    # a return ``lat`` across the ray from the returns' middle lies sqrt(r^2 - lat^2) in front
    # of the centre, not r
    lat = P[:, 0] * -u[1] + P[:, 1] * u[0]
    lat = lat - lat.mean()
    off = lat**2 if dz is None else lat**2 + np.asarray(dz) ** 2
    depth = float(np.mean(np.sqrt(np.maximum(r_prior**2 - off, 0.0))))
    c = np.array([cen[0] + depth * u[0], cen[1] + depth * u[1], cen[2]])
    return c, float(r_prior), 0.0, cov


def debias_centre(
    P: Array,
    c: Array,
    R: float,
    sigma_r: float,
    refit,
    draws: int,
    rng: np.random.Generator,
) -> Array:
    """The centre ``c`` of a sphere (radius ``R``) fitted to returns ``P`` (sensor at the
    origin), less the fit's bias estimated by a parametric bootstrap (Efron & Tibshirani 1993,
    "An Introduction to the Bootstrap", Ch. 10): the rays of the returns that hit the fitted
    sphere are cast at it, their ranges drawn ``draws`` times with the sensor's Gaussian noise
    ``sigma_r`` [m], and ``refit(points (draws, M, 3)) -> centres (draws, 3)`` run on them; the
    bias is the draws' mean centre minus ``c``. A geometric sphere fit to one side of a rock,
    with noise along the rays, places the centre short of the truth at any number of returns
    (the returns' distance from the centre is not a zero-mean residual there);
    docs/design/perception.md. Fewer than three returns whose rays hit the fitted sphere leave
    ``c`` as it is."""
    U = P / np.maximum(np.linalg.norm(P, axis=1), 1e-9)[:, None]
    b = U @ c
    disc = b * b - (float(c @ c) - R * R)
    hit = disc > 0.0
    if draws <= 0 or int(hit.sum()) < 3:
        return c
    U, t = U[hit], b[hit] - np.sqrt(disc[hit])
    noisy = t[None, :] + rng.normal(0.0, sigma_r, (draws, len(t)))
    return c - (refit(U[None, :, :] * noisy[:, :, None]).mean(axis=0) - c)


def fit_sphere_centres(
    P: Array, r_prior: float, sigma_prior: float, sigma_pt: float, iterations: int = 8
) -> Array:
    """``fit_sphere``'s centre for each of K point sets at once: ``P`` (K, N, 3) -> (K, 3), the
    same start, steps and radius floor, run ``iterations`` Gauss-Newton steps."""
    cen = P.mean(axis=1)
    u = cen[:, :2] / np.maximum(np.hypot(cen[:, 0], cen[:, 1]), 1e-9)[:, None]
    c = np.stack(
        [
            cen[:, 0] + 0.5 * r_prior * u[:, 0],
            cen[:, 1] + 0.5 * r_prior * u[:, 1],
            P[:, :, 2].max(axis=1) - r_prior,
        ],
        axis=1,
    )
    R = np.full(len(P), float(r_prior))
    w_pt, w_pr = 1.0 / sigma_pt, 1.0 / sigma_prior
    K, N = P.shape[:2]
    for _ in range(iterations):
        d = P - c[:, None, :]
        dist = np.maximum(np.linalg.norm(d, axis=2), 1e-9)
        J = np.zeros((K, N + 1, 4))
        J[:, :N, :3] = -d / dist[:, :, None] * w_pt
        J[:, :N, 3] = -w_pt
        J[:, N, 3] = w_pr
        res = np.concatenate([(dist - R[:, None]) * w_pt, ((R - r_prior) * w_pr)[:, None]], axis=1)
        H = np.einsum("kni,knj->kij", J, J) + 1e-9 * np.eye(4)
        step = np.linalg.solve(H, -np.einsum("kni,kn->ki", J, res)[:, :, None])[:, :, 0]
        c, R = c + step[:, :3], np.maximum(R + step[:, 3], 0.02)
    return c


class SizePosterior(NamedTuple):
    """A rock's size seen from its returns (``size_posterior``), each a mean and 1 sigma [m]."""

    radius_m: float
    radius_sigma_m: float
    chord_m: float  # the half-width of the widest ring's chord
    chord_sigma_m: float


def size_posterior(
    n_columns: int,
    spacing_m: float,
    k: float,
    diameter_m: tuple[float, float],
    ring_offset_max_m: float | None = None,
    burial_fraction: float = 0.25,
    top_m: float | None = None,
) -> SizePosterior:
    """The radius of a rock whose returns span ``n_columns`` columns ``spacing_m`` [m] apart at
    its range, and the half-width of its widest ring's chord: the means and spreads of the
    posterior over its diameter D
    given the Golombek & Rapp (1997) size-frequency law of abundance ``k`` on ``diameter_m``
    (``roverslam.datasets.rock_population``) as the prior and, as the likelihood, the chance
    that the widest ring's chord spans n columns of a random phase: 1 - |W / spacing - n| (a
    triangle about W = n spacing) for a chord W = D sqrt(1 - (h / R)^2), averaged over the
    ring's height h above the centre, uniform within ``ring_offset_max_m`` of it (half the ring
    spacing there; the widest of several rings is the nearest to the centre) or, for a rock
    that one ring hits (None), anywhere on its visible side, from the ground (a rock buried by
    ``burial_fraction`` of its diameter shows h >= -(1 - 2 b) R) to its top. With ``top_m``
    (the highest return's height above the ground under the rock) only rocks that stand that
    high, (1 - b) D >= top_m, are possible: far out the rocks a scan finds on several rings are
    the taller ones, and the law's small rocks would make them too small. Many columns: the
    returns' extent, the prior aside; one or two columns far out: the site's typical rock, not
    the column spacing. Outside the law's diameters (no posterior), the returns' extent, n
    spacing, with the triangle's spread, for both."""
    lo, hi = diameter_m
    n = max(int(n_columns), 1)
    D = np.linspace(lo, hi, 1001)
    R = 0.5 * D
    u = (np.arange(9) + 0.5) / 9.0  # quadrature of the uniform height
    if ring_offset_max_m is None:
        h_over_r = -(1.0 - 2.0 * burial_fraction) + (2.0 - 2.0 * burial_fraction) * u
        kappa = np.broadcast_to(np.sqrt(np.clip(1.0 - h_over_r**2, 0.0, 1.0)), (len(D), 9))
    else:
        a = np.minimum(ring_offset_max_m / R, 1.0)[:, None] * (2.0 * u[None, :] - 1.0)
        kappa = np.sqrt(np.clip(1.0 - a**2, 0.0, 1.0))
    W = D[:, None] * kappa  # the chord
    joint = golombek_rapp_density(D, k)[:, None] * np.clip(1.0 - np.abs(W / spacing_m - n), 0, None)
    if top_m is not None:  # a rock reaches its highest return: (1 - b) D >= top
        joint *= ((1.0 - burial_fraction) * D >= top_m)[:, None]
    total = float(joint.sum())
    if not total > 0.0:
        sd = 0.5 * spacing_m / math.sqrt(6.0)
        return SizePosterior(0.5 * n * spacing_m, sd, 0.5 * n * spacing_m, sd)
    joint /= total

    def moments(x: Array) -> tuple[float, float]:
        m = float((joint * x).sum())
        return 0.5 * m, 0.5 * math.sqrt(max(float((joint * (x - m) ** 2).sum()), 0.0))

    return SizePosterior(*moments(np.broadcast_to(D[:, None], W.shape)), *moments(W))


def _columns_spanned(P: Array, d_az: float) -> tuple[int, float]:
    """The columns the returns span across the line of sight and the column spacing [m] at
    their range."""
    cen = P[:, :2].mean(axis=0)
    rr = max(float(np.hypot(*cen)), 1e-6)
    lat = (P[:, 0] * -cen[1] + P[:, 1] * cen[0]) / rr
    s = rr * d_az
    return int(round(float(np.ptp(lat)) / s)) + 1, s


def _size_of(
    P: Array, d_az: float, p: ExtractParams, rings: NDArray, above: Array | None = None
) -> SizePosterior:
    """``size_posterior`` of the returns ``P`` on ``rings``; the ring spacing is the returns'
    own, their height span over the rings they cover less one; with ``above`` (the returns'
    heights above the local ground [m]) the rock reaches its highest return, less
    ``ExtractParams.top_slack_m``."""
    offset = None
    n_rings = len(np.unique(rings))
    if n_rings > 1:
        offset = 0.5 * float(np.ptp(P[:, 2])) / (n_rings - 1)
    return size_posterior(
        *_columns_spanned(P, d_az),
        p.population_k,
        p.population_diameter_m,
        offset,
        p.population_burial_fraction,
        None if above is None else float(np.max(above)) - p.top_slack_m,
    )


def fit_circle(
    P: Array,
    w_prior: float,
    sigma_prior: float,
    sigma_pt: float,
    iterations: int = 8,
    data_scale: float = 1.0,
) -> tuple[Array, float, float, Array]:
    """Geometric circle fit in the xy plane of one ring's returns ``P`` (N, 3; ``_one_ring``
    hands it the beam plane's own coordinates): minimise sum(|p_xy - c| - w)^2 / s^2 +
    (w - w_prior)^2 / sigma_prior^2, the circle being the ring's chord through a rock. Starts
    ``w_prior`` behind the returns' centroid along the ray from the origin. Returns the centre
    (3,) (z: the returns' mean height), the chord half-width w, the residual rms and the
    (4, 4) covariance of (c, w) (z: 1e6 m^2, unobserved): the inverse of the returns'
    information times ``1 / data_scale`` plus the prior's, widened by the residual rms where
    it exceeds ``sigma_pt`` (``data_scale`` calibrates the returns' share alone; the depth
    behind a short arc is the prior's)."""
    xy = P[:, :2]
    cen = xy.mean(axis=0)
    u = cen / max(float(np.hypot(*cen)), 1e-9)
    c = cen + w_prior * u
    w = w_prior
    w_pt, w_pr = 1.0 / sigma_pt, 1.0 / sigma_prior

    def system(c: Array, w: float):
        d = xy - c
        dist = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
        J = np.zeros((len(xy) + 1, 3))
        J[:-1, :2] = -d / dist[:, None] * w_pt
        J[:-1, 2] = -w_pt
        J[-1, 2] = w_pr
        return np.concatenate([(dist - w) * w_pt, [(w - w_prior) * w_pr]]), J, dist

    for _ in range(iterations):
        res, J, _ = system(c, w)
        step = np.linalg.solve(J.T @ J + 1e-9 * np.eye(3), -J.T @ res)
        c, w = c + step[:2], max(w + step[2], 0.02)
        if np.abs(step).max() < 1e-5:
            break
    _, J, dist = system(c, w)
    rms = float(np.sqrt(np.mean((dist - w) ** 2)))
    info = J[:-1].T @ J[:-1] / data_scale
    info[2, 2] += w_pr**2
    cov3 = np.linalg.inv(info / max(rms / sigma_pt, 1.0) ** 2 + 1e-12 * np.eye(3))
    cov = np.zeros((4, 4))
    cov[np.ix_([0, 1, 3], [0, 1, 3])] = cov3
    cov[2, 2] = 1e6
    return np.array([c[0], c[1], float(P[:, 2].mean())]), float(w), rms, cov


def _one_ring(
    P: Array,
    above: Array,
    size: SizePosterior,
    d_az: float,
    sigma_r: float,
    p: ExtractParams,
) -> tuple[Array, float, Array]:
    """The centre (3,), the chord fit's residual rms and the (4, 4) covariance of a rock that
    one ring hits (returns ``P``,
    ``above`` the local ground [m]). The ring sweeps a cone, locally the plane through the
    sensor at the returns' elevation eps, and cuts the rock in a circle (the chord, radius the
    posterior's ``chord_m``) centred at the foot of the rock centre's perpendicular on that
    plane: a circle fit in the plane's own coordinates (``fit_circle``; with two returns the
    chord's depth behind them, ``behind_centroid``), then the step delta off the plane to the
    centre, which stands (1 - 2 b) R above the ground (b: ``population_burial_fraction``):
    horizontally -delta sin(eps) along the ray, a centimetre or two on a ring looking down at
    a rock it hits above its centre."""
    cen, rho, u, v = _line_of_sight(P)
    eps = math.atan2(float(cen[2]), rho)
    ce, se = math.cos(eps), math.sin(eps)
    a = P[:, :2] @ v
    b = (P[:, :2] @ u) * ce + P[:, 2] * se  # along the ray within the plane
    flat = np.column_stack([b[:, None] * u + a[:, None] * v, P[:, 2]])
    w0 = max(size.chord_m, 0.05)
    w_sigma = math.hypot(size.chord_sigma_m, p.radius_prior_m)
    if len(P) < 3:
        if p.height_aware_depth:  # the chord at the returns' height, not the posterior's
            r0 = max(size.radius_m, 0.05)
            dz = float(np.mean(above)) - (1.0 - 2.0 * p.population_burial_fraction) * r0
            w0 = max(math.sqrt(max(r0**2 - dz**2, 0.0)), 0.05)
        c, _, rms, cov = behind_centroid(flat, w0, w_sigma, _lateral_sigma(P, d_az, sigma_r))
    else:
        c, _, rms, cov = fit_circle(
            flat, w0, w_sigma, max(sigma_r, 0.01), p.fit_iterations, p.covariance_scale_one_ring
        )
    b0, a0 = float(c[:2] @ u), float(c[:2] @ v)
    z_plane = b0 * se  # the circle's centre, on the plane
    centre_above = (1.0 - 2.0 * p.population_burial_fraction) * max(size.radius_m, 0.05)
    z_c = float(np.mean(P[:, 2] - above)) + centre_above
    delta = (z_c - z_plane) / ce
    xy = a0 * v + (b0 * ce - delta * se) * u
    # the step's spread: the radius's (through the centre's height) and the ground's
    s_radius = math.hypot(size.radius_sigma_m, p.radius_prior_m)
    s_delta = math.hypot((1.0 - 2.0 * p.population_burial_fraction) * s_radius, p.radius_prior_m)
    cov[:2, :2] += (s_delta * se) ** 2 * np.outer(u, u)
    cov[3, 3] = s_radius**2
    return np.array([xy[0], xy[1], z_c]), rms, cov


def _one_column(
    P: Array, size: SizePosterior, d_az: float, sigma_r: float, p: ExtractParams
) -> tuple[Array, float, Array]:
    """The centre (3,), the section fit's residual rms and the (4, 4) covariance of a rock that
    one column hits on several rings (returns ``P``). The column's rays lie in one vertical
    plane through the sensor, which cuts the rock in a circle (radius sqrt(R^2 - d^2), d the
    centre's offset from the plane) centred at the foot of the centre on the plane: a circle
    fit in the plane's (along the ray, height) coordinates (``fit_circle``, its radius prior
    the chord's posterior) gives the centre's depth along the ray and its height. Across the
    ray the returns say nothing but that the centre lies within the column: a sphere fit there
    puts it sqrt(R^2 - w^2) to one side or the other, as the returns' noise falls, with a
    spread that its linearisation does not see. The centre stays on the plane with the
    column's uniform spread (``_lateral_sigma``)."""
    _, _, u, v = _line_of_sight(P)
    a = P[:, :2] @ v
    section = np.column_stack([P[:, :2] @ u, P[:, 2], np.zeros(len(P))])
    w0 = max(size.chord_m, 0.05)
    w_sigma = math.hypot(size.chord_sigma_m, p.radius_prior_m)
    c2, _, rms, cov3 = fit_circle(
        section, w0, w_sigma, max(sigma_r, 0.01), p.fit_iterations, p.covariance_scale_one_ring
    )
    b0, z0 = float(c2[0]), float(c2[1])
    xy = b0 * u + float(a.mean()) * v
    cov = np.zeros((4, 4))
    cov[:2, :2] = cov3[0, 0] * np.outer(u, u) + _lateral_sigma(P, d_az, sigma_r) ** 2 * np.outer(
        v, v
    )
    cov[2, 2] = cov3[1, 1]
    cov[3, 3] = math.hypot(size.radius_sigma_m, p.radius_prior_m) ** 2
    return np.array([xy[0], xy[1], z0]), rms, cov


def _shape_fit(
    P: Array, d_az: float, sigma_r: float, p: ExtractParams, one_ring: bool = False
) -> tuple[float, float]:
    """(radius, residual rms) [m] of a sphere fit whose radius prior is the returns' own
    extent (``_radius_prior``, 1 sigma ``shape_prior_rel`` of it plus ``radius_prior_m``): what
    the shape's tests judge. (A size posterior pins the radius to the returns' extent, and a
    flat patch of terrain would pass for a rock of that size.) Fewer returns than a sphere's
    unknowns: the extent's radius, rms 0."""
    r0 = max(_radius_prior(P, d_az), 0.05)
    if len(P) < (4 if one_ring else 3):
        return r0, 0.0
    _, R, rms, _ = fit_sphere(
        P, r0, p.shape_prior_rel * r0 + p.radius_prior_m, max(sigma_r, 0.01), p.fit_iterations
    )
    return R, rms


def _fit(P: Array, d_az: float, sigma_r: float, p: ExtractParams, rings: NDArray, above: Array):
    """(centre, radius, rms, (4, 4) covariance of (c, R)) of one cluster (returns ``P`` on
    ``rings``, ``above`` the local ground): a sphere fit on two rings or more, its centre less
    its bias (``debias_centre``; with fewer than three returns, ``behind_centroid``); on one
    ring's arc ``_one_ring`` and on one column's returns ``_one_column``, the radius the size
    posterior's. The priors' widths add the shape term ``ExtractParams.radius_prior_m``."""
    size = _size_of(P, d_az, p, rings, above)
    r0 = max(size.radius_m, 0.05)
    sigma_r0 = math.hypot(size.radius_sigma_m, p.radius_prior_m)
    if len(np.unique(rings)) < 2:
        c, rms, cov = _one_ring(P, above, size, d_az, sigma_r, p)
        return c, r0, rms, cov
    if len(P) < 3:  # a sphere's four unknowns: two returns and the prior leave it singular
        dz = None  # each return's height above the centre, (1 - 2 b) R above the ground
        if p.height_aware_depth:
            dz = above - (1.0 - 2.0 * p.population_burial_fraction) * r0
        return behind_centroid(P, r0, sigma_r0, _lateral_sigma(P, d_az, sigma_r), dz)
    if _columns_spanned(P, d_az)[0] == 1:
        c, rms, cov = _one_column(P, size, d_az, sigma_r, p)
        return c, r0, rms, cov
    c, R, rms, cov = fit_sphere(
        P, r0, sigma_r0, max(sigma_r, 0.01), p.fit_iterations, p.covariance_scale
    )
    if p.debias_draws > 0:
        c = debias_centre(
            P,
            c,
            R,
            sigma_r,
            lambda Q: fit_sphere_centres(Q, r0, sigma_r0, max(sigma_r, 0.01), p.fit_iterations),
            p.debias_draws,
            np.random.default_rng(p.debias_seed),
        )
    return c, R, rms, cov


def _lateral_sigma(P: Array, d_az: float, sigma_r: float) -> float:
    """1 sigma [m] across the ray of a centre placed behind returns ``P``: a column's uniform
    spread at their range and the range noise."""
    rho = float(np.hypot(*P[:, :2].mean(axis=0)))
    return math.hypot(rho * d_az / math.sqrt(12.0), max(sigma_r, 0.01))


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
    # the shape's tests (split, too wide, too rough, too low) on a fit whose radius the returns
    # are free to set (``_shape_fit``): a flat patch of terrain fits a wide sphere there
    R_s, rms = _shape_fit(P, d_az, sigma_r, p, len(np.unique(rings)) < 2)
    if len(P) >= p.split_min_points and depth < 3 and rms > max(3.0 * sigma_r, 0.03):
        side = _split(P)
        if min(side.sum(), (~side).sum()) >= p.min_points:
            parts = [(P[m], index[m], top[m], rings[m]) for m in (~side, side)]
            fits = [_shape_fit(q[0], d_az, sigma_r, p) for q in parts]
            var2 = sum(f[1] ** 2 * len(q[0]) for f, q in zip(fits, parts, strict=True))
            if var2 / len(P) < p.split_gain * rms**2:
                return [
                    d
                    for q, idx, h, rg in parts
                    for d in _detect_cluster(q, idx, h, rg, d_az, sigma_r, p, depth + 1)
                ]
    extent = 2.0 * _radius_prior(P, d_az)
    if R_s > p.max_radius_m or R_s > p.max_radius_over_extent * extent / 2.0 + 0.05:
        return []  # a flat patch of terrain: no sphere as small as the returns' spread
    if rms > p.max_rms_over_radius * R_s + 3.0 * sigma_r:
        return []  # nothing like a rock
    if top.max() < p.min_top_over_radius * R_s:
        return []  # a wide, low swell: a rock that size stands higher
    c, R, _, cov = _fit(P, d_az, sigma_r, p, rings, top)  # the rock: its centre and size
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
    c = _clusters(scan, model, p, T_level_lidar)
    if c is None:
        return []
    pts, ring, drop, ground, height, keep, ids = c
    order = np.argsort(ids, kind="stable")
    bounds = np.flatnonzero(np.diff(ids[order])) + 1
    d_az = 2.0 * np.pi / model.columns
    rho = np.hypot(pts[:, 0], pts[:, 1])
    floor = math.inf  # the low-clutter tests' floor on a cluster's top [m]
    if p.clutter_budget > 0.0:
        floor = max(
            clutter_floor(_tops(height, keep, ids), p.clutter_budget, p.clutter_fit_m),
            p.low_clutter_min_height_m,
        )
    smallest = (
        1 if math.isfinite(floor) else min(p.min_points, p.min_points_rings, p.min_points_tall)
    )
    out: list[Detection] = []
    for members in np.split(order, bounds):
        if len(members) < smallest:
            continue
        sel = keep[members]
        d, h = drop[sel], height[sel]
        n_core = int((~ground[sel]).sum())
        if _accepts(model, ring[sel], rho[sel], d, h, n_core, p):
            out += _detect_cluster(pts[sel], sel, h, ring[sel], d_az, model.sigma_r_m, p)
        elif h.max() >= floor and low_clutter_accepts(ring[sel], d, h, n_core, p):
            scale = p.low_clutter_covariance_scale
            out += [
                replace(det, cov_xy=scale * det.cov_xy)
                for det in _detect_cluster(pts[sel], sel, h, ring[sel], d_az, model.sigma_r_m, p)
            ]
    return out


class _Clusters(NamedTuple):
    """A scan's returns in the level frame (``pts``), their ring, range drop, ground mask and
    height above the ground, the returns clustered (``keep``) and each one's cluster id."""

    pts: Array
    ring: NDArray[np.intp]
    drop: Array
    ground: NDArray[np.bool_]
    height: Array
    keep: NDArray[np.intp]
    ids: NDArray[np.intp]


def _clusters(
    scan: Scan, model: LidarModel, p: ExtractParams, T_level_lidar: Array | None
) -> _Clusters | None:
    """Steps 1 and 2 of the module doc on ``scan``; None with fewer returns to cluster than
    the smallest cluster the tests take."""
    pts_s = scan.points.astype(np.float64)
    R = np.eye(3) if T_level_lidar is None else np.asarray(T_level_lidar)[:3, :3]
    pts = pts_s @ R.T
    ring = scan_rings(scan, model)
    col = scan_columns(scan, model, ring)
    drop = range_drop(pts_s, pts, ring, col, model, p)
    ground, height = segment_ground(pts, p.ground, exclude=drop >= p.drop_height_m)
    keep = np.flatnonzero(~ground | (height >= p.grow_height_m))
    if len(keep) < min(p.min_points, p.min_points_rings, p.min_points_tall):
        return None
    ids = cluster_range_image(pts_s[keep], ring[keep], col[keep], model, p)
    return _Clusters(pts, ring, drop, ground, height, keep, ids)


def _tops(height: Array, keep: NDArray[np.intp], ids: NDArray[np.intp]) -> Array:
    """Each cluster's top: its highest return's height above the ground [m]."""
    tops = np.full(int(ids.max()) + 1, -np.inf)
    np.maximum.at(tops, ids, height[keep])
    return tops


def cluster_tops(
    scan: Scan,
    model: LidarModel,
    params: ExtractParams | None = None,
    T_level_lidar: Array | None = None,
) -> Array:
    """The top of each of ``scan``'s clusters (``detect_rocks``' before its tests): its
    highest return's height above the ground [m], what ``clutter_floor`` reads."""
    c = _clusters(scan, model, params or ExtractParams(), T_level_lidar)
    return np.zeros(0) if c is None else _tops(c.height, c.keep, c.ids)


def _accepts(
    model: LidarModel,
    ring: NDArray,
    rho: Array,
    d: Array,
    h: Array,
    n_core: int,
    p: ExtractParams,
) -> bool:
    """Whether a cluster (its returns' ``ring``, horizontal range ``rho``, range drop ``d`` and
    height ``h`` above the ground, ``n_core`` of them non-ground) is a rock candidate by the
    tests of the module doc."""
    if len(d) < min(p.min_points, p.min_points_rings, p.min_points_tall):
        return False
    # the tests that need no beam table first (each rejects on its own)
    if h.max() < p.min_height_m or n_core < p.min_core:
        return False
    one_ring = len(np.unique(ring)) < 2
    if one_ring and (d >= p.drop_gate_m).sum() < p.min_core:
        return False  # one ring's arc with no range drop: a swell of the terrain it follows
    # too few rings for a rock there (the beam table) and a range drop a body explains
    sparse = np.median(expected_rings(model, ring, rho, p.tall_rock_m)) < 2.0
    body = (d >= p.min_height_m) & (d <= p.drop_over_height_max * h)
    tall = bool(sparse) and int(body.sum()) >= p.min_core
    need = p.min_points if one_ring else p.min_points_rings
    return len(d) >= (min(need, p.min_points_tall) if tall else need)


def low_clutter_accepts(ring: NDArray, d: Array, h: Array, n_core: int, p: ExtractParams) -> bool:
    """Whether a scan of low clutter (``ExtractParams.clutter_budget``) takes a cluster that
    ``_accepts`` rejects (its returns' ``ring``, range drop ``d`` and height ``h`` above the
    ground [m], ``n_core`` of them non-ground): one return whose drop shows a body as high as
    ``min_height_m`` (within ``drop_over_height_max`` times its height); a top from
    ``low_clutter_min_height_m`` with ``min_core`` returns in front by the drop; a single
    non-ground return with a drop; or fewer returns than ``min_points`` (one ring: with
    ``min_core`` drops, as there) or ``min_points_rings`` (several)."""
    n_drop = int((d >= p.drop_gate_m).sum())
    if len(d) == 1:
        return bool(
            h[0] >= p.min_height_m and p.min_height_m <= d[0] <= p.drop_over_height_max * h[0]
        )
    if h.max() < p.min_height_m:
        return bool(h.max() >= p.low_clutter_min_height_m and n_drop >= p.min_core)
    if n_core < p.min_core:
        return n_core >= 1 and n_drop >= 1
    return n_drop >= p.min_core or len(np.unique(ring)) >= 2


def truncated_exponential_scale(x: Array, width: float) -> float:
    """The maximum-likelihood scale lambda [m] of an exponential law truncated to [0, width)
    from its samples ``x`` (Deemer & Votaw 1955, "Estimation of parameters of truncated or
    censored exponential distributions", Ann. Math. Stat. 26(3)): the root of
    lambda - width / (exp(width / lambda) - 1) = mean(x), which rises from 0 to width / 2;
    inf where mean(x) >= width / 2 (no decay)."""
    from scipy.optimize import brentq

    m = float(np.mean(x))
    if m >= 0.5 * width:
        return math.inf
    lo = 1e-6 * width
    if m <= lo:
        return lo

    def g(lam: float) -> float:
        return lam - width / math.expm1(min(width / lam, 700.0)) - m

    return float(brentq(g, lo, 1e6 * width, xtol=1e-12 * width))


def clutter_tail(tops: Array, fit_m: tuple[float, float]) -> tuple[float, float] | None:
    """The exponential tail of a scan's clusters' tops ``tops`` [m] (one per cluster) inside
    the window ``fit_m`` = (lo, hi), where the terrain's bumps are almost all of them (a rock
    that small is rare beside them): (N_tot, lambda), lambda ``truncated_exponential_scale``
    and N_tot = N / (1 - exp(-(hi - lo) / lambda)) the clusters the tail holds from lo, for
    the N tops inside (both inf where the tops do not decay); None with fewer than three tops
    inside, too few to fit."""
    lo, hi = fit_m
    x = tops[(tops >= lo) & (tops < hi)] - lo
    if len(x) < 3:
        return None
    lam = truncated_exponential_scale(x, hi - lo)
    if not math.isfinite(lam):
        return math.inf, math.inf
    return len(x) / -math.expm1(-(hi - lo) / lam), lam


def clutter_floor(tops: Array, budget: float, fit_m: tuple[float, float]) -> float:
    """The height [m] above which a scan's clusters of tops ``tops`` [m] are expected to hold
    ``budget`` of the terrain's own: lo + lambda ln(N_tot / budget) for the tail
    ``clutter_tail`` fits in the window ``fit_m`` = (lo, hi); the cell-averaging CFAR
    threshold of radar detection (Finn & Johnson 1968, "Adaptive detection mode with threshold
    control as a function of spatially sampled clutter-level estimates", RCA Review 29) for an
    exponential clutter law. ``lo`` where the tail holds no more than ``budget`` (or fewer
    than three tops are inside: too few to fit, and no more than three to fear); inf where the
    tops do not decay."""
    tail = clutter_tail(tops, fit_m)
    if tail is None:
        return fit_m[0]
    n_tot, lam = tail
    if not math.isfinite(lam):
        return math.inf
    return fit_m[0] + lam * max(math.log(n_tot / budget), 0.0)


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
