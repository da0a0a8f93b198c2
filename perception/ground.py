"""Ground segmentation that holds on slopes and rolling terrain: local planes, not one plane.

The method is a grid version of the lowest-point local-plane filters used for airborne and
mobile LIDAR ground extraction (e.g. Zhang et al. 2003, "A progressive morphological filter
for removing nonground measurements from airborne LIDAR data", IEEE TGRS 41(4); Himmelsbach
et al. 2010, "Fast segmentation of 3D point clouds for ground vehicles", IEEE IV):

1. In the level frame (z up), each ``cell_m`` grid cell keeps its lowest return.
2. Every cell gets a plane z = a + b x + c y fitted by least squares to the lowest returns of
   the ``window`` x ``window`` cells around it (box sums, so all planes cost a few filters).
3. Cells whose lowest return lies more than ``cell_outlier_m`` above their plane (the tops of
   rocks, whose cells hold no ground) are dropped and the planes refitted, a few times.
4. A return is ground if it lies less than ``height_m`` above its cell's plane.
5. Each cell's plane is then lifted by the mean height of its ground returns (the lowest
   returns sit ~2 sigma_r low) and the returns classified again (``refined_height_m``).

Where a window holds too few cells for a plane (sparse far range), the wider fallback window's
plane is used. Rocks smaller than the window cannot pull the plane up once their cells are
rejected; slopes and hills larger than the window are followed.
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
    cell_m: float = 1.0
    window: int = 5  # cells, odd
    fallback_window: int = 13  # cells, odd, where the small window is ill-conditioned
    cell_outlier_m: float = 0.15  # a cell's lowest return this far above its plane: not ground
    height_m: float = 0.12  # returns below this height above the local plane are ground
    refined_height_m: float = 0.10  # the same after the per-cell lift (step 5)
    iterations: int = 1
    max_range_m: float = 85.0


@nb.njit(cache=True)
def _row_sums(xm, ym, zm, w, i, h, row):  # pragma: no cover - numba
    """Row ``i`` of the window sums along x: ``row`` (W, 9) gets, per cell, the running sum
    over the cells j - h .. j + h of the moments w, w x, w y, w z, w x^2, w x y, w y^2, w x z,
    w y z of their lowest returns (zero outside the grid). A running sum adds cell j + h and
    subtracts cell j - h - 1 as it moves; cells with w = 0 add exactly nothing, so the sums
    are zero before the row's first valid cell and constant after its last has left."""
    W = xm.shape[1]
    j0, j1 = W, -1
    for j in range(W):
        if w[i, j] != 0.0:
            j0, j1 = min(j0, j), j
    row[:] = 0.0
    if j1 < 0:
        return
    a = np.empty((W, 9))
    for j in range(max(0, j0 - h), min(W, j1 + h + 1)):
        x, y, z, v = xm[i, j], ym[i, j], zm[i, j], w[i, j]
        a[j, 0] = v
        a[j, 1] = v * x
        a[j, 2] = v * y
        a[j, 3] = v * z
        a[j, 4] = v * x * x
        a[j, 5] = v * x * y
        a[j, 6] = v * y * y
        a[j, 7] = v * x * z
        a[j, 8] = v * y * z
    s = np.zeros(9)
    js = max(0, j0 - h)
    if js == 0:
        for j in range(min(h, W)):
            for c in range(9):
                s[c] += a[j, c]
    je = min(W - 1, j1 + h + 1)  # the last cell whose sum changes
    for j in range(js, je + 1):
        if j + h < W and j + h <= j1:
            for c in range(9):
                s[c] += a[j + h, c]
        if j - h - 1 >= j0:
            for c in range(9):
                s[c] -= a[j - h - 1, c]
        for c in range(9):
            row[j, c] = s[c]
    for j in range(je + 1, W):
        for c in range(9):
            row[j, c] = s[c]


@nb.njit(cache=True)
def _planes(xm, ym, zm, w, size):  # pragma: no cover - numba
    """Per cell: the least-squares plane through the valid cells of a size x size window,
    as (z_mean, x_mean, y_mean, b, c, n, det) with z = z_mean + b (x - x_mean) + c (y - y_mean)
    (NaN where the window is empty or degenerate; det: of the centred xy moments).

    The window sums are box filters: running sums along each row (``_row_sums``), then down
    the columns, one row at a time, the rows kept in a ring of 2 h + 2."""
    H, W = xm.shape
    h = size // 2
    R = 2 * h + 2
    ring = np.empty((R, W, 9))
    acc = np.zeros((W, 9))
    for i in range(min(h, H)):
        _row_sums(xm, ym, zm, w, i, h, ring[i % R])
        acc += ring[i % R]
    out = np.full((7, H, W), np.nan)
    for i in range(H):
        if i + h < H:
            _row_sums(xm, ym, zm, w, i + h, h, ring[(i + h) % R])
            acc += ring[(i + h) % R]
        if i - h - 1 >= 0:
            acc -= ring[(i - h - 1) % R]
        for j in range(W):
            n = acc[j, 0]
            out[5, i, j] = n
            if n < 0.5:
                continue
            s1, s2 = acc[j, 1], acc[j, 2]
            mx, my, mz = s1 / n, s2 / n, acc[j, 3] / n
            cxx = acc[j, 4] - s1 * mx
            cxy = acc[j, 5] - s1 * my
            cyy = acc[j, 6] - s2 * my
            cxz = acc[j, 7] - s1 * mz
            cyz = acc[j, 8] - s2 * mz
            det = cxx * cyy - cxy * cxy
            out[0, i, j], out[1, i, j], out[2, i, j], out[6, i, j] = mz, mx, my, det
            if det != 0.0:
                out[3, i, j] = (cxz * cyy - cyz * cxy) / det
                out[4, i, j] = (cyz * cxx - cxz * cxy) / det
    return out


@nb.njit(cache=True)
def _choose(small, wide, xm, ym, zm, cell_m):  # pragma: no cover - numba
    """Per cell the small window's plane where it is well posed (>= 4 cells spread in two
    directions: det of the centred moments > (0.5 cell^2 n)^2), else the wide window's, else a
    level plane at the wide (or the cell's own) mean; and the residual of the cell's lowest
    return. Returns (6, H, W): z_mean, x_mean, y_mean, b, c, residual."""
    H, W = zm.shape
    out = np.empty((6, H, W))
    for i in range(H):
        for j in range(W):
            n, det = small[5, i, j], small[6, i, j]
            use_wide = not (n >= 3.5 and det > (0.5 * cell_m * cell_m * n) ** 2)
            for q in range(5):
                out[q, i, j] = wide[q, i, j] if use_wide else small[q, i, j]
            n, det = wide[5, i, j], wide[6, i, j]
            if use_wide and not (n >= 3.5 and det > (0.5 * cell_m * cell_m * n) ** 2):
                out[3, i, j] = 0.0
                out[4, i, j] = 0.0
            if not np.isfinite(out[0, i, j]):
                out[0, i, j], out[1, i, j], out[2, i, j] = zm[i, j], xm[i, j], ym[i, j]
                out[3, i, j] = 0.0
                out[4, i, j] = 0.0
            out[5, i, j] = zm[i, j] - (
                out[0, i, j]
                + out[3, i, j] * (xm[i, j] - out[1, i, j])
                + out[4, i, j] * (ym[i, j] - out[2, i, j])
            )
    return out


@nb.njit(cache=True)
def _lowest_returns(pts, cell_m, half):  # pragma: no cover - numba
    """Step 1: each point's cell k (clipped to the grid), and per cell the lowest return's
    height and its (x, y) (the last of equal lowest returns; inf and 0 where empty)."""
    nc = 2 * half + 1
    N = pts.shape[0]
    k = np.empty(N, np.intp)
    zmin = np.full(nc * nc, np.inf)
    for n in range(N):
        ix = min(max(np.intp(math.floor(pts[n, 0] / cell_m + 0.5)) + half, 0), nc - 1)
        iy = min(max(np.intp(math.floor(pts[n, 1] / cell_m + 0.5)) + half, 0), nc - 1)
        k[n] = iy * nc + ix
        cur, z = zmin[k[n]], pts[n, 2]
        if not (cur <= z or cur != cur):  # numpy's minimum: NaN propagates
            zmin[k[n]] = z
    xm, ym = np.zeros(nc * nc), np.zeros(nc * nc)
    for n in range(N):
        if pts[n, 2] == zmin[k[n]]:
            xm[k[n]], ym[k[n]] = pts[n, 0], pts[n, 1]
    return k, zmin, xm, ym


@nb.njit(cache=True)
def _segment(
    pts, cell_m, half, window, fallback, cell_outlier_m, height_m, refined_m, iterations
):  # pragma: no cover - numba
    """Steps 1-5 of the module docstring on (N, 3) level-frame points: (mask, height)."""
    nc = 2 * half + 1
    k, zmin, xm, ym = _lowest_returns(pts, cell_m, half)
    occupied = np.isfinite(zmin)
    zm = np.where(occupied, zmin, 0.0).reshape(nc, nc)
    xm, ym = xm.reshape(nc, nc), ym.reshape(nc, nc)
    occupied = occupied.reshape(nc, nc)
    w = occupied.astype(np.float64)
    wide = _planes(xm, ym, zm, w, fallback)
    plane = _choose(_planes(xm, ym, zm, w, window), wide, xm, ym, zm, cell_m)
    for it in range(1, iterations + 1):  # 3. drop the cells above their plane, refit
        for i in range(nc):
            for j in range(nc):
                w[i, j] = 1.0 if occupied[i, j] and not plane[5, i, j] > cell_outlier_m else 0.0
        if it == iterations:  # the wide planes: first and last pass
            wide = _planes(xm, ym, zm, w, fallback)
        plane = _choose(_planes(xm, ym, zm, w, window), wide, xm, ym, zm, cell_m)
    N = pts.shape[0]
    height = np.empty(N)
    cnt = np.zeros(nc * nc, np.intp)
    tot = np.zeros(nc * nc)
    P = plane.reshape(6, nc * nc)
    for n in range(N):  # 4. height above the cell's plane
        c = k[n]
        height[n] = pts[n, 2] - (
            P[0, c] + P[3, c] * (pts[n, 0] - P[1, c]) + P[4, c] * (pts[n, 1] - P[2, c])
        )
        if height[n] < height_m:
            cnt[c] += 1
            tot[c] += height[n]
    mask = np.empty(N, np.bool_)
    for n in range(N):  # 5. lift each plane by its ground candidates' mean height
        c = k[n]
        if cnt[c] >= 3:
            height[n] = height[n] - tot[c] / cnt[c]
        mask[n] = height[n] < refined_m
    return mask, height


def segment_ground(
    points: Array, params: GroundParams | None = None
) -> tuple[NDArray[np.bool_], Array]:
    """Ground mask (N,) and height above the local ground plane (N,) [m] for ``points`` (N, 3)
    in a level frame (z up, any origin near the sensor). Returns beyond ``max_range_m`` are
    classified by their cell like the others, clipped to the grid's edge."""
    p = params or GroundParams()
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    # the grid spans the returns, up to max_range_m: empty cells outside them add nothing to
    # the window sums, so a sparse short-range scan costs its own extent, not 85 m of grid
    reach = float(np.abs(pts[:, :2]).max()) if len(pts) else 0.0
    reach = reach if np.isfinite(reach) else p.max_range_m
    half = int(np.ceil(min(p.max_range_m, reach) / p.cell_m))
    return _segment(
        pts,
        float(p.cell_m),
        half,
        int(p.window),
        int(p.fallback_window),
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
