"""The hazard map (perception/hazard_map.py) on exact geometry: planes of known tilt, a step of
known height, points placed by a known pose."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from roverslam.perception.hazard_map import (
    N_MOMENTS,
    HazardGrid,
    HazardParams,
    align_to_map,
    cell_moments,
    fit_planes,
    patch_moments,
    points_to_map,
    stamp_discs,
)

MOUNT = np.eye(4)
MOUNT[2, 3] = 1.8  # the paper's mast: the LIDAR 1.8 m above the base


def _grid_points(lo, hi, step, z_of_xy, rng=None, sigma=0.0):
    x, y = np.meshgrid(np.arange(lo, hi, step), np.arange(lo, hi, step))
    x, y = x.ravel(), y.ravel()
    z = z_of_xy(x, y)
    if rng is not None:
        z = z + rng.normal(0.0, sigma, len(z))
    return np.column_stack([x, y, z])


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5])
def test_points_to_map_places_a_level_scan_with_the_pose(yaw: float) -> None:
    # a return 3 m ahead of a level LIDAR, on the ground (1.8 m below it)
    p = np.array([[3.0, 0.0, -1.8]])
    out = points_to_map(p, 0.0, 0.0, MOUNT, np.array([10.0, -4.0, yaw]), z_base=0.5)
    assert_allclose(out[0], [10.0 + 3 * math.cos(yaw), -4.0 + 3 * math.sin(yaw), 0.5], atol=1e-12)


def test_points_to_map_levels_a_pitched_scan() -> None:
    # the rover pitched nose-up by 10 deg on a 10 deg ramp: a ground point seen in the tilted
    # sensor frame comes back on the ramp z = tan(10 deg) x once levelled by the IMU pitch
    th = math.radians(10.0)
    R_wb = np.array([[math.cos(th), 0, -math.sin(th)], [0, 1, 0], [math.sin(th), 0, math.cos(th)]])
    R_wb = R_wb.T  # pitch up: x axis tilted up (ZYX pitch is about +y, nose down positive)
    pitch = math.asin(-R_wb[2, 0])
    world = np.array([[5.0, 1.0, 5.0 * math.tan(th)]])
    lidar_w = R_wb @ MOUNT[:3, 3]
    p_lidar = (world - lidar_w) @ R_wb  # R_wb^T (p - t), sensor axes = base axes
    out = points_to_map(p_lidar, 0.0, pitch, MOUNT, np.zeros(3))
    assert_allclose(out, world, atol=1e-12)


def test_patch_moments_match_the_points_of_the_patch() -> None:
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(0, 4, 500), rng.uniform(0, 3, 500), rng.normal(0, 1, 500)])
    cell, shape, origin = 0.25, (12, 16), np.zeros(2)
    cells, m, _, _ = cell_moments(pts, origin, cell, shape)
    grid = np.zeros((*shape, N_MOMENTS))
    grid.reshape(-1, N_MOMENTS)[cells] = m
    w = 2
    pm = patch_moments(grid, w, cell)
    for j, i in [(5, 7), (0, 0), (11, 15), (3, 12)]:
        cx, cy = cell * (i + 0.5), cell * (j + 0.5)
        ci, cj = np.floor(pts[:, 0] / cell), np.floor(pts[:, 1] / cell)
        sel = (np.abs(ci - i) <= w) & (np.abs(cj - j) <= w)
        x, y, z = pts[sel, 0] - cx, pts[sel, 1] - cy, pts[sel, 2]
        want = [len(x), x.sum(), y.sum(), z.sum(), (x * x).sum(), (x * y).sum(), (y * y).sum()]
        want += [(x * z).sum(), (y * z).sum(), (z * z).sum()]
        assert_allclose(pm[j, i], want, atol=1e-9)


@pytest.mark.parametrize("slope_deg", [0.0, 8.0, 25.0])
def test_a_tilted_plane_gives_its_slope_and_no_roughness(slope_deg: float) -> None:
    t = math.tan(math.radians(slope_deg))
    pts = _grid_points(0.0, 5.0, 0.05, lambda x, y: 0.3 + t * (0.6 * x + 0.8 * y))
    cell, shape = 0.25, (20, 20)
    cells, m, _, _ = cell_moments(pts, np.zeros(2), cell, shape)
    grid = np.zeros((*shape, N_MOMENTS))
    grid.reshape(-1, N_MOMENTS)[cells] = m
    theta, rms, ok = fit_planes(patch_moments(grid, 3, cell), 8)
    assert ok.all()
    assert_allclose(np.degrees(np.arctan(np.hypot(theta[..., 0], theta[..., 1]))), slope_deg,
                    atol=1e-6)  # fmt: skip
    assert_allclose(rms, 0.0, atol=1e-6)


def _flat_scan_grid(z_fn, params=None, rng=None, sigma=0.0) -> HazardGrid:
    """A map of 20 m x 20 m with one 'scan': points given in a level sensor 1.8 m above a
    base at (10, 10), heading 0 (so the map frame is the points' frame shifted)."""
    g = HazardGrid(np.zeros(2), np.array([20.0, 20.0]), params or HazardParams())
    pts = _grid_points(1.0, 19.0, 0.05, z_fn, rng, sigma)
    g.add_scan(pts - [10.0, 10.0, 1.8], 0.0, 0.0, MOUNT, np.array([10.0, 10.0, 0.0]))
    return g


def test_a_step_taller_than_the_clearance_is_a_hazard_and_flat_ground_is_not() -> None:
    # a 0.3 m high box (x in [12, 13], y in [9, 11]) on flat ground with 1 cm noise
    def z(x, y):
        return np.where((x >= 12) & (x < 13) & (y >= 9) & (y < 11), 0.3, 0.0)

    g = _flat_scan_grid(z, rng=np.random.default_rng(0), sigma=0.01)
    hz, cell = g.hazard(), g.params.cell_m

    def at(x, y):
        return hz[int(y / cell), int(x / cell)]

    assert at(12.5, 10.0) and at(11.9, 10.0)  # on the box and just beside it
    assert not at(5.0, 5.0) and not at(16.0, 15.0)  # flat ground, away from it
    assert np.nanmax(g.step[:20, :20]) < 0.06  # a corner of flat noisy ground: no step
    # ... and a 0.1 m step, under the 0.1425 m clearance, is none
    g2 = _flat_scan_grid(lambda x, y: np.where(x >= 12, 0.1, 0.0))
    assert not g2.hazard()[g2.known].any()


def test_slope_beyond_the_climbing_limit_is_a_hazard() -> None:
    p = HazardParams(max_slope_deg=20.0)
    steep = _flat_scan_grid(lambda x, y: math.tan(math.radians(24.0)) * x, p)
    gentle = _flat_scan_grid(lambda x, y: math.tan(math.radians(15.0)) * x, p)
    inner = (slice(20, 60), slice(20, 60))
    assert steep.hazard()[inner].all()
    assert not gentle.hazard()[inner].any()


def test_unknown_cells_are_a_cost_and_rocks_are_impassable() -> None:
    p = HazardParams(unknown_cost=1.5)
    g = HazardGrid(np.zeros(2), np.array([20.0, 20.0]), p)
    pts = _grid_points(8.0, 12.0, 0.05, lambda x, y: 0.0 * x)  # a 4 m square seen
    rock = np.array([[10.0, 10.0]])
    g.add_scan(pts - [10, 10, 1.8], 0.0, 0.0, MOUNT, np.array([10.0, 10.0, 0.0]), rock, [0.5])
    c = g.cost()
    assert c[4, 4] == 1.5  # never seen: unknown
    assert c[int(9 / 0.25), int(9 / 0.25)] == 1.0  # seen and flat
    assert np.isinf(c[int(10 / 0.25), int(10 / 0.25)])  # the extractor's rock


def test_stamp_discs_marks_cells_inside_the_disc() -> None:
    m = stamp_discs((8, 8), np.zeros(2), 1.0, np.array([[4.0, 4.0]]), np.array([1.0]))
    # centres at (3.5, 3.5), (4.5, 3.5), (3.5, 4.5), (4.5, 4.5) lie within 0.71 m
    assert m.sum() == 4 and m[3:5, 3:5].all()


def test_align_to_map_finds_the_lift_and_tilt_and_ignores_a_rock() -> None:
    rng = np.random.default_rng(2)
    xy = rng.uniform(-10, 10, (200, 2))
    scan = rng.normal(0, 0.1, 200)
    want = np.array([0.3, 0.004, -0.002])  # 0.3 m up, tilted by ~0.2 deg
    map_z = scan + want[0] + xy @ want[1:]
    map_z[:10] += 0.5  # a rock the map saw from the other side
    map_z[10:20] = np.nan  # cells the map lacks
    assert_allclose(align_to_map(xy, map_z, scan, np.ones(200)), want, atol=1e-9)
    assert_allclose(align_to_map(xy[:5], map_z[:5], scan[:5], np.ones(5)), 0.0)  # too few


def test_a_second_scan_is_lifted_and_tilted_onto_the_map() -> None:
    # flat ground seen from a level sensor, then again from a sensor believed 0.4 m lower and
    # with a 0.3 deg pitch error: the second scan lands on the first, no false step between
    g = HazardGrid(np.zeros(2), np.array([30.0, 30.0]))
    pts = _grid_points(1.0, 29.0, 0.1, lambda x, y: 0.0 * x)
    g.add_scan(pts - [15, 15, 1.8], 0.0, 0.0, MOUNT, np.array([15.0, 15.0, 0.0]))
    far = pts - [15, 15, 2.2]
    fix = g.add_scan(far, 0.0, math.radians(0.3), MOUNT, np.array([13.0, 15.0, 0.0]))
    assert fix[0] == pytest.approx(0.4, abs=0.05)  # the lift; the tilt error taken as a, b
    assert math.degrees(math.hypot(fix[1], fix[2])) == pytest.approx(0.3, abs=0.05)
    assert not g.hazard()[g.known].any()


def _box_scan(grid: HazardGrid, base_xy, box: bool) -> None:
    """A level scan from ``base_xy`` of flat ground over [4, 16) x [4, 16) with (``box``) a
    0.3 m box at x in [12, 12.5), y in [9.5, 10.5)."""
    pts = _grid_points(4.0, 16.0, 0.05, lambda x, y: np.zeros_like(x))
    if box:
        x, y = pts[:, 0], pts[:, 1]
        pts[(x >= 12) & (x < 12.5) & (y >= 9.5) & (y < 10.5), 2] = 0.3
    grid.add_scan(pts - [base_xy[0], base_xy[1], 1.8], 0.0, 0.0, MOUNT,
                  np.array([base_xy[0], base_xy[1], 0.0]))  # fmt: skip


@pytest.mark.parametrize("keep_nearest", [False, True])
def test_the_nearer_view_of_a_cell_wins_over_the_newer_with_keep_nearest(keep_nearest) -> None:
    g = HazardGrid(np.zeros(2), np.array([20.0, 20.0]), HazardParams(max_range_m=30.0))
    g.keep_nearest = keep_nearest
    _box_scan(g, (10.0, 10.0), box=True)  # the box seen from 2 m
    cell = (int(10.0 / 0.25), int(12.2 / 0.25))
    assert g.obstacles()[cell]
    _box_scan(g, (0.0, 10.0), box=False)  # the same cells seen flat from 12 m
    assert g.obstacles()[cell] == keep_nearest
    _box_scan(g, (11.0, 10.0), box=False)  # ... and flat from 1.2 m: the nearer view wins
    assert not g.obstacles()[cell]


def test_the_obstacles_take_only_the_rocks_found_near_the_rover() -> None:
    g = HazardGrid(np.zeros(2), np.array([30.0, 30.0]), HazardParams(max_range_m=30.0))
    pts = _grid_points(1.0, 29.0, 0.1, lambda x, y: np.zeros_like(x))
    rocks = np.array([[8.0, 2.0], [20.0, 2.0]])  # 6 m and 18 m from the base at (2, 2)
    # no return under the discs (ground seen there would override them: ``obstacles``)
    pts = pts[np.hypot(*(pts[:, None, :2] - rocks).transpose(2, 0, 1)).min(axis=1) > 0.4]
    g.add_scan(pts - [2.0, 2.0, 1.8], 0.0, 0.0, MOUNT, np.array([2.0, 2.0, 0.0]), rocks,
               np.array([0.3, 0.3]))  # fmt: skip
    assert g.params.obstacle_rock_range_m < 18.0
    near, far = (int(2.0 / 0.25), int(8.0 / 0.25)), (int(2.0 / 0.25), int(20.0 / 0.25))
    assert g.hazard()[near] and g.hazard()[far]
    assert g.obstacles()[near] and not g.obstacles()[far]


def test_an_obstacle_cell_is_placed_at_its_returns_above_the_step_inside_the_cell() -> None:
    # a 0.3 m box at x in [12.1, 12.4), y in [9.6, 10.4) seen from 2 m: its cells' boxes hold
    # its top returns, inside the box's extent, not the cells' centres
    g = HazardGrid(np.zeros(2), np.array([20.0, 20.0]), HazardParams(max_range_m=30.0))
    pts = _grid_points(4.0, 16.0, 0.05, lambda x, y: np.zeros_like(x))
    x, y = pts[:, 0], pts[:, 1]
    on = (x >= 12.1) & (x < 12.4) & (y >= 9.6) & (y < 10.4)
    pts[on, 2] = 0.3
    g.add_scan(pts - [10.0, 10.0, 1.8], 0.0, 0.0, MOUNT, np.array([10.0, 10.0, 0.0]))
    ob = g.obstacles()
    assert ob.sum() == 2 * 4  # the columns [12, 12.25) and [12.25, 12.5), rows 9.5 .. 10.5
    boxes = g.obstacle_boxes()
    lo, hi = pts[on, :2].min(axis=0), pts[on, :2].max(axis=0)
    assert (boxes[:, :2] >= lo - 1e-9).all() and (boxes[:, 2:] <= hi + 1e-9).all()
    assert boxes[:, 0].min() == lo[0] and boxes[:, 2].max() == hi[0]  # the returns' extremes
    assert boxes[:, 0].min() > 12.0 + 0.125  # the west cells' centre: the box is finer


def test_a_rock_disc_over_seen_ground_is_no_obstacle_its_unseen_side_is() -> None:
    # an extracted rock of radius 0.6 m at (8, 2), the rover at (2, 2): the scan saw the
    # ground on the disc's near half (x < 8.0) and nothing behind it
    g = HazardGrid(np.zeros(2), np.array([30.0, 30.0]), HazardParams(max_range_m=30.0))
    pts = _grid_points(1.0, 29.0, 0.1, lambda x, y: np.zeros_like(x))
    behind = (pts[:, 0] >= 8.0) & (np.abs(pts[:, 1] - 2.0) < 1.0) & (pts[:, 0] < 10.0)
    g.add_scan(pts[~behind] - [2.0, 2.0, 1.8], 0.0, 0.0, MOUNT, np.array([2.0, 2.0, 0.0]),
               np.array([[8.0, 2.0]]), np.array([0.6]))  # fmt: skip
    seen, unseen = (int(2.1 / 0.25), int(7.6 / 0.25)), (int(2.1 / 0.25), int(8.4 / 0.25))
    assert g.hazard()[seen] and g.hazard()[unseen]  # the disc map keeps the whole disc
    assert not g.obstacles()[seen] and g.obstacles()[unseen]


def test_a_slope_past_the_limit_is_an_obstacle_only_where_a_plane_fits_its_patch() -> None:
    p = HazardParams(max_range_m=30.0, max_slope_deg=20.0)
    steep = HazardGrid(np.zeros(2), np.array([20.0, 20.0]), p)
    pts = _grid_points(4.0, 16.0, 0.05, lambda x, y: np.tan(np.radians(30.0)) * (x - 10.0))
    steep.add_scan(pts - [10.0, 10.0, 1.8], 0.0, 0.0, MOUNT, np.array([10.0, 10.0, 0.0]))
    assert steep.obstacles()[steep.known].mean() > 0.9  # a smooth 30 deg plane
    rough = HazardGrid(np.zeros(2), np.array([20.0, 20.0]), p)
    pts = _grid_points(4.0, 16.0, 0.05, lambda x, y: np.zeros_like(x))
    x, y = pts[:, 0], pts[:, 1]
    pts[(x >= 12.0) & (x < 13.0) & (y >= 9.5) & (y < 10.5), 2] = 1.0  # a block tilts the patches
    rough.add_scan(pts - [10.0, 10.0, 1.8], 0.0, 0.0, MOUNT, np.array([10.0, 10.0, 0.0]))
    with np.errstate(invalid="ignore"):
        tilted = rough.known & (rough.slope > p.slope_limit_rad()) & ~(rough.cell_step > 0.1425)
    assert tilted.any()  # patches beside the block read past the limit ...
    assert not rough.obstacles()[tilted].any()  # ... and are no obstacle: the block's are
