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

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import uniform_filter

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class GroundParams:
    cell_m: float = 1.0
    window: int = 5  # cells, odd
    fallback_window: int = 13  # cells, odd, where the small window is ill-conditioned
    cell_outlier_m: float = 0.15  # a cell's lowest return this far above its plane: not ground
    height_m: float = 0.12  # returns below this height above the local plane are ground
    refined_height_m: float = 0.10  # the same after the per-cell lift (step 5)
    iterations: int = 2
    max_range_m: float = 85.0


def _planes(xm: Array, ym: Array, zm: Array, w: Array, size: int) -> tuple[Array, ...]:
    """Per cell: the least-squares plane through the valid cells of a size x size window,
    as (z_mean, x_mean, y_mean, b, c, n, det) with z = z_mean + b (x - x_mean) + c (y - y_mean).
    """
    xw, yw, zw = xm * w, ym * w, zm * w
    stack = np.stack([w, xw, yw, zw, xw * xm, xw * ym, yw * ym, xw * zm, yw * zm])
    S = uniform_filter(stack, size=(1, size, size), mode="constant") * float(size * size)
    n, sx, sy, sz, sxx, sxy, syy, sxz, syz = S
    with np.errstate(invalid="ignore", divide="ignore"):
        inv = 1.0 / n
        mx, my, mz = sx * inv, sy * inv, sz * inv
        cxx, cxy, cyy = sxx - sx * mx, sxy - sx * my, syy - sy * my
        cxz, cyz = sxz - sx * mz, syz - sy * mz
        det = cxx * cyy - cxy * cxy
        b = (cxz * cyy - cyz * cxy) / det
        c = (cyz * cxx - cxz * cxy) / det
    return mz, mx, my, b, c, n, det


def _well_posed(n: Array, det: Array, cell_m: float) -> NDArray[np.bool_]:
    """A plane needs >= 4 cells spread in two directions (det of the centred moments)."""
    return (n >= 3.5) & (det > (0.5 * cell_m**2 * n) ** 2)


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
    xm, ym, zm = (a.reshape(shape).astype(np.float32) for a in (xm, ym, zm))
    w = valid.reshape(shape).astype(np.float32)
    occupied = w > 0
    fallback = None
    for it in range(p.iterations + 1):
        small = _planes(xm, ym, zm, w, p.window)
        if fallback is None or it == p.iterations:  # the wide planes: first and last pass
            fallback = _planes(xm, ym, zm, w, p.fallback_window)
        mz, mx, my, b, c, n, det = small
        fz, fx, fy, fb, fc, fn, fdet = fallback
        good, fgood = _well_posed(n, det, p.cell_m), _well_posed(fn, fdet, p.cell_m)
        mz, mx, my, b, c = (
            np.where(good, v, f) for v, f in ((mz, fz), (mx, fx), (my, fy), (b, fb), (c, fc))
        )
        flat = ~good & ~fgood  # no plane at either scale: a level plane at the mean
        b, c = np.where(flat, 0.0, b), np.where(flat, 0.0, c)
        mz = np.where(np.isfinite(mz), mz, zm)
        if it == p.iterations:
            break
        with np.errstate(invalid="ignore"):
            res = zm - (mz + b * (xm - mx) + c * (ym - my))
        w = (occupied & ~(res > p.cell_outlier_m)).astype(np.float32)
    mz, mx, my, b, c = (np.nan_to_num(a.ravel()[k]) for a in (mz, mx, my, b, c))
    height = z - (mz + b * (pts[:, 0] - mx) + c * (pts[:, 1] - my))
    # 5. The planes rest on each cell's lowest return (biased low by the noise); lift each
    # cell's plane by the mean height of its ground candidates where it has enough of them.
    cand = height < p.height_m
    cnt = np.bincount(k[cand], minlength=nc * nc)
    tot = np.bincount(k[cand], weights=height[cand], minlength=nc * nc)
    lift = np.where(cnt >= 3, tot / np.maximum(cnt, 1), 0.0)
    height = height - lift[k]
    return height < p.refined_height_m, height
