"""A 2.5-D hazard map from LIDAR scans: a grid of cells rated by planar-patch fits (GESTALT).

GESTALT (Goldberg, Maimone & Matthies 2002, "Stereo vision and rover navigation software for
planetary exploration", IEEE Aerospace Conf.; the MER rovers' hazard avoidance) fits a plane
to the range points inside a rover-sized patch around each grid cell and rates the cell by
three figures: **step** (the largest height of a point off the plane: a rock or ledge the body
cannot clear), **slope** (the plane's tilt) and **roughness** (the residual of the fit). Here:

- Each scan's points are levelled with the IMU's roll and pitch (``level_from_attitude``: the
  rover's own attitude, never the true pose) and placed with the pose the rover believes
  (x, y, heading: its estimate), then lifted and tilted onto the map (``align_to_map``);
  points beyond ``HazardParams.max_range_m`` are left out (sparse rings, grazing returns).
- A scan replaces the cells it hits (their point moments, highest and lowest return): the
  newest view wins, so the map near the rover is the one its current pose estimate placed.
- Per cell, the moments of the points over the (2 w + 1)^2 cells of the patch give the least
  squares plane z = a X + b Y + c in one batched 3 x 3 solve (the patch sums are separable
  correlations of the cells' moments, ``patch_moments``); slope = atan(|(a, b)|), roughness =
  the residual rms, step = the largest distance of a cell's highest or lowest return from its
  own plane, over the patch.
- A cell is *known* once its patch holds ``min_patch_points`` returns; unknown cells are a
  cost (``unknown_cost``), not free space. Known cells whose step exceeds the rover's
  clearance, whose slope exceeds its climbing limit or whose roughness exceeds
  ``max_roughness_m`` are hazards, and so are the discs of the rocks the extractor found
  (``perception.landmarks``), placed with the same pose.
- With the rover's slip table (``HazardParams.slip_table``, datasets/slip_table.py: its steady
  slip against slope on the site's soil) the slope limit is the rover's own: the smallest
  uphill angle where it stalls or its expected slip reaches ``max_slip``
  (``climb_limit_rad``), and a free known cell costs 1 / (1 - s) per metre, s the expected
  slip driving straight up the patch's slope (``slip_cost``: the wheel travel per metre made
  good; the patch's slope is unsigned, so uphill is the conservative reading). Without a
  table: the fixed ``max_slope_deg`` and a cost of 1.

- For a dense rock field the planner may fall back to the swept half width of the rover
  (sim/planner.py ``Clearance``); the patch's step and roughness are then the wrong input: they
  rate the rover centred on a cell, a c-space of the 1.75 m patch, which the planner would grow
  again. ``obstacles`` is the obstacle map it grows instead: cells whose own highest return
  stands above the lowest mean height of the 3 x 3 cells around by more than the step
  (``cell_steps``), the extractor's rocks found within ``obstacle_rock_range_m`` where the
  scans did not see ground, and known cells past the slope limit whose patch a plane fits;
  with ``HazardGrid.keep_nearest`` the nearer view of a cell wins over the newer. Each
  obstacle cell is placed where its returns above the step are (``high_box``,
  ``obstacle_boxes``), finer than the cell.

Kernels (``cell_moments``, ``patch_moments``, ``rate_patches``, ``stamp_discs``,
``high_boxes``, ``points_to_map``) are pure functions of arrays; ``HazardGrid`` holds the
map's state.
Frames: the map frame is the world's x, y (east, north) [m] and z up; grid cell (j, i) has its
centre at ``origin + cell_m * (i + 1/2, j + 1/2)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.slip_table import SlipTable
from scipy.ndimage import correlate1d, maximum_filter, minimum_filter

from .landmarks import level_from_attitude

Array = NDArray[np.float64]
# the moments of a cell's points, x and y relative to the cell's centre
N, SX, SY, SZ, SXX, SXY, SYY, SXZ, SYZ, SZZ = range(10)
N_MOMENTS = 10


@dataclass(frozen=True, slots=True)
class HazardParams:
    """The map's cells and the rover's limits (GESTALT's step, slope and roughness)."""

    cell_m: float = 0.25  # [m] cell size
    patch_cells: int = 3  # w: the plane is fitted over (2 w + 1)^2 cells (1.75 m at 0.25 m)
    max_step_m: float = 0.1425  # [m] the body's clearance (default: the wheel radius)
    max_slope_deg: float = 20.0  # [deg] climbing limit (the seed paper: immobile past 21 deg
    # on drift soil, Sec. II-B)
    max_roughness_m: float = 0.06  # [m] residual rms of the patch plane (3 x sigma_r)
    min_patch_points: int = 8  # returns a patch needs before its cell counts as known
    max_range_m: float = 15.0  # [m] horizontal range of the returns mapped (a 0.2 deg tilt
    # error lifts the ground by 5 cm at 15 m)
    min_spread_m: float = 0.2  # [m] the patch's returns must spread this much (standard
    # deviation) across their narrowest direction: one ring's arc fits no plane
    unknown_cost: float = 1.25  # cost per metre of an unknown cell (a known free cell: 1)
    slip_table: SlipTable | None = None  # the rover's slip against slope on the site's soil:
    # with it the slope limit is ``climb_limit_rad`` and a free cell costs ``slip_cost``
    obstacle_rock_range_m: float = 10.0  # [m] the obstacle map (``HazardGrid.obstacles``)
    # takes the extractor's rocks found this near the rover only: farther, a rock holds a
    # column or two of returns (1.4 deg apart at 256 columns) and the extractor merges
    # neighbours into one wide disc
    max_slip: float = 0.6  # with a table: a slope whose expected uphill slip reaches this is a
    # hazard (roverslam's choice; the wheels turn 2.5 times per metre made good there, and
    # near the stall a small error in the slope moves the slip a lot)

    def slope_limit_rad(self) -> float:
        """[rad] the steepest slope a known cell may have: ``climb_limit_rad`` of the slip
        table, or ``max_slope_deg`` without one."""
        if self.slip_table is None:
            return math.radians(self.max_slope_deg)
        return climb_limit_rad(self.slip_table, self.max_slip)


def climb_limit_rad(table: SlipTable, max_slip: float) -> float:
    """[rad] the smallest uphill angle of ``table`` where the rover stalls (``immobile_rad``)
    or its expected slip reaches ``max_slip`` (linear between the table's angles); the
    table's steepest angle when neither happens on it (it knows nothing steeper)."""
    s, m = np.asarray(table.slope_rad), np.asarray(table.mean)
    up = np.flatnonzero((s >= 0.0) & (m >= max_slip))
    limit = float(table.immobile_rad)
    if len(up):
        k = int(up[0])
        at = float(s[k])
        if k > 0 and s[k - 1] >= 0.0 and m[k] > m[k - 1]:
            at = float(s[k - 1] + (max_slip - m[k - 1]) / (m[k] - m[k - 1]) * (s[k] - s[k - 1]))
        limit = min(limit, at)
    return limit if math.isfinite(limit) else float(s[-1])


def slip_cost(table: SlipTable, slope_rad: Array, max_slip: float) -> Array:
    """Cost per metre [-] of cells of slope ``slope_rad`` [rad] (unsigned): 1 / (1 - s), s the
    table's expected slip uphill at that angle, clipped to [0, ``max_slip``] (braking and the
    stall left out: past the limit a cell is a hazard, not a cost)."""
    s = np.clip(table.lookup(np.abs(np.asarray(slope_rad, dtype=np.float64)))[0], 0.0, max_slip)
    return 1.0 / (1.0 - s)


def points_to_map(
    points_lidar: Array,
    roll: float,
    pitch: float,
    T_base_lidar: Array,
    pose_xy_yaw: Array,
    z_base: float = 0.0,
) -> Array:
    """(N, 3) [m] LIDAR points (sensor frame) in the map frame: levelled with the IMU's
    ``roll`` and ``pitch`` [rad] (``level_from_attitude``; the mount's lever arm tilted with
    them), turned by the heading and moved to the base position ``pose_xy_yaw`` (x [m], y [m],
    yaw [rad]), the base at height ``z_base`` [m]."""
    R_lev = level_from_attitude(roll, pitch, T_base_lidar)[:3, :3]  # lidar -> level
    R_ll = level_from_attitude(roll, pitch, np.eye(4))[:3, :3]  # base -> level
    lever = R_ll @ np.asarray(T_base_lidar, dtype=np.float64)[:3, 3]
    c, s = math.cos(pose_xy_yaw[2]), math.sin(pose_xy_yaw[2])
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    t = np.array([pose_xy_yaw[0], pose_xy_yaw[1], z_base]) + Rz @ lever
    return np.asarray(points_lidar, dtype=np.float64) @ (Rz @ R_lev).T + t


def cell_moments(
    points: Array, origin: Array, cell_m: float, shape: tuple[int, int]
) -> tuple[NDArray[np.int64], Array, Array, Array]:
    """The cells ``points`` (N, 3) [m, map frame] fall in and their moments: (C,) flat cell
    indices into a grid of ``shape`` (ny, nx) with corner ``origin`` (2,) [m] and cells of
    ``cell_m`` [m], (C, 10) moments (count, sums of x, y, z and of their products; x and y
    relative to the cell's centre), (C,) highest and (C,) lowest z [m]. Points outside the
    grid are dropped."""
    ny, nx = shape
    ij = np.floor((points[:, :2] - origin) / cell_m).astype(np.int64)
    ok = (ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)
    ij, p = ij[ok], points[ok]
    flat = ij[:, 1] * nx + ij[:, 0]
    cells, inv = np.unique(flat, return_inverse=True)
    x = p[:, 0] - (origin[0] + cell_m * (ij[:, 0] + 0.5))
    y = p[:, 1] - (origin[1] + cell_m * (ij[:, 1] + 0.5))
    z = p[:, 2]
    terms = (np.ones_like(x), x, y, z, x * x, x * y, y * y, x * z, y * z, z * z)
    m = np.column_stack([np.bincount(inv, w, len(cells)) for w in terms])
    order = np.argsort(inv, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(inv[order]) != 0])
    zmax = np.maximum.reduceat(z[order], starts) if len(z) else np.zeros(0)
    zmin = np.minimum.reduceat(z[order], starts) if len(z) else np.zeros(0)
    return cells, m, zmax, zmin


def patch_moments(m: Array, w: int, cell_m: float) -> Array:
    """(ny, nx, 10) the moments of the points over each cell's patch of (2 w + 1)^2 cells,
    x and y relative to the patch's centre cell, from per-cell moments ``m`` (ny, nx, 10)
    relative to each cell's own centre. A neighbour at offset (o_x, o_y) shifts its points
    by o: sum x -> sum x + o_x n, sum x^2 -> sum x^2 + 2 o_x sum x + o_x^2 n, ...; every
    kernel is separable, so each sum is two 1-D correlations (zero outside the grid)."""
    o = cell_m * np.arange(-w, w + 1, dtype=np.float64)
    one = np.ones(2 * w + 1)

    def corr(a: Array, kx: Array, ky: Array) -> Array:
        return correlate1d(correlate1d(a, kx, axis=1, mode="constant"), ky, axis=0, mode="constant")

    n, sx, sy, sz = m[..., N], m[..., SX], m[..., SY], m[..., SZ]
    out = np.empty_like(m)
    out[..., N] = corr(n, one, one)
    out[..., SX] = corr(sx, one, one) + corr(n, o, one)
    out[..., SY] = corr(sy, one, one) + corr(n, one, o)
    out[..., SZ] = corr(sz, one, one)
    out[..., SXX] = corr(m[..., SXX], one, one) + 2 * corr(sx, o, one) + corr(n, o * o, one)
    out[..., SXY] = (
        corr(m[..., SXY], one, one) + corr(sy, o, one) + corr(sx, one, o) + corr(n, o, o)
    )
    out[..., SYY] = corr(m[..., SYY], one, one) + 2 * corr(sy, one, o) + corr(n, one, o * o)
    out[..., SXZ] = corr(m[..., SXZ], one, one) + corr(sz, o, one)
    out[..., SYZ] = corr(m[..., SYZ], one, one) + corr(sz, one, o)
    out[..., SZZ] = corr(m[..., SZZ], one, one)
    return out


def fit_planes(
    pm: Array, min_points: int, min_spread_m: float = 0.0
) -> tuple[Array, Array, NDArray[np.bool_]]:
    """Least-squares planes z = a X + b Y + c from patch moments ``pm`` (..., 10): (..., 3)
    (a, b, c) and (...,) residual rms [m], NaN where the patch has fewer than ``min_points``
    returns or its points do not span a plane (their (X, Y) standard deviation across the
    narrowest direction under ``min_spread_m`` [m]); and the (...,) mask of the fitted
    patches."""
    shape = pm.shape[:-1]
    flat = pm.reshape(-1, N_MOMENTS)
    A = np.empty((len(flat), 3, 3))
    A[:, 0] = flat[:, [SXX, SXY, SX]]
    A[:, 1] = flat[:, [SXY, SYY, SY]]
    A[:, 2] = flat[:, [SX, SY, N]]
    rhs = flat[:, [SXZ, SYZ, SZ]]
    n = flat[:, N]
    # the (X, Y) scatter's smaller eigenvalue: a line of points (one ring) fits no plane
    n1 = np.maximum(n, 1)
    cxx = (A[:, 0, 0] - A[:, 0, 2] ** 2 / n1) / n1
    cyy = (A[:, 1, 1] - A[:, 1, 2] ** 2 / n1) / n1
    cxy = (A[:, 0, 1] - A[:, 0, 2] * A[:, 1, 2] / n1) / n1
    lam = 0.5 * (cxx + cyy) - np.sqrt(0.25 * (cxx - cyy) ** 2 + cxy**2)
    ok = (n >= min_points) & (lam > max(min_spread_m**2, 1e-12))
    theta = np.full((len(flat), 3), np.nan)
    rms = np.full(len(flat), np.nan)
    if ok.any():
        th = np.linalg.solve(A[ok], rhs[ok][..., None])[..., 0]
        sse = flat[ok, SZZ] - np.einsum("ij,ij->i", th, rhs[ok])  # SSE = z'z - theta' A'z
        theta[ok], rms[ok] = th, np.sqrt(np.maximum(sse, 0.0) / n[ok])
    return theta.reshape(*shape, 3), rms.reshape(shape), ok.reshape(shape)


def rate_patches(
    m: Array, zmax: Array, zmin: Array, params: HazardParams
) -> tuple[Array, Array, Array, NDArray[np.bool_]]:
    """GESTALT's figures per cell of a window: (ny, nx) slope [rad], roughness [m] and step
    [m] (NaN where unknown), and the (ny, nx) known mask, from per-cell moments ``m`` (ny, nx,
    10) and the highest and lowest return ``zmax``, ``zmin`` (ny, nx) [m] (NaN: empty cell).

    Step: the larger of (1) the largest distance of a cell's highest or lowest return from the
    plane fitted at that cell, over the patch (the plane at a cell's centre is its fit's c),
    and (2) the highest return in the 3 x 3 cells around the cell above the lowest of their
    mean heights (a mean, not the lowest return: the range noise of one return would read as
    a step), less what the patch's slope accounts for over their diagonal. A small rock lifts
    the patch's plane towards its own top, which (1) alone misses; (2) sees it against the
    ground beside it."""
    w = params.patch_cells
    pm = patch_moments(m, w, params.cell_m)
    theta, rms, known = fit_planes(pm, params.min_patch_points, params.min_spread_m)
    slope = np.arctan(np.hypot(theta[..., 0], theta[..., 1]))
    up = np.where(known & np.isfinite(zmax), zmax - theta[..., 2], -np.inf)
    down = np.where(known & np.isfinite(zmin), theta[..., 2] - zmin, -np.inf)
    size = 2 * w + 1
    off_plane = np.maximum(
        maximum_filter(up, size, mode="constant", cval=-np.inf),
        maximum_filter(down, size, mode="constant", cval=-np.inf),
    )
    hi = maximum_filter(np.where(np.isfinite(zmax), zmax, -np.inf), 3, mode="constant",
                        cval=-np.inf)  # fmt: skip
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(m[..., N] > 0, m[..., SZ] / m[..., N], np.inf)
    lo = minimum_filter(mean, 3, mode="constant", cval=np.inf)
    with np.errstate(invalid="ignore"):
        local = hi - lo - np.tan(slope) * 3.0 * math.sqrt(2.0) * params.cell_m
    local = np.where(np.isfinite(local), local, -np.inf)
    step = np.where(known, np.maximum(np.maximum(off_plane, local), 0.0), np.nan)
    return slope, rms, step, known


def cell_steps(m: Array, zmax: Array, slope: Array, cell_m: float) -> Array:
    """(ny, nx) [m] each cell's own highest return above the lowest mean height of the 3 x 3
    cells around it (itself included), less what the patch's ``slope`` [rad] accounts for
    over 1.5 cell diagonals (a return at the cell's far corner from a neighbour's centre); NaN
    where the cell is empty. Unlike ``rate_patches``' step it does not spread over the patch:
    the cell is the obstacle, not the rover centred there. ``m`` (ny, nx, 10) per-cell
    moments, ``zmax`` (ny, nx) [m]."""
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(m[..., N] > 0, m[..., SZ] / m[..., N], np.inf)
    lo = minimum_filter(mean, 3, mode="constant", cval=np.inf)
    tilt = np.tan(np.nan_to_num(slope)) * 1.5 * math.sqrt(2.0) * cell_m
    with np.errstate(invalid="ignore"):
        out = zmax - lo - tilt
    return np.where(np.isfinite(out), np.maximum(out, 0.0), np.nan)


def high_boxes(xy: Array, flat: NDArray[np.int64]) -> tuple[NDArray[np.int64], Array]:
    """The cells of the returns ``xy`` (N, 2) [m] (flat cell indices ``flat`` (N,)) and, per
    cell, the box (x0, y0, x1, y1) [m] that holds its returns: (C,) cells, (C, 4) boxes. Fed
    the returns above the step (``HazardGrid.high_box``), it places an obstacle inside its
    cell where the rock is, not at the cell's centre."""
    cells, inv = np.unique(flat, return_inverse=True)
    order = np.argsort(inv, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(inv[order]) != 0])
    x, y = xy[order, 0], xy[order, 1]
    lo = (np.minimum.reduceat(x, starts), np.minimum.reduceat(y, starts))
    hi = (np.maximum.reduceat(x, starts), np.maximum.reduceat(y, starts))
    box = np.column_stack([*lo, *hi])
    return cells, box


def stamp_discs(
    shape: tuple[int, int], origin: Array, cell_m: float, centres: Array, radii: Array
) -> NDArray[np.bool_]:
    """(ny, nx) mask of the cells whose centre lies inside any disc (centres (K, 2) [m], radii
    (K,) [m]) on the grid of ``shape``, corner ``origin``, cells of ``cell_m``."""
    ny, nx = shape
    out = np.zeros(shape, dtype=bool)
    for c, r in zip(np.asarray(centres).reshape(-1, 2), np.asarray(radii).ravel(), strict=True):
        i0 = max(int(math.floor((c[0] - r - origin[0]) / cell_m)), 0)
        i1 = min(int(math.ceil((c[0] + r - origin[0]) / cell_m)) + 1, nx)
        j0 = max(int(math.floor((c[1] - r - origin[1]) / cell_m)), 0)
        j1 = min(int(math.ceil((c[1] + r - origin[1]) / cell_m)) + 1, ny)
        if i1 <= i0 or j1 <= j0:
            continue
        xs = origin[0] + cell_m * (np.arange(i0, i1) + 0.5)
        ys = origin[1] + cell_m * (np.arange(j0, j1) + 0.5)
        out[j0:j1, i0:i1] |= np.hypot(xs[None, :] - c[0], ys[:, None] - c[1]) <= r
    return out


def align_to_map(
    xy: Array, map_z: Array, scan_z: Array, weights: Array, min_cells: int = 20
) -> Array:
    """(3,) the correction (dz [m], a, b) that lifts and tilts a scan onto the map, z' = z +
    dz + a X + b Y for a point at (X, Y) [m] from the rover: the weighted least-squares plane
    through the (map - scan) mean heights of the cells both have (``xy`` (C, 2) [m] from the
    rover, heights (C,) [m], NaN where one is empty; ``weights`` (C,) the scan's returns per
    cell), refitted once without the cells off it by more than 3 median deviations (a rock
    seen from two sides). The IMU's tilt noise (0.2 deg) would otherwise lift a scan's far
    cells off the last scan's by centimetres and draw false steps where they meet. Zero with
    fewer than ``min_cells`` shared cells (the first scan, a new area)."""
    d = np.asarray(map_z) - np.asarray(scan_z)
    ok = np.isfinite(d)
    if ok.sum() < min_cells:
        return np.zeros(3)
    A = np.column_stack([np.ones(int(ok.sum())), xy[ok]])
    w = np.sqrt(np.asarray(weights, dtype=np.float64)[ok])
    theta = np.linalg.lstsq(A * w[:, None], d[ok] * w, rcond=None)[0]
    r = np.abs(d[ok] - A @ theta)
    keep = r <= 3.0 * max(float(np.median(r)) * 1.4826, 1e-3)
    if keep.sum() >= min_cells:
        theta = np.linalg.lstsq(A[keep] * w[keep, None], d[ok][keep] * w[keep], rcond=None)[0]
    return theta


class HazardGrid:
    """The map over the rectangle ``lo`` .. ``hi`` (2,) [m] (the mission's area), grown scan
    by scan (``add_scan``); read by ``cost`` (the planner's grid) and the rated arrays."""

    def __init__(self, lo: Array, hi: Array, params: HazardParams = HazardParams()) -> None:
        self.params = p = params
        self.origin = np.asarray(lo, dtype=np.float64)
        nx, ny = np.ceil((np.asarray(hi, float) - self.origin) / p.cell_m).astype(int)
        self.shape = (int(ny), int(nx))
        self.moments = np.zeros((*self.shape, N_MOMENTS))
        self.zmax = np.full(self.shape, np.nan)
        self.zmin = np.full(self.shape, np.nan)
        self.rock = np.zeros(self.shape, dtype=bool)
        self.rock_near = np.zeros(self.shape, dtype=bool)  # the rocks found within
        # ``obstacle_rock_range_m``: the obstacle map's (``obstacles``)
        self.keep_nearest = False  # True: the nearer view wins a cell, not the newer
        self.slope = np.full(self.shape, np.nan)  # [rad]
        self.roughness = np.full(self.shape, np.nan)  # [m]
        self.step = np.full(self.shape, np.nan)  # [m]
        self.cell_step = np.full(self.shape, np.nan)  # [m] ``cell_steps``
        self.high_box = np.full((*self.shape, 4), np.nan)  # [m] per cell, the box (x0, y0,
        # x1, y1, map frame) of its returns above the step (``high_boxes``; NaN: none)
        self.known = np.zeros(self.shape, dtype=bool)
        self.range_m = np.full(self.shape, np.inf)  # [m] from where each cell was last mapped
        self.scans = 0
        self.changed = (0, 0, 0, 0)  # (j0, j1, i0, i1): the cells the last scan re-rated

    def mean_z(self, flat: NDArray[np.int64]) -> Array:
        """(C,) [m] mean height of the map's cells ``flat`` (NaN: empty)."""
        m = self.moments.reshape(-1, N_MOMENTS)[flat]
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(m[:, N] > 0, m[:, SZ] / m[:, N], np.nan)

    def add_scan(
        self,
        points_lidar: Array,
        roll: float,
        pitch: float,
        T_base_lidar: Array,
        pose_xy_yaw: Array,
        rocks_xy: Array | None = None,
        rocks_r: Array | None = None,
    ) -> float:
        """Map one scan (``points_to_map``; only returns within ``max_range_m`` of the base)
        placed at ``pose_xy_yaw`` with its base at z = 0, then
        lifted and tilted onto the map (``align_to_map``); its cells replace the map's and the
        cells around them are rated again; the rocks (map-frame centres (K, 2) [m], radii
        (K,) [m]) join the hazards, those within ``obstacle_rock_range_m`` the obstacles.
        With ``keep_nearest`` a scan replaces only the cells it sees from no farther (cell
        centre to base) than the view that set them (``range_m``): a cell seen from 6 m keeps
        that view against a sparser one from 12 m, where the newest view made a rock's rim
        cells come and go with the rover's position and the routes around them with it.
        Returns the correction (dz [m], a, b) applied."""
        p = self.params
        pose = np.asarray(pose_xy_yaw, dtype=np.float64)
        pts = points_to_map(points_lidar, roll, pitch, T_base_lidar, pose, 0.0)
        pts = pts[np.hypot(pts[:, 0] - pose[0], pts[:, 1] - pose[1]) <= p.max_range_m]
        cells, m, _, _ = cell_moments(pts, self.origin, p.cell_m, self.shape)
        if len(cells) == 0:
            self.scans += 1
            return np.zeros(3)
        j, i = np.divmod(cells, self.shape[1])
        xy = self.origin + p.cell_m * (np.column_stack([i, j]) + 0.5) - pose[:2]
        fix = align_to_map(xy, self.mean_z(cells), m[:, SZ] / m[:, N], m[:, N])
        pts[:, 2] += fix[0] + (pts[:, :2] - pose[:2]) @ fix[1:]
        cells, m, zmax, zmin = cell_moments(pts, self.origin, p.cell_m, self.shape)
        j, i = np.divmod(cells, self.shape[1])
        rng = np.hypot(*(self.origin + p.cell_m * (np.column_stack([i, j]) + 0.5) - pose[:2]).T)
        new = rng <= self.range_m.reshape(-1)[cells] if self.keep_nearest else slice(None)
        self.moments.reshape(-1, N_MOMENTS)[cells[new]] = m[new]
        self.zmax.reshape(-1)[cells[new]] = zmax[new]
        self.zmin.reshape(-1)[cells[new]] = zmin[new]
        self.range_m.reshape(-1)[cells[new]] = rng[new]
        self._rate(cells)
        self._high_boxes(pts, cells[new])
        if rocks_xy is not None and len(rocks_xy):
            xy_r, r_r = np.asarray(rocks_xy, dtype=np.float64), np.asarray(rocks_r, np.float64)
            self.rock |= stamp_discs(self.shape, self.origin, p.cell_m, xy_r, r_r)
            near = np.hypot(*(xy_r - pose[:2]).T) <= p.obstacle_rock_range_m
            if near.any():
                self.rock_near |= stamp_discs(self.shape, self.origin, p.cell_m, xy_r[near],
                                              r_r[near])  # fmt: skip
            self._grow_changed(np.asarray(rocks_xy), np.asarray(rocks_r))
        self.scans += 1
        return fix

    def _high_boxes(self, pts: Array, cells: NDArray[np.int64]) -> None:
        """Set ``high_box`` of the (flat) ``cells`` the scan ``pts`` (N, 3) [m, map frame]
        replaced: ``high_boxes`` of its points in them against the map's ground as it now
        stands (the lowest mean of the 3 x 3 cells around, ``cell_steps``' reference)."""
        p, (ny, nx) = self.params, self.shape
        box = self.high_box.reshape(-1, 4)
        box[cells] = np.nan
        ij = np.floor((pts[:, :2] - self.origin) / p.cell_m).astype(np.int64)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)
        flat = np.where(ok, ij[:, 1] * nx + ij[:, 0], 0)
        j, i = np.divmod(cells, nx)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(self.moments[..., N] > 0, self.moments[..., SZ] / self.moments[..., N],
                            np.inf)  # fmt: skip
        lo = np.full(len(cells), np.inf)
        for dj in (-1, 0, 1):
            for di in (-1, 0, 1):
                jj, ii = j + dj, i + di
                inside = (jj >= 0) & (jj < ny) & (ii >= 0) & (ii < nx)
                lo[inside] = np.minimum(lo[inside], mean[jj[inside], ii[inside]])
        tilt = np.tan(np.nan_to_num(self.slope.reshape(-1)[cells])) * 1.5 * math.sqrt(2.0)
        ref = np.full(ny * nx, np.nan)  # [m] the height a return must pass, on the cells
        ref[cells] = lo + tilt * p.cell_m + p.max_step_m
        with np.errstate(invalid="ignore"):
            high = ok & (pts[:, 2] > ref[flat])
        if high.any():
            got, b = high_boxes(pts[high, :2], flat[high])
            box[got] = b

    def _grow_changed(self, centres: Array, radii: Array) -> None:
        """Widen ``changed`` to the rocks' discs."""
        ny, nx = self.shape
        c = self.params.cell_m
        lo = np.floor((centres - radii[:, None] - self.origin) / c).min(axis=0).astype(int)
        hi = np.ceil((centres + radii[:, None] - self.origin) / c).max(axis=0).astype(int) + 1
        j0, j1, i0, i1 = self.changed
        self.changed = (
            max(min(j0, lo[1]), 0), min(max(j1, hi[1]), ny),
            max(min(i0, lo[0]), 0), min(max(i1, hi[0]), nx),
        )  # fmt: skip

    def _rate(self, cells: NDArray[np.int64]) -> None:
        """Rate the cells within two patch widths of the changed ``cells`` again."""
        ny, nx = self.shape
        w = self.params.patch_cells
        j, i = np.divmod(cells, nx)
        j0, j1 = max(int(j.min()) - 2 * w, 0), min(int(j.max()) + 2 * w + 1, ny)
        i0, i1 = max(int(i.min()) - 2 * w, 0), min(int(i.max()) + 2 * w + 1, nx)
        win = (slice(j0, j1), slice(i0, i1))
        slope, rough, step, known = rate_patches(
            self.moments[win], self.zmax[win], self.zmin[win], self.params
        )
        # the window's border cells lack part of their patch: keep their earlier rating
        a0, a1 = (w if j0 > 0 else 0), (j1 - j0) - (w if j1 < ny else 0)
        b0, b1 = (w if i0 > 0 else 0), (i1 - i0) - (w if i1 < nx else 0)
        inner = (slice(j0 + a0, j0 + a1), slice(i0 + b0, i0 + b1))
        sub = (slice(a0, a1), slice(b0, b1))
        self.slope[inner], self.roughness[inner] = slope[sub], rough[sub]
        self.step[inner], self.known[inner] = step[sub], known[sub]
        own = cell_steps(self.moments[win], self.zmax[win], slope, self.params.cell_m)
        self.cell_step[inner] = own[sub]
        self.changed = (j0 + a0, j0 + a1, i0 + b0, i0 + b1)

    def hazard(self, win: tuple[slice, slice] = (slice(None), slice(None))) -> NDArray[np.bool_]:
        """(ny, nx) cells (of the window ``win``) the rover must not enter: the extractor's
        rocks, and known cells past the step, slope or roughness limit."""
        p = self.params
        with np.errstate(invalid="ignore"):
            bad = (
                (self.step[win] > p.max_step_m)
                | (self.slope[win] > p.slope_limit_rad())
                | (self.roughness[win] > p.max_roughness_m)
            )
        return self.rock[win] | (self.known[win] & bad)

    def obstacles(self, win: tuple[slice, slice] = (slice(None), slice(None))) -> NDArray[np.bool_]:
        """(ny, nx) cells (of the window ``win``) that are obstacles themselves, for a planner
        that grows them by the rover's own clearance: cells whose own step (``cell_steps``)
        exceeds ``max_step_m``; the extractor's rocks found within ``obstacle_rock_range_m``
        on the cells the scans did not see as ground (a disc cell with returns, none of them
        above the step, is ground the disc overshot: the disc stands for the rock's unseen
        side, the returns for what was seen); and known cells past the slope limit whose
        patch a plane fits (roughness within ``max_roughness_m``: a rock inside the patch
        tilts its plane, and is an obstacle through its own cells already)."""
        p = self.params
        with np.errstate(invalid="ignore"):
            step = self.cell_step[win]
            seen_ground = np.isfinite(step) & (step <= p.max_step_m)
            slope = (
                self.known[win]
                & (self.slope[win] > p.slope_limit_rad())
                & (self.roughness[win] <= p.max_roughness_m)
            )
            return (step > p.max_step_m) | (self.rock_near[win] & ~seen_ground) | slope

    def obstacle_boxes(self, obstacles: NDArray[np.bool_] | None = None) -> Array:
        """(K, 4) [m] the obstacles' extents, one box (x0, y0, x1, y1, map frame) per obstacle
        cell (``obstacles``, or the mask given): the box of its returns above the step
        (``high_box``) where it has one, else its centre (a box of no size, what a distance
        transform over the cells measures from)."""
        ob = self.obstacles() if obstacles is None else obstacles
        j, i = np.nonzero(ob)
        c = self.origin + self.params.cell_m * (np.column_stack([i, j]) + 0.5)
        box = self.high_box[j, i].copy()
        none = ~np.isfinite(box).all(axis=1)
        box[none] = np.column_stack([c[none], c[none]])
        return box

    def cost(
        self, win: tuple[slice, slice] = (slice(None), slice(None)), *, obstacles: bool = False
    ) -> Array:
        """(ny, nx) cost per metre (of the window ``win``): on known free cells 1, or with a
        slip table ``slip_cost`` of their slope; ``unknown_cost`` on unknown ones, inf on
        hazards (``hazard``), or with ``obstacles`` on the obstacle cells (``obstacles``)."""
        p = self.params
        free = 1.0
        if p.slip_table is not None:
            slope = np.where(self.known[win], self.slope[win], 0.0)
            free = slip_cost(p.slip_table, np.nan_to_num(slope), p.max_slip)
        c = np.where(self.known[win], free, p.unknown_cost)
        bad = self.obstacles(win) if obstacles else self.hazard(win)
        return np.where(bad, np.inf, c)
