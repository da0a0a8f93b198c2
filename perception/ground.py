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
def _box_sum(a, size):  # pragma: no cover - numba
    """Sum of each channel of ``a`` (C, H, W) over a size x size window, zero outside."""
    C, H, W = a.shape
    h = size // 2
    tmp = np.empty((C, H, W))
    out = np.empty((C, H, W))
    for c in range(C):
        for i in range(H):  # running sums along rows
            s = 0.0
            for j in range(min(h, W)):
                s += a[c, i, j]
            for j in range(W):
                if j + h < W:
                    s += a[c, i, j + h]
                if j - h - 1 >= 0:
                    s -= a[c, i, j - h - 1]
                tmp[c, i, j] = s
        acc = np.zeros(W)  # then along columns, a row vector at a time
        for i in range(min(h, H)):
            acc += tmp[c, i]
        for i in range(H):
            if i + h < H:
                acc += tmp[c, i + h]
            if i - h - 1 >= 0:
                acc -= tmp[c, i - h - 1]
            out[c, i] = acc
    return out


@nb.njit(cache=True)
def _planes(xm, ym, zm, w, size):  # pragma: no cover - numba
    """Per cell: the least-squares plane through the valid cells of a size x size window,
    as (z_mean, x_mean, y_mean, b, c, n, det) with z = z_mean + b (x - x_mean) + c (y - y_mean)
    (NaN where the window is empty or degenerate; det: of the centred xy moments)."""
    H, W = xm.shape
    st = np.empty((9, H, W))
    for i in range(H):
        for j in range(W):
            x, y, z, v = xm[i, j], ym[i, j], zm[i, j], w[i, j]
            st[0, i, j] = v
            st[1, i, j] = v * x
            st[2, i, j] = v * y
            st[3, i, j] = v * z
            st[4, i, j] = v * x * x
            st[5, i, j] = v * x * y
            st[6, i, j] = v * y * y
            st[7, i, j] = v * x * z
            st[8, i, j] = v * y * z
    S = _box_sum(st, size)
    out = np.full((7, H, W), np.nan)
    for i in range(H):
        for j in range(W):
            n = S[0, i, j]
            out[5, i, j] = n
            if n < 0.5:
                continue
            mx, my, mz = S[1, i, j] / n, S[2, i, j] / n, S[3, i, j] / n
            cxx = S[4, i, j] - S[1, i, j] * mx
            cxy = S[5, i, j] - S[1, i, j] * my
            cyy = S[6, i, j] - S[2, i, j] * my
            cxz = S[7, i, j] - S[1, i, j] * mz
            cyz = S[8, i, j] - S[2, i, j] * mz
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


def segment_ground(
    points: Array, params: GroundParams | None = None
) -> tuple[NDArray[np.bool_], Array]:
    """Ground mask (N,) and height above the local ground plane (N,) [m] for ``points`` (N, 3)
    in a level frame (z up, any origin near the sensor). Returns beyond ``max_range_m`` are
    classified by their cell like the others, clipped to the grid's edge."""
    p = params or GroundParams()
    pts = np.asarray(points, dtype=np.float64)
    half = int(np.ceil(p.max_range_m / p.cell_m))
    nc = 2 * half + 1
    ix = np.clip(np.floor(pts[:, 0] / p.cell_m + 0.5).astype(np.intp) + half, 0, nc - 1)
    iy = np.clip(np.floor(pts[:, 1] / p.cell_m + 0.5).astype(np.intp) + half, 0, nc - 1)
    k = iy * nc + ix
    z = pts[:, 2]
    zmin = np.full(nc * nc, np.inf)
    np.minimum.at(zmin, k, z)
    at_min = z == zmin[k]
    xm, ym = np.zeros(nc * nc), np.zeros(nc * nc)
    xm[k[at_min]], ym[k[at_min]] = pts[at_min, 0], pts[at_min, 1]
    valid = np.isfinite(zmin)
    zm = np.where(valid, zmin, 0.0)
    shape = (nc, nc)
    xm, ym, zm = xm.reshape(shape), ym.reshape(shape), zm.reshape(shape)
    w = valid.reshape(shape).astype(np.float64)
    occupied = w > 0
    wide = None
    for it in range(p.iterations + 1):
        small = _planes(xm, ym, zm, w, p.window)
        if wide is None or it == p.iterations:  # the wide planes: first and last pass
            wide = _planes(xm, ym, zm, w, p.fallback_window)
        plane = _choose(small, wide, xm, ym, zm, p.cell_m)
        if it < p.iterations:
            w = (occupied & ~(plane[5] > p.cell_outlier_m)).astype(np.float64)
    mz, mx, my, b, c = (a.ravel()[k] for a in plane[:5])
    height = z - (mz + b * (pts[:, 0] - mx) + c * (pts[:, 1] - my))
    # 5. The planes rest on each cell's lowest return (biased low by the noise); lift each
    # cell's plane by the mean height of its ground candidates where it has enough of them.
    cand = height < p.height_m
    cnt = np.bincount(k[cand], minlength=nc * nc)
    tot = np.bincount(k[cand], weights=height[cand], minlength=nc * nc)
    lift = np.where(cnt >= 3, tot / np.maximum(cnt, 1), 0.0)
    height = height - lift[k]
    return height < p.refined_height_m, height


def ground_mask(points: Array, params: GroundParams | None = None) -> NDArray[np.bool_]:
    """(N,) True for the ground returns of ``points`` (N, 3) in a level frame (z up, origin near
    the sensor): ``segment_ground``'s mask, as a plain callable for consumers that only need
    the mask (the no-ground LIDAR odometry is handed this one)."""
    return segment_ground(points, params)[0]
