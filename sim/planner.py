"""A safe path around the site's rocks to the target (paper Sec. III: the rocks' positions are
known in this phase).

Configuration-space planning: each rock's footprint circle is grown by the rover's half
diagonal (footprint: wheelbase + wheel diameter by track + wheel width) plus a clearance margin;
Dijkstra on an 8-connected grid (scipy.sparse.csgraph) finds the shortest free path, and string
pulling keeps only the corners that line of sight needs, giving the fixed-direction legs the
guidance follows (paper: "a sequence of steering techniques that allows the rover to follow a
fixed direction and to move with constant steering angle").

Two clearances (``Clearance``): the disc of the footprint's half diagonal is the rover at any
heading (a turn on the spot); driving along a leg, or on an arc at the steering limit, the
footprint sweeps only ``swept_half_width``, less than the half diagonal. The planner takes the
disc first; only where the disc closes the way (a dense rock field) does it plan with the
swept half width, the orientation-dependent band of a costmap's circumscribed versus inscribed
radius (Marder-Eppstein et al. 2010, "The Office Marathon", ICRA; GESTALT's disc c-space fails
at about 10 % cumulative fractional area of rocks: Otsu et al. 2020, "Fast approximate
clearance evaluation for rovers with articulated suspension systems", J. Field Robotics).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.errors import ConfigError
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

Array = NDArray[np.float64]


class Clearance(float):
    """[m] what the planner grows each rock by: the float is the disc radius (the footprint's
    half diagonal plus the margin: the rover at any heading), what every caller reads;
    ``lateral_m`` [m] the swept half width plus the same margin, the fallback where the disc
    finds no path (``plan_path``)."""

    lateral_m: float

    def __new__(cls, disc_m: float, lateral_m: float) -> Clearance:
        if not lateral_m <= disc_m:
            raise ValueError("Clearance: the lateral clearance exceeds the disc's")
        out = super().__new__(cls, disc_m)
        out.lateral_m = float(lateral_m)
        return out

    def __reduce__(self):  # pickles (process pools) keep the lateral clearance
        return (Clearance, (float(self), self.lateral_m))


def swept_half_width(half_extent: Array, x_front_m: float, steer_max_rad: float) -> float:
    """[m] the largest lateral reach of the footprint rectangle (``half_extent`` (2,) [m]: half
    length, half width) from the path of its centre, driving straight (the half width) or on
    the tightest arc of the guidance's steering pattern (front pair +delta, rear pair -delta:
    a turn about the middle axle of radius R = ``x_front_m`` / tan(``steer_max_rad``)): the
    outer front corner's radius less R, hypot(R + w, l) - R; the inner side stays within w.
    Zero steering: the half width."""
    hl, hw = float(half_extent[0]), float(half_extent[1])
    if steer_max_rad <= 0.0:
        return hw
    R = x_front_m / math.tan(steer_max_rad)
    return max(hw, math.hypot(R + hw, hl) - R)


def segment_clear(a: Array, b: Array, centres: Array, radii: Array) -> bool:
    """True when the segment a-b stays outside every circle (centres (K, 2), radii (K,))."""
    if len(radii) == 0:
        return True
    ab = b - a
    L2 = float(ab @ ab)
    t = np.clip(((centres - a) @ ab) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(radii))
    d = np.hypot(*(a + t[:, None] * ab - centres).T)
    return bool(np.all(d > radii))


def release_start(start: Array, centres: Array, grown: Array, resolution_m: float) -> Array:
    """(K,) the grown radii [m] with each circle that holds ``start`` shrunk to pass one grid
    cell (``resolution_m``) inside it: a rover already within a rock's margin (a corner cut
    by the guidance) can plan its way out, never closer to the rock than it stands."""
    if len(grown) == 0:
        return grown
    d = np.hypot(*(centres - start).T)
    return np.where(d <= grown, np.maximum(d - resolution_m, 0.0), grown)


def plan_path(
    start: Array,
    target: Array,
    centres: Array,
    radii: Array,
    inflate_m: float,
    resolution_m: float = 0.5,
    margin_m: float = 40.0,
    *,
    from_inside: bool = False,
) -> Array:
    """(M, 2) waypoints [m] from ``start`` to ``target`` avoiding rocks grown by ``inflate_m``.

    ``from_inside``: a start inside grown rocks shrinks them to it (``release_start``) instead
    of finding no path. A ``Clearance`` that finds no path grown by its disc radius plans
    again grown by its ``lateral_m`` (the module's docstring). Raises ConfigError when no
    rock-free path exists."""
    try:
        return _plan_path(start, target, centres, radii, float(inflate_m), resolution_m,
                          margin_m, from_inside)  # fmt: skip
    except ConfigError:
        lateral = getattr(inflate_m, "lateral_m", None)
        if lateral is None or lateral >= float(inflate_m):
            raise
    return _plan_path(start, target, centres, radii, lateral, resolution_m, margin_m, from_inside)


def _plan_path(start, target, centres, radii, inflate_m, resolution_m, margin_m, from_inside):
    start, target = np.asarray(start, float), np.asarray(target, float)
    grown = np.asarray(radii, float) + inflate_m
    centres = np.asarray(centres, float).reshape(-1, 2)
    if from_inside:
        grown = release_start(start, centres, grown, resolution_m)
    if segment_clear(start, target, centres, grown):
        return np.array([start, target])
    lo = np.minimum(start, target) - margin_m
    hi = np.maximum(start, target) + margin_m
    nx, ny = np.ceil((hi - lo) / resolution_m).astype(int) + 1
    xs, ys = lo[0] + resolution_m * np.arange(nx), lo[1] + resolution_m * np.arange(ny)
    G = _grid_graph(_free_cells(xs, ys, centres, grown), resolution_m)

    def node(p: Array) -> int:
        i = int(np.clip(round((p[0] - lo[0]) / resolution_m), 0, nx - 1))
        j = int(np.clip(round((p[1] - lo[1]) / resolution_m), 0, ny - 1))
        return j * nx + i

    s, g = node(start), node(target)
    dist, pred = dijkstra(G, directed=False, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        raise ConfigError("planner: no rock-free path from the start to the target")
    chain = [g]
    while chain[-1] != s:
        chain.append(int(pred[chain[-1]]))
    chain = chain[::-1]
    pts = np.column_stack([xs[np.array(chain) % nx], ys[np.array(chain) // nx]])
    pts[0], pts[-1] = start, target
    return _pull_string(pts, centres, grown)


def _free_cells(xs: Array, ys: Array, centres: Array, grown: Array) -> Array:
    """(ny, nx) bool: the grid's nodes outside every grown rock (circle ``grown`` [m])."""
    free = np.ones((len(ys), len(xs)), bool)
    for c, r in zip(centres, grown, strict=True):
        i0, i1 = np.searchsorted(xs, [c[0] - r, c[0] + r])
        j0, j1 = np.searchsorted(ys, [c[1] - r, c[1] + r])
        if i1 <= i0 or j1 <= j0:
            continue
        X, Y = np.meshgrid(xs[i0:i1], ys[j0:j1])
        free[j0:j1, i0:i1] &= np.hypot(X - c[0], Y - c[1]) > r
    return free


def _grid_graph(free: Array, resolution_m: float) -> Any:
    """The 8-connected graph (CSR, node j nx + i) of the free nodes, edges weighed by length."""
    ny, nx = free.shape
    idx = np.arange(nx * ny).reshape(ny, nx)
    rows, cols, w = [], [], []
    for dj, di in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = idx[max(0, -dj) : ny - max(0, dj), max(0, -di) : nx - max(0, di)]
        b = idx[max(0, dj) : ny - max(0, -dj) or None, max(0, di) : nx - max(0, -di) or None]
        ok = free.ravel()[a.ravel()] & free.ravel()[b.ravel()]
        rows.append(a.ravel()[ok])
        cols.append(b.ravel()[ok])
        w.append(np.full(int(ok.sum()), resolution_m * math.hypot(di, dj)))
    return coo_matrix(
        (np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(nx * ny, nx * ny)
    ).tocsr()


def _pull_string(pts: Array, centres: Array, grown: Array) -> Array:
    """String pulling: from each kept corner, jump to the farthest point still in sight."""
    out = [pts[0]]
    k = 0
    while k < len(pts) - 1:
        far = k + 1
        for m in range(len(pts) - 1, k, -1):
            if segment_clear(pts[k], pts[m], centres, grown):
                far = m
                break
        out.append(pts[far])
        k = far
    return np.array(out)


def route_stops(mission) -> list[Array]:
    """The points a route passes through after ``mission.start_m``, in order: the via points
    and the target, ``mission.laps`` times."""
    stops = [np.array(p, dtype=np.float64) for p in mission.via_m] + [
        np.array(mission.target_m, dtype=np.float64)
    ]
    return stops * mission.laps


def plan_through(
    start: Array,
    stops: list[Array],
    centres: Array,
    radii: Array,
    inflate: float,
    resolution: float,
    *,
    from_inside: bool = False,
) -> tuple[Array, list[int]]:
    """(M, 2) waypoints [m] from ``start`` through each of ``stops`` in turn, each stretch
    planned by ``plan_path`` and joined without repeating the joints, and the index in the
    waypoints of each stop; ``from_inside`` applies to the first stretch (``plan_path``).
    Raises ConfigError when a stretch has no rock-free path."""
    pts = [np.asarray(start, dtype=np.float64)] + [np.asarray(p, np.float64) for p in stops]
    out, joints, n = [pts[0][None]], [], 1
    for k, (a, b) in enumerate(zip(pts[:-1], pts[1:], strict=True)):
        inside = from_inside and k == 0
        leg = plan_path(a, b, centres, radii, inflate, resolution, from_inside=inside)
        out.append(leg[1:])
        n += len(leg) - 1
        joints.append(n - 1)
    return np.concatenate(out, axis=0), joints


def plan_route(mission, centres: Array, radii: Array, inflate: float, resolution: float) -> Array:
    """The waypoints of the whole route: start, then ``mission.via_m`` and the target,
    ``mission.laps`` times (a closed loop when the target is the start), each stretch planned
    by ``plan_path`` and joined without repeating the joints (``plan_through``)."""
    start = np.array(mission.start_m, dtype=np.float64)
    return plan_through(start, route_stops(mission), centres, radii, inflate, resolution)[0]


def path_length(waypoints: Array) -> float:
    """[m] length of the polyline through ``waypoints`` (M, 2)."""
    wp = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
    return float(np.sum(np.hypot(*np.diff(wp, axis=0).T))) if len(wp) > 1 else 0.0


def legs_clear(waypoints: Array, centres: Array, radii: Array) -> Array:
    """(M - 1,) bool: whether each leg of ``waypoints`` (M, 2) stays outside every circle
    (``segment_clear``; ``radii`` already grown)."""
    wp = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
    return np.array(
        [segment_clear(a, b, centres, radii) for a, b in zip(wp[:-1], wp[1:], strict=True)],
        dtype=bool,
    )


# --- planning on a cost grid (a perceived hazard map) ----------------------------------------


def pool_max(cost: Array, factor: int) -> Array:
    """(ceil(ny / f), ceil(nx / f)) the largest cost of each ``factor`` x ``factor`` block of
    ``cost`` (ny, nx): a coarser grid that is never cheaper or freer than the fine one."""
    if factor <= 1:
        return np.asarray(cost, dtype=np.float64)
    ny, nx = cost.shape
    py, px = -ny % factor, -nx % factor
    c = np.pad(cost, ((0, py), (0, px)), constant_values=-np.inf)
    return c.reshape(c.shape[0] // factor, factor, c.shape[1] // factor, factor).max(axis=(1, 3))


def hazard_distance(cost: Array, cell_m: float) -> Array:
    """(ny, nx) [m] distance from each cell's centre to the nearest impassable (inf) cell's
    centre (inf when there is none): the configuration space of a round rover is the cells
    farther than its radius."""
    from scipy.ndimage import distance_transform_edt

    bad = ~np.isfinite(cost)
    if not bad.any():
        return np.full(cost.shape, np.inf)
    return distance_transform_edt(~bad) * cell_m


def box_distance(
    cost: Array, cell_m: float, origin: Array, boxes: Array, near_m: float, within_m: float
) -> Array:
    """(ny, nx) [m] distance from each cell's centre to the nearest of ``boxes`` (K, 4) [m]
    (x0, y0, x1, y1; each inside one impassable (inf) cell of ``cost``, corner ``origin``,
    cells of ``cell_m``; a box of no size is a point), exact where it lies within
    ``within_m`` [m] of ``near_m`` [m] (where a threshold at ``near_m`` reads it), elsewhere
    the distance transform between cell centres (``hazard_distance``), off by at most the
    cell's half diagonal: an obstacle placed where its returns are inside the cell, not at
    the cell's centre."""
    from scipy.spatial import cKDTree

    d = hazard_distance(cost, cell_m)
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    if len(boxes) == 0:
        return d
    h = 0.5 * math.sqrt(2.0) * cell_m  # a box is within this of its cell's centre
    shell = np.abs(d - near_m) <= within_m + h
    if not shell.any():
        return d
    j, i = np.nonzero(shell)
    q = origin + cell_m * (np.column_stack([i, j]) + 0.5)
    mid, half = 0.5 * (boxes[:, :2] + boxes[:, 2:]), 0.5 * (boxes[:, 2:] - boxes[:, :2])
    reach = near_m + within_m + float(np.hypot(*half.T).max())
    pairs = cKDTree(q).sparse_distance_matrix(cKDTree(mid), reach, output_type="ndarray")
    exact = np.full(len(q), np.inf)
    if len(pairs):
        a, b = pairs["i"], pairs["j"]
        gap = np.maximum(np.abs(q[a] - mid[b]) - half[b], 0.0)
        np.minimum.at(exact, a, np.hypot(gap[:, 0], gap[:, 1]))
    d[j, i] = np.where(np.isfinite(exact), exact, np.maximum(d[j, i], reach))
    return d


def _cell(p: Array, origin: Array, cell_m: float, shape: tuple[int, int]) -> tuple[int, int]:
    i = int(np.clip(np.floor((p[0] - origin[0]) / cell_m), 0, shape[1] - 1))
    j = int(np.clip(np.floor((p[1] - origin[1]) / cell_m), 0, shape[0] - 1))
    return j, i


def segment_cells(a: Array, b: Array, origin: Array, cell_m: float, shape) -> tuple:
    """The (rows, cols) of the grid cells the segment a-b passes, sampled every quarter cell."""
    n = max(2, int(np.ceil(np.hypot(*(b - a)) / (0.25 * cell_m))) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    p = a + t * (b - a)
    i = np.clip(np.floor((p[:, 0] - origin[0]) / cell_m).astype(int), 0, shape[1] - 1)
    j = np.clip(np.floor((p[:, 1] - origin[1]) / cell_m).astype(int), 0, shape[0] - 1)
    return j, i


def legs_clear_grid(
    waypoints: Array, free: NDArray[np.bool_], origin: Array, cell_m: float
) -> Array:
    """(M - 1,) bool: whether each leg of ``waypoints`` (M, 2) [m] crosses only ``free``
    cells (a grid with corner ``origin`` and cells of ``cell_m``)."""
    wp = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
    out = []
    for a, b in zip(wp[:-1], wp[1:], strict=True):
        j, i = segment_cells(a, b, origin, cell_m, free.shape)
        out.append(bool(free[j, i].all()))
    return np.array(out, dtype=bool)


def grid_space(
    cost: Array,
    cell_m: float,
    inflate_m: float,
    start: Array,
    origin: Array,
    *,
    tight_release: bool = False,
    band_m: float | None = None,
    band_cost: float = 0.0,
    dist: Array | None = None,
) -> tuple[Array, NDArray[np.bool_]]:
    """The configuration space of a cost grid: the cost (ny, nx), inf on the cells within
    ``inflate_m`` [m] of an impassable one, and the mask of the others. A ``start`` [m]
    already inside that margin (a corner cut by the guidance) keeps its way out: within
    2 ``inflate_m`` of it the margin shrinks to one cell less than its own distance (the grid
    counterpart of ``release_start``), never closer to the hazard than it stands.
    ``tight_release``: only within the depth the start stands inside the margin plus two
    cells, the least that lets it out (in a dense field the wide release also shrinks the
    margins of the neighbouring rocks, and each cycle's plan creeps a cell closer to them).
    ``band_m`` [m] (> ``inflate_m``) with ``band_cost``: a free cell nearer an impassable one
    than ``band_m`` costs (1 + ``band_cost`` x ramp) times its own, the ramp falling linearly
    from 1 at ``inflate_m`` to 0 at ``band_m``: the band where the footprint touches at some
    headings and not at others, a costmap's inflation between its inscribed and
    circumscribed radii (Marder-Eppstein et al. 2010, "The Office Marathon", ICRA).
    ``dist`` (ny, nx) [m]: each cell's distance to the nearest hazard as the caller measured
    it (``box_distance``: from where the obstacles are inside their cells), in place of the
    distance transform between cell centres (``hazard_distance``)."""
    dist = hazard_distance(cost, cell_m) if dist is None else dist
    thr = np.full(cost.shape, float(inflate_m))
    j, i = _cell(start, origin, cell_m, cost.shape)
    if dist[j, i] <= inflate_m:
        ny, nx = cost.shape
        xs = origin[0] + cell_m * (np.arange(nx) + 0.5)
        ys = origin[1] + cell_m * (np.arange(ny) + 0.5)
        reach = 2.0 * inflate_m
        if tight_release:
            reach = float(inflate_m - dist[j, i]) + 2.0 * cell_m
        near = np.hypot(xs[None, :] - start[0], ys[:, None] - start[1]) <= reach
        thr[near] = max(float(dist[j, i]) - cell_m, 0.0)
    free = (dist > thr) & np.isfinite(cost)
    out = np.where(free, cost, np.inf)
    if band_m is not None and band_cost > 0.0 and band_m > inflate_m:
        ramp = np.clip((band_m - dist) / (band_m - float(inflate_m)), 0.0, 1.0)
        out = np.where(free, out * (1.0 + band_cost * ramp), np.inf)
    return out, free


def plan_on_grid(
    start: Array, target: Array, cost: Array, free: NDArray[np.bool_], origin: Array, cell_m: float
) -> Array:
    """(M, 2) waypoints [m] from ``start`` to ``target`` over a cost grid (cost per metre
    (ny, nx), ``free`` the cells the rover may enter: ``grid_space``), corner ``origin`` (2,)
    [m], cells of ``cell_m``: Dijkstra on the 8-connected free cells, each move weighed by its
    length times the mean cost of its two cells, then string pulling that keeps a shortcut
    only when it crosses free cells no costlier than the stretch it replaces (an unknown cell
    stays a cost). Raises ConfigError when no free path exists."""
    start, target = np.asarray(start, float), np.asarray(target, float)
    ny, nx = cost.shape
    idx = np.arange(nx * ny).reshape(ny, nx)
    c = np.where(free, cost, np.inf).ravel()
    rows, cols, w = [], [], []
    for dj, di in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = idx[max(0, -dj) : ny - max(0, dj), max(0, -di) : nx - max(0, di)].ravel()
        b = idx[max(0, dj) : ny - max(0, -dj) or None, max(0, di) : nx - max(0, -di) or None]
        b = b.ravel()
        ok = np.isfinite(c[a]) & np.isfinite(c[b])
        rows.append(a[ok])
        cols.append(b[ok])
        w.append(cell_m * math.hypot(di, dj) * 0.5 * (c[a[ok]] + c[b[ok]]))
    G = coo_matrix(
        (np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(nx * ny, nx * ny)
    ).tocsr()
    js, is_ = _cell(start, origin, cell_m, cost.shape)
    jg, ig = _cell(target, origin, cell_m, cost.shape)
    s, g = int(idx[js, is_]), int(idx[jg, ig])
    if not (np.isfinite(c[s]) and np.isfinite(c[g])):
        raise ConfigError("planner: the start or the target is on a hazard of the map")
    dist, pred = dijkstra(G, directed=False, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        raise ConfigError("planner: no hazard-free path from the start to the target")
    chain = [g]
    while chain[-1] != s:
        chain.append(int(pred[chain[-1]]))
    chain = np.array(chain[::-1])
    pts = np.column_stack(
        [origin[0] + cell_m * (chain % nx + 0.5), origin[1] + cell_m * (chain // nx + 0.5)]
    )
    pts[0], pts[-1] = start, target
    return _pull_strings(pts, c[chain], c.reshape(ny, nx), origin, cell_m)


def _pull_strings(
    pts: Array, chain_cost: Array, cost: Array, origin: Array, cell_m: float
) -> Array:
    """From each kept corner, jump to the farthest chain point whose segment crosses only
    finite cells no costlier than the chain's costliest cell between them."""
    run_max = np.maximum.accumulate
    out, k = [pts[0]], 0
    while k < len(pts) - 1:
        far = k + 1
        worst = run_max(chain_cost[k:])  # the chain's costliest cell from k to each m
        for m in range(len(pts) - 1, k + 1, -1):
            j, i = segment_cells(pts[k], pts[m], origin, cell_m, cost.shape)
            seg = cost[j, i]
            if np.all(np.isfinite(seg)) and seg.max() <= worst[m - k]:
                far = m
                break
        out.append(pts[far])
        k = far
    return np.array(out)
