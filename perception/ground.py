"""Ground segmentation that holds on slopes and rough relief: local planes on a grid pyramid.

The method is a multi-resolution version of the lowest-point local-plane filters used for
airborne and mobile LIDAR ground extraction (Zhang et al. 2003, "A progressive morphological
filter for removing nonground measurements from airborne LIDAR data", IEEE TGRS 41(4);
Himmelsbach et al. 2010, "Fast segmentation of 3D point clouds for ground vehicles", IEEE IV;
the coarse-to-fine surface of Pfeifer et al. 2001, "Derivation of digital terrain models in
the SCOP++ environment", OEEPE workshop):

1. In the level frame (z up), each ``cell_m`` cell that holds returns keeps its lowest one.
   Only those cells are stored (a compact list indexed from a dense id grid), so the cost
   follows the returns, not the grid's area.
2. Cells are grouped into a pyramid: level l has cells of ``cell_m * 2**l``; the moments of a
   coarse cell (count, sums of x, y, z, x^2, x y, y^2, x z, y z of its lowest returns) are the
   sums of its fine cells'.
3. Every fine cell gets the least-squares plane z = a + b x + c y of the lowest returns in the
   ``window`` x ``window`` cells around it at the finest level where that window is well posed
   (>= 4 cells whose xy spread is two-dimensional: det of the centred moments >
   (``min_spread`` cell^2 n)^2), else a level plane at the coarsest window's mean. Near the
   sensor, where the returns are dense, the planes are 2.5 m wide and follow rough relief;
   far out, where the rings are metres apart, they widen to what the returns support.
4. Cells whose lowest return lies more than ``cell_outlier_m`` above their plane (the tops of
   rocks, whose cells hold no ground) are taken out of every moment and window sum they were
   in, and the planes are refitted (``iterations`` times).
5. A return is ground if it lies less than ``height_m`` above its cell's plane; each cell's
   plane is then lifted by the mean height of its ground returns (the lowest returns sit
   ~2 sigma_r low) and the returns classified again (``refined_height_m``).

Rocks smaller than a window cannot pull its plane up once their cells are rejected; slopes and
hills larger than it are followed. docs/design/perception.md gives the alternatives tried.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class GroundParams:
    cell_m: float = 0.5  # the finest cell
    window: int = 5  # cells, odd, at every level
    levels: int = 4  # cells of cell_m * 2**l, l < levels (0.5, 1, 2, 4 m)
    min_spread: float = 0.5  # a window is well posed when det > (min_spread cell^2 n)^2
    cell_outlier_m: float = 0.15  # a cell's lowest return this far above its plane: not ground
    height_m: float = 0.12  # returns below this height above the local plane are ground
    refined_height_m: float = 0.10  # the same after the per-cell lift (step 5)
    iterations: int = 1
    max_range_m: float = 85.0


@nb.njit(cache=True)
def _bin(pts, excl, cell_m, half):  # pragma: no cover - numba
    """Step 1: each point's compact cell, and per occupied cell its grid (ix, iy) (clipped to
    the (2 half + 1)^2 grid), its lowest return (x, y, z) that is not in ``excl`` and whether
    it has one (``usable``; a cell of excluded returns only keeps its lowest excluded return
    and stays out of every plane); non-finite xy go to cell (0, 0), a non-finite z is never
    the lowest."""
    nc = 2 * half + 1
    N = pts.shape[0]
    grid = np.full(nc * nc, -1, np.int32)
    cell = np.empty(N, np.int32)
    cix = np.empty(N, np.int32)
    ciy = np.empty(N, np.int32)
    low = np.empty((N, 3))
    low_x = np.empty((N, 3))
    m = 0
    for n in range(N):
        x, y, z = pts[n, 0], pts[n, 1], pts[n, 2]
        ix = iy = 0
        if math.isfinite(x) and math.isfinite(y):
            ix = min(max(int(math.floor(max(min(x / cell_m, 1e9), -1e9) + 0.5)) + half, 0), nc - 1)
            iy = min(max(int(math.floor(max(min(y / cell_m, 1e9), -1e9) + 0.5)) + half, 0), nc - 1)
        g = iy * nc + ix
        c = grid[g]
        if c < 0:
            c = m
            grid[g] = m
            cix[m], ciy[m] = ix, iy
            low[m, 0], low[m, 1], low[m, 2] = x, y, np.inf
            low_x[m, 0], low_x[m, 1], low_x[m, 2] = x, y, np.inf
            m += 1
        cell[n] = c
        if excl[n]:
            if z < low_x[c, 2]:
                low_x[c, 0], low_x[c, 1], low_x[c, 2] = x, y, z
        elif z < low[c, 2]:
            low[c, 0], low[c, 1], low[c, 2] = x, y, z
    usable = np.ones(m, np.bool_)
    for c in range(m):
        if low[c, 2] == np.inf and low_x[c, 2] < np.inf:
            usable[c] = False
            low[c, 0], low[c, 1], low[c, 2] = low_x[c, 0], low_x[c, 1], low_x[c, 2]
    return cell, cix[:m].copy(), ciy[:m].copy(), low[:m].copy(), usable


@nb.njit(cache=True)
def _pyramid(cix, ciy, nc, levels):  # pragma: no cover - numba
    """Step 2's index: per level l a dense grid of cell ids (at goff[l]), each fine cell's
    parent id per level (parents (levels, M)), and every pyramid cell's (ix, iy) at its level."""
    M = cix.shape[0]
    goff = np.zeros(levels + 1, np.intp)
    for lv in range(levels):
        ncl = ((nc - 1) >> lv) + 1
        goff[lv + 1] = goff[lv] + ncl * ncl
    grid = np.full(goff[levels], -1, np.int32)
    parents = np.empty((levels, M), np.int32)
    pxy = np.empty((levels * M, 2), np.int32)
    k = 0
    for lv in range(levels):
        ncl = ((nc - 1) >> lv) + 1
        for c in range(M):
            ix, iy = cix[c] >> lv, ciy[c] >> lv
            g = goff[lv] + iy * ncl + ix
            if grid[g] < 0:
                grid[g] = k
                pxy[k, 0], pxy[k, 1] = ix, iy
                k += 1
            parents[lv, c] = grid[g]
    return parents, grid, goff, pxy[:k].copy()


@nb.njit(cache=True)
def _moments(low, usable, parents, K):  # pragma: no cover - numba
    """(K, 9) moments of every pyramid cell: 1, x, y, z, x^2, xy, y^2, xz, yz summed over the
    lowest returns of its ``usable`` fine cells."""
    mom = np.zeros((K, 9))
    for c in range(low.shape[0]):
        if not usable[c]:
            continue
        x, y, z = low[c, 0], low[c, 1], low[c, 2]
        for lv in range(parents.shape[0]):
            q = parents[lv, c]
            mom[q, 0] += 1.0
            mom[q, 1] += x
            mom[q, 2] += y
            mom[q, 3] += z
            mom[q, 4] += x * x
            mom[q, 5] += x * y
            mom[q, 6] += y * y
            mom[q, 7] += x * z
            mom[q, 8] += y * z
    return mom


@nb.njit(cache=True)
def _add_window(S, q, lv, a, sign, grid, goff, pxy, nc, h, done):  # pragma: no cover - numba
    """S (9,) = the sum of the moments ``a`` (K, 9) over the window of cell q at level lv (or,
    with ``done``, add ``sign * a`` to the computed window sums ``S`` (K, 9) of every cell in
    the window of q: a cell whose lowest return is dropped leaves all windows that held it)."""
    ncl = ((nc - 1) >> lv) + 1
    qx, qy = pxy[q, 0], pxy[q, 1]
    for iy in range(max(qy - h, 0), min(qy + h + 1, ncl)):
        row = goff[lv] + iy * ncl
        for ix in range(max(qx - h, 0), min(qx + h + 1, ncl)):
            r = grid[row + ix]
            if r < 0:
                continue
            if done.shape[0] == 0:
                for k in range(9):
                    S[0, k] += a[r, k]
            elif done[r]:
                for k in range(9):
                    S[r, k] += sign * a[0, k]


@nb.njit(cache=True)
def _plane_of(S, min_det):  # pragma: no cover - numba
    """(ok, z_mean, x_mean, y_mean, b, c) of window sums S (9,): z = z_mean + b (x - x_mean)
    + c (y - y_mean); ok when >= 4 cells with det of the centred xy moments > (min_det n)^2."""
    n = S[0]
    if n < 3.5:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0
    mx, my, mz = S[1] / n, S[2] / n, S[3] / n
    cxx = S[4] - S[1] * mx
    cxy = S[5] - S[1] * my
    cyy = S[6] - S[2] * my
    cxz = S[7] - S[1] * mz
    cyz = S[8] - S[2] * mz
    det = cxx * cyy - cxy * cxy
    if not det > (min_det * n) ** 2:
        return False, mz, mx, my, 0.0, 0.0
    return True, mz, mx, my, (cxz * cyy - cyz * cxy) / det, (cyz * cxx - cxz * cxy) / det


@nb.njit(cache=True)
def _fit(
    low, parents, mom, win, done, grid, goff, pxy, nc, h, cell_m, spread, out
):  # pragma: no cover - numba
    """Step 3 into ``out`` (M, 6): per fine cell z_mean, x_mean, y_mean, b, c and the residual
    of its lowest return. Window sums are computed once, when first needed (``done``)."""
    none = np.zeros(0, np.bool_)
    for c in range(low.shape[0]):
        found = False
        q = 0
        for lv in range(parents.shape[0]):
            q = parents[lv, c]
            if not done[q]:
                done[q] = True
                win[q] = 0.0
                _add_window(win[q : q + 1], q, lv, mom, 1.0, grid, goff, pxy, nc, h, none)
            cl = cell_m * (1 << lv)
            ok, mz, mx, my, b, cc = _plane_of(win[q], spread * cl * cl)
            if ok:
                out[c, 0], out[c, 1], out[c, 2], out[c, 3], out[c, 4] = mz, mx, my, b, cc
                found = True
                break
        if not found:  # a level plane at the coarsest window's mean (or the cell's own)
            mz = win[q, 3] / win[q, 0] if win[q, 0] > 0.5 else low[c, 2]
            out[c, 0], out[c, 1], out[c, 2], out[c, 3], out[c, 4] = mz, low[c, 0], low[c, 1], 0, 0
        out[c, 5] = low[c, 2] - (
            out[c, 0] + out[c, 3] * (low[c, 0] - out[c, 1]) + out[c, 4] * (low[c, 1] - out[c, 2])
        )


@nb.njit(cache=True)
def _drop(c, low, parents, mom, win, done, grid, goff, pxy, nc, h):  # pragma: no cover - numba
    """Step 4 for fine cell c: its lowest return out of every moment and computed window."""
    x, y, z = low[c, 0], low[c, 1], low[c, 2]
    a = np.array([[1.0, x, y, z, x * x, x * y, y * y, x * z, y * z]])
    for lv in range(parents.shape[0]):
        q = parents[lv, c]
        mom[q] -= a[0]
        _add_window(win, q, lv, a, -1.0, grid, goff, pxy, nc, h, done)


@nb.njit(cache=True)
def _classify(pts, cell, plane, height_m, refined_m):  # pragma: no cover - numba
    """Step 5: (mask, height above the lifted plane) of every point."""
    N, M = pts.shape[0], plane.shape[0]
    height = np.empty(N)
    cnt = np.zeros(M, np.intp)
    tot = np.zeros(M)
    for n in range(N):
        c = cell[n]
        height[n] = pts[n, 2] - (
            plane[c, 0]
            + plane[c, 3] * (pts[n, 0] - plane[c, 1])
            + plane[c, 4] * (pts[n, 1] - plane[c, 2])
        )
        if height[n] < height_m:
            cnt[c] += 1
            tot[c] += height[n]
    mask = np.empty(N, np.bool_)
    for n in range(N):
        c = cell[n]
        if cnt[c] >= 3:
            height[n] = height[n] - tot[c] / cnt[c]
        mask[n] = height[n] < refined_m
    return mask, height


@nb.njit(cache=True)
def _segment(
    pts, excl, cell_m, half, window, levels, spread, cell_outlier_m, height_m, refined_m, iterations
):  # pragma: no cover - numba
    """Steps 1-5 of the module docstring on (N, 3) level-frame points: (mask, height)."""
    nc = 2 * half + 1
    cell, cix, ciy, low, usable = _bin(pts, excl, cell_m, half)
    M = low.shape[0]
    parents, grid, goff, pxy = _pyramid(cix, ciy, nc, levels)
    K, h = pxy.shape[0], window // 2
    mom = _moments(low, usable, parents, K)
    win = np.empty((K, 9))
    done = np.zeros(K, np.bool_)
    plane = np.empty((M, 6))
    _fit(low, parents, mom, win, done, grid, goff, pxy, nc, h, cell_m, spread, plane)
    kept = usable.copy()
    for _ in range(iterations):
        for c in range(M):
            if kept[c] and plane[c, 5] > cell_outlier_m:
                kept[c] = False
                _drop(c, low, parents, mom, win, done, grid, goff, pxy, nc, h)
        _fit(low, parents, mom, win, done, grid, goff, pxy, nc, h, cell_m, spread, plane)
    return _classify(pts, cell, plane, height_m, refined_m)


def segment_ground(
    points: Array, params: GroundParams | None = None, exclude: NDArray[np.bool_] | None = None
) -> tuple[NDArray[np.bool_], Array]:
    """Ground mask (N,) and height above the local ground plane (N,) [m] for ``points`` (N, 3)
    in a level frame (z up, any origin near the sensor). Returns beyond ``max_range_m`` are
    classified by their cell like the others, clipped to the grid's edge; a return with a
    non-finite coordinate is not ground (height NaN where z is not finite). Returns in
    ``exclude`` (N,) (known to stand in front of the ground, e.g. ``landmarks.range_drop``)
    are classified but fit no plane: a cell of them only takes its plane from its window."""
    p = params or GroundParams()
    if p.window < 1 or p.window % 2 == 0 or p.levels < 1 or p.cell_m <= 0.0:
        raise ValueError(f"GroundParams: window odd >= 1, levels >= 1, cell_m > 0 ({p})")
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    # the grid spans the returns, up to max_range_m: a sparse short-range scan costs its own
    # extent's id grid, not 85 m of it
    reach = float(np.abs(pts[:, :2]).max(initial=0.0))
    if not math.isfinite(reach):
        xy = np.abs(pts[:, :2])
        reach = float(xy[np.isfinite(xy)].max(initial=0.0))
    half = int(np.ceil(min(p.max_range_m, reach) / p.cell_m))
    excl = np.zeros(len(pts), np.bool_) if exclude is None else np.asarray(exclude, np.bool_)
    if excl.shape != (len(pts),):
        raise ValueError(f"segment_ground: exclude of shape {excl.shape} for {len(pts)} points")
    return _segment(
        pts,
        np.ascontiguousarray(excl),
        float(p.cell_m),
        half,
        int(p.window),
        int(p.levels),
        float(p.min_spread),
        float(p.cell_outlier_m),
        float(p.height_m),
        float(p.refined_height_m),
        int(p.iterations),
    )


def ground_mask(points: Array, params: GroundParams | None = None) -> NDArray[np.bool_]:
    """(N,) True for the ground returns of ``points`` (N, 3) in a level frame (z up, origin near
    the sensor): ``segment_ground``'s mask, as a plain callable for consumers that only need
    the mask (the no-ground LIDAR odometry is handed this one)."""
    return segment_ground(points, params)[0]
