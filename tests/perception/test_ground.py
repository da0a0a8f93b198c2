"""Ground segmentation: the fused kernel against the plain reference it replaced, bit for bit.

``_reference`` is the straightforward version of perception/ground.py's method (numpy for the
grid and the classification, one box filter per moment channel over the whole grid), kept here
as the specification the fused kernel must reproduce exactly: same mask and same heights, to
the last bit, on rendered scans and on clouds built to hit the edge cases (ties for the lowest
return, empty rows, returns beyond the grid, rejected cells, every iteration count).
"""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest
from numpy.testing import assert_array_equal
from roverslam.datasets.geometry import se3_from_planar
from roverslam.perception.ground import GroundParams, ground_mask, segment_ground
from roverslam.perception.landmarks import level_from_pose
from roverslam.perception.lidar import PRESETS
from roverslam.perception.renderer import LidarRenderer
from roverslam.perception.scene import LidarScene
from roverslam.sim.terrain import build_site, terrain_height


@nb.njit(cache=True)
def _ref_box_sum(a, size):  # pragma: no cover - numba
    C, H, W = a.shape
    h = size // 2
    tmp = np.empty((C, H, W))
    out = np.empty((C, H, W))
    for c in range(C):
        for i in range(H):
            s = 0.0
            for j in range(min(h, W)):
                s += a[c, i, j]
            for j in range(W):
                if j + h < W:
                    s += a[c, i, j + h]
                if j - h - 1 >= 0:
                    s -= a[c, i, j - h - 1]
                tmp[c, i, j] = s
        acc = np.zeros(W)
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
def _ref_planes(xm, ym, zm, w, size):  # pragma: no cover - numba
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
    S = _ref_box_sum(st, size)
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


def _ref_choose(small, wide, xm, ym, zm, cell_m):
    ok = lambda P: (P[5] >= 3.5) & (P[6] > (0.5 * cell_m * cell_m * P[5]) ** 2)  # noqa: E731
    use_wide = ~ok(small)
    out = np.where(use_wide, wide[:5], small[:5])
    level = use_wide & ~ok(wide)
    out[3:5, level] = 0.0
    bad = ~np.isfinite(out[0])
    out[0, bad], out[1, bad], out[2, bad] = zm[bad], xm[bad], ym[bad]
    out[3:5, bad] = 0.0
    res = zm - (out[0] + out[3] * (xm - out[1]) + out[4] * (ym - out[2]))
    return np.concatenate([out, res[None]])


def _reference(points, p: GroundParams):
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
        small = _ref_planes(xm, ym, zm, w, p.window)
        if wide is None or it == p.iterations:
            wide = _ref_planes(xm, ym, zm, w, p.fallback_window)
        plane = _ref_choose(small, wide, xm, ym, zm, p.cell_m)
        if it < p.iterations:
            w = (occupied & ~(plane[5] > p.cell_outlier_m)).astype(np.float64)
    mz, mx, my, b, c = (a.ravel()[k] for a in plane[:5])
    height = z - (mz + b * (pts[:, 0] - mx) + c * (pts[:, 1] - my))
    cand = height < p.height_m
    cnt = np.bincount(k[cand], minlength=nc * nc)
    tot = np.bincount(k[cand], weights=height[cand], minlength=nc * nc)
    lift = np.where(cnt >= 3, tot / np.maximum(cnt, 1), 0.0)
    height = height - lift[k]
    return height < p.refined_height_m, height


def _assert_same_bits(points, params: GroundParams) -> None:
    mask, height = segment_ground(points, params)
    want_mask, want_height = _reference(points, params)
    assert_array_equal(mask, want_mask)
    assert_array_equal(height.view(np.uint64), want_height.view(np.uint64))


@pytest.fixture
def rendered(small_scenario) -> np.ndarray:
    """A scan of the small site (rough ground, 20 rocks), levelled: (N, 3) [m]."""
    site = build_site(small_scenario)
    z = float(terrain_height(site.heightfield, 12.0, 9.0)) + 1.8
    T = se3_from_planar(12.0, 9.0, 0.6, z)
    renderer = LidarRenderer(LidarScene.from_site(site), PRESETS["paper"])
    scan = renderer.render(T, rng=np.random.default_rng(2))
    return scan.points.astype(np.float64) @ level_from_pose(T)[:3, :3].T


def test_rendered_scan_gives_the_reference_mask_and_heights(rendered) -> None:
    for iterations in (0, 1, 2):
        p = GroundParams(iterations=iterations)
        _assert_same_bits(rendered, p)
    mask = segment_ground(rendered)[0]
    assert 0.3 < mask.mean() < 1.0  # mostly ground, some rock
    assert_array_equal(ground_mask(rendered), mask)


def test_edge_cases_give_the_reference_bits() -> None:
    rng = np.random.default_rng(7)
    xy = rng.uniform(-30.0, 30.0, (4000, 2))
    z = 0.05 * xy[:, 0] + rng.normal(0.0, 0.02, len(xy))
    pts = np.column_stack([xy, z])
    rocks = np.column_stack([rng.uniform(3.0, 6.0, (300, 2)), rng.uniform(0.2, 0.8, 300)])
    far = np.array([[120.0, 0.0, 1.0], [-200.0, 40.0, -2.0], [0.0, -95.0, 0.3]])  # off the grid
    ties = np.array([[10.2, 10.1, -0.5], [10.4, 9.8, -0.5], [10.0, 10.3, -0.5]])  # one cell
    cloud = np.concatenate([pts, rocks, far, ties])
    for p in (GroundParams(), GroundParams(iterations=3), GroundParams(cell_m=0.5, window=3)):
        _assert_same_bits(cloud, p)
    _assert_same_bits(cloud[:2], GroundParams())  # almost empty: fallback planes everywhere
