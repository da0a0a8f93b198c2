"""Ground segmentation: the sparse pyramid kernel against a plain dense reference, and the
method on exact geometry (planes, slopes, relief, rocks).

``_reference`` is the straightforward version of perception/ground.py's method (numpy, dense
grids per level, every window summed from scratch, the outlier cells' weights set to zero and
everything refitted), kept here as the specification the kernel must reproduce: the same mask
and the same heights to rounding, on rendered scans and on clouds built to hit the edge cases
(ties for the lowest return, returns beyond the grid, rejected cells, iteration counts).
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from roverslam.datasets.geometry import se3_from_planar
from roverslam.perception.ground import GroundParams, ground_mask, segment_ground
from roverslam.perception.landmarks import level_from_pose
from roverslam.perception.lidar import PRESETS
from roverslam.perception.renderer import LidarRenderer
from roverslam.perception.scene import LidarScene
from roverslam.sim.terrain import build_site, terrain_height

ATOL_M = 1e-9  # summation order differs between the kernel and the reference


def _box(a: np.ndarray, h: int) -> np.ndarray:
    """Sum of ``a`` (C, n, n) over the (2h+1)^2 window around each cell, zero outside."""
    C, n, _ = a.shape
    pad = np.zeros((C, n + 2 * h, n + 2 * h))
    pad[:, h : h + n, h : h + n] = a
    out = np.zeros_like(a)
    for dy in range(2 * h + 1):
        for dx in range(2 * h + 1):
            out += pad[:, dy : dy + n, dx : dx + n]
    return out


def _planes(low: np.ndarray, w: np.ndarray, ij: np.ndarray, nc: int, p: GroundParams):
    """Per occupied fine cell: (z_mean, x_mean, y_mean, b, c) at the finest well-posed level."""
    x, y, z = low.T
    mom = np.stack([w, w * x, w * y, w * z, w * x * x, w * x * y, w * y * y, w * x * z, w * y * z])
    M = len(low)
    out = np.full((M, 5), np.nan)
    found = np.zeros(M, bool)
    last = np.zeros((M, 9))
    for lv in range(p.levels):
        ncl = ((nc - 1) >> lv) + 1
        gi, gj = ij[:, 1] >> lv, ij[:, 0] >> lv
        grid = np.zeros((9, ncl, ncl))
        np.add.at(grid, (slice(None), gi, gj), mom)
        S = _box(grid, p.window // 2)[:, gi, gj].T  # (M, 9)
        n = S[:, 0]
        with np.errstate(invalid="ignore", divide="ignore"):
            mx, my, mz = S[:, 1] / n, S[:, 2] / n, S[:, 3] / n
            cxx, cxy = S[:, 4] - S[:, 1] * mx, S[:, 5] - S[:, 1] * my
            cyy, cxz = S[:, 6] - S[:, 2] * my, S[:, 7] - S[:, 1] * mz
            cyz = S[:, 8] - S[:, 2] * mz
            det = cxx * cyy - cxy * cxy
            cl = p.cell_m * 2**lv
            ok = (n >= 3.5) & (det > (p.min_spread * cl * cl * n) ** 2) & ~found
            b = (cxz * cyy - cyz * cxy) / det
            c = (cyz * cxx - cxz * cxy) / det
        out[ok] = np.column_stack([mz, mx, my, b, c])[ok]
        found |= ok
        last = S
    rest = ~found
    n = last[rest, 0]
    mz = np.where(n > 0.5, last[rest, 3] / np.maximum(n, 1e-300), low[rest, 2])
    out[rest] = np.column_stack([mz, low[rest, 0], low[rest, 1], 0 * mz, 0 * mz])
    return out


def _reference(points: np.ndarray, p: GroundParams):
    pts = np.asarray(points, dtype=np.float64)
    half = int(np.ceil(min(p.max_range_m, np.abs(pts[:, :2]).max()) / p.cell_m))
    nc = 2 * half + 1
    ix = np.clip(np.floor(pts[:, 0] / p.cell_m + 0.5).astype(np.intp) + half, 0, nc - 1)
    iy = np.clip(np.floor(pts[:, 1] / p.cell_m + 0.5).astype(np.intp) + half, 0, nc - 1)
    key, cell = np.unique(iy * nc + ix, return_inverse=True)
    order = np.lexsort((np.arange(len(pts)), pts[:, 2], cell))  # lowest z, first of ties
    first = order[np.r_[0, np.flatnonzero(np.diff(cell[order])) + 1]]
    low = pts[first]
    ij = np.column_stack([key % nc, key // nc])
    w = np.ones(len(low))
    plane = _planes(low, w, ij, nc, p)
    for _ in range(p.iterations):
        res = low[:, 2] - (plane[:, 0] + plane[:, 3] * (low[:, 0] - plane[:, 1]))
        res -= plane[:, 4] * (low[:, 1] - plane[:, 2])
        w = np.where(res > p.cell_outlier_m, 0.0, w)
        plane = _planes(low, w, ij, nc, p)
    mz, mx, my, b, c = plane[cell].T
    height = pts[:, 2] - (mz + b * (pts[:, 0] - mx) + c * (pts[:, 1] - my))
    cand = height < p.height_m
    cnt = np.bincount(cell[cand], minlength=len(low))
    tot = np.bincount(cell[cand], weights=height[cand], minlength=len(low))
    height = height - np.where(cnt >= 3, tot / np.maximum(cnt, 1), 0.0)[cell]
    return height < p.refined_height_m, height


def _assert_matches_reference(points, params: GroundParams) -> None:
    mask, height = segment_ground(points, params)
    want_mask, want_height = _reference(points, params)
    assert_allclose(height, want_height, rtol=0.0, atol=ATOL_M)
    edge = np.abs(want_height - params.refined_height_m) < 10 * ATOL_M
    assert_array_equal(mask[~edge], want_mask[~edge])


@pytest.fixture
def rendered(small_scenario) -> np.ndarray:
    """A scan of the small site (rough ground, 20 rocks), levelled: (N, 3) [m]."""
    site = build_site(small_scenario)
    z = float(terrain_height(site.heightfield, 12.0, 9.0)) + 1.8
    T = se3_from_planar(12.0, 9.0, 0.6, z)
    renderer = LidarRenderer(LidarScene.from_site(site), PRESETS["paper"])
    scan = renderer.render(T, rng=np.random.default_rng(2))
    return scan.points.astype(np.float64) @ level_from_pose(T)[:3, :3].T


def test_rendered_scan_matches_the_reference(rendered) -> None:
    for iterations in (0, 1, 2):
        _assert_matches_reference(rendered, GroundParams(iterations=iterations))
    _assert_matches_reference(rendered, GroundParams(cell_m=1.0, levels=2))
    mask = segment_ground(rendered)[0]
    assert 0.3 < mask.mean() < 1.0  # mostly ground, some rock
    assert_array_equal(ground_mask(rendered), mask)


def test_edge_cases_match_the_reference() -> None:
    rng = np.random.default_rng(7)
    xy = rng.uniform(-30.0, 30.0, (4000, 2))
    z = 0.05 * xy[:, 0] + rng.normal(0.0, 0.02, len(xy))
    pts = np.column_stack([xy, z])
    rocks = np.column_stack([rng.uniform(3.0, 6.0, (300, 2)), rng.uniform(0.2, 0.8, 300)])
    far = np.array([[120.0, 0.0, 1.0], [-200.0, 40.0, -2.0], [0.0, -95.0, 0.3]])  # off the grid
    ties = np.array([[10.2, 10.1, -0.5], [10.4, 9.8, -0.5], [10.0, 10.3, -0.5]])  # one cell
    cloud = np.concatenate([pts, rocks, far, ties])
    for p in (GroundParams(), GroundParams(iterations=3), GroundParams(window=3, levels=2)):
        _assert_matches_reference(cloud, p)
    _assert_matches_reference(cloud[:2], GroundParams())  # almost empty: level planes


def _ring_cloud(surface, rng: np.random.Generator, sigma_m: float = 0.02) -> np.ndarray:
    """A 64-ring, 1,024-column fan from 1.8 m above z = surface(x, y) at the origin, cast on
    the surface by damped fixed-point iteration of the range; rays that do not meet it within
    60 m (downhill beyond a slope steeper than the ray) are left out."""
    el = -np.arctan2(1.8, np.geomspace(2.5, 60.0, 64))
    az = np.linspace(-np.pi, np.pi, 1024, endpoint=False)
    E, A = np.meshgrid(el, az, indexing="ij")
    d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
    z0 = surface(np.zeros(1), np.zeros(1))[0] + 1.8
    t = 1.8 / -d[:, 2]
    for _ in range(60):
        p = d * t[:, None]
        gap = z0 + p[:, 2] - surface(p[:, 0], p[:, 1])
        t = np.clip(t + gap / -d[:, 2] * 0.5, 0.0, 1e3)
    p = d * t[:, None] + np.array([0.0, 0.0, z0])
    hit = (np.abs(p[:, 2] - surface(p[:, 0], p[:, 1])) < 1e-3) & (t < 60.0)
    return (p + rng.normal(0.0, sigma_m, p.shape) * d)[hit]


def test_a_tilted_plane_is_all_ground() -> None:
    # 20 deg slope rising along x: every return lies on the ground
    grade = np.tan(np.radians(20.0))
    pts = _ring_cloud(lambda x, y: grade * x, np.random.default_rng(1))
    assert ground_mask(pts).mean() > 0.999


def test_rolling_relief_is_ground_and_a_boulder_is_not() -> None:
    # relief of 0.4 m amplitude at a 12 m wavelength (a gradient of up to 12 deg), plus a 0.8 m
    # box-shaped rock at (8, 3): its top and flanks stand >= 0.2 m above the relief
    def relief(x, y):
        return 0.4 * np.sin(2 * np.pi * x / 12.0) * np.cos(2 * np.pi * y / 12.0)

    pts = _ring_cloud(relief, np.random.default_rng(2))
    truth_ground = np.ones(len(pts), bool)
    rock = (np.abs(pts[:, 0] - 8.0) < 0.8) & (np.abs(pts[:, 1] - 3.0) < 0.8)
    top = relief(pts[rock, 0], pts[rock, 1]) + 0.8
    pts[rock, 2] = np.maximum(pts[rock, 2], top)  # returns on the rock's top
    truth_ground[rock] = False
    mask = ground_mask(pts)
    assert mask[truth_ground].mean() > 0.99
    assert not mask[~truth_ground].any()


def test_bad_params_raise() -> None:
    with pytest.raises(ValueError, match="window"):
        segment_ground(np.zeros((3, 3)), GroundParams(window=4))


def test_non_finite_returns_are_not_ground() -> None:
    pts = _ring_cloud(lambda x, y: 0.0 * x, np.random.default_rng(3))
    pts[0] = np.nan
    pts[1, 2] = np.inf
    mask, _ = segment_ground(pts)
    assert not mask[0] and not mask[1]
    assert mask[2:].mean() > 0.999
