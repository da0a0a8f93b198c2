"""Planning on a cost grid (sim/planner.py, the perceived map's planner) on exact grids."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from roverslam.datasets.errors import ConfigError
from roverslam.sim.planner import (
    grid_space,
    hazard_distance,
    legs_clear_grid,
    path_length,
    plan_on_grid,
    pool_max,
)

CELL = 0.5
ORIGIN = np.zeros(2)


def _wall_grid(gap_rows: slice | None) -> np.ndarray:
    """A 40 m x 20 m grid of cost 1 with a wall at x in [20, 20.5) across y, its gap at
    ``gap_rows``."""
    cost = np.ones((40, 80))
    cost[:, 40] = np.inf
    if gap_rows is not None:
        cost[gap_rows, 40] = 1.0
    return cost


def test_the_path_goes_through_the_gap_clear_of_the_wall_by_the_margin() -> None:
    cost = _wall_grid(slice(30, 38))  # gap at y in [15, 19)
    start, target = np.array([5.0, 5.0]), np.array([35.0, 5.0])
    c, free = grid_space(cost, CELL, 1.0, start, ORIGIN)
    wp = plan_on_grid(start, target, c, free, ORIGIN, CELL)
    assert_allclose(wp[0], start) and assert_allclose(wp[-1], target)
    assert legs_clear_grid(wp, free, ORIGIN, CELL).all()
    # it crossed the wall's column inside the gap, at least the 1 m margin from its ends
    y = np.interp(20.25, *np.array(sorted(zip(wp[:, 0], wp[:, 1], strict=True))).T)
    assert 15.0 + 1.0 <= y <= 19.0 - 1.0 + CELL
    assert path_length(wp) > 30.0  # a detour, not the blocked straight line


def test_an_unknown_region_is_a_cost_the_path_goes_around_when_it_pays() -> None:
    cost = np.ones((40, 80))
    cost[4:36, 30:50] = 3.0  # expensive (unknown) block on the straight line
    start, target = np.array([5.0, 10.0]), np.array([35.0, 10.0])
    c, free = grid_space(cost, CELL, 0.0, start, ORIGIN)
    wp = plan_on_grid(start, target, c, free, ORIGIN, CELL)
    cells_y = wp[:, 1]
    assert cells_y.min() < 2.0 or cells_y.max() > 18.0  # around the block
    cost[4:36, 30:50] = 1.05  # cheap enough: straight through
    c, free = grid_space(cost, CELL, 0.0, start, ORIGIN)
    wp = plan_on_grid(start, target, c, free, ORIGIN, CELL)
    assert len(wp) == 2


def test_no_way_through_is_a_config_error() -> None:
    c, free = grid_space(_wall_grid(None), CELL, 1.0, np.array([5.0, 5.0]), ORIGIN)
    with pytest.raises(ConfigError, match="no hazard-free path"):
        plan_on_grid(np.array([5.0, 5.0]), np.array([35.0, 5.0]), c, free, ORIGIN, CELL)


def test_a_start_inside_the_margin_is_released_never_closer() -> None:
    cost = _wall_grid(None)
    start = np.array([19.0, 10.0])  # 1.25 m from the wall's centre line, margin 2 m
    _, held = grid_space(cost, CELL, 2.0, np.array([5.0, 5.0]), ORIGIN)
    _, free = grid_space(cost, CELL, 2.0, start, ORIGIN)
    j, i = int(start[1] / CELL), int(start[0] / CELL)
    assert not held[j, i] and free[j, i]
    d = hazard_distance(cost, CELL)
    assert d[free & ~held].min() >= d[j, i] - CELL  # no cell nearer the wall than the start


def test_pool_max_keeps_the_worst_cell_of_each_block() -> None:
    c = np.arange(15.0).reshape(3, 5)
    assert_allclose(pool_max(c, 2), [[6.0, 8.0, 9.0], [11.0, 13.0, 14.0]])
    assert pool_max(c, 1) is not None and pool_max(c, 1).shape == (3, 5)


def test_the_band_up_to_the_disc_costs_more_nearer_the_hazard_and_frees_nothing_less() -> None:
    cost = np.ones((40, 40))  # cells of 0.25 m
    cost[20, 20] = np.inf
    start = np.array([1.0, 1.0])
    c0, f0 = grid_space(cost, 0.25, 1.0, start, ORIGIN)
    c, f = grid_space(cost, 0.25, 1.0, start, ORIGIN, band_m=2.0, band_cost=4.0)
    assert np.array_equal(f, f0)  # the free cells are the margin's alone
    assert c[20, 25] == pytest.approx(1.0 + 4.0 * 0.75)  # 1.25 m from it: 3/4 up the ramp
    assert c[20, 24] > c[20, 25] > c[20, 27] > 1.0  # falling away from the hazard ...
    assert c[20, 29] == 1.0 and c[0, 0] == 1.0  # ... to nothing past the band (2.25 m)
    assert np.isinf(c[20, 23])  # inside the margin: still impassable


def test_box_distance_measures_from_the_box_inside_the_cell_not_the_cells_centre() -> None:
    from roverslam.sim.planner import box_distance

    cost = np.ones((20, 20))
    cost[10, 10] = np.inf  # the cell [5, 5.5) x [5, 5.5); its obstacle a point at its far corner
    boxes = np.array([[5.45, 5.45, 5.45, 5.45]])
    d_cells = hazard_distance(cost, CELL)
    d = box_distance(cost, CELL, ORIGIN, boxes, 1.0, 0.5)
    # the cell two to the west: centre (4.25, 5.25), 1.0 m from the cell's centre
    assert d_cells[10, 8] == pytest.approx(1.0)
    assert d[10, 8] == pytest.approx(np.hypot(5.45 - 4.25, 5.45 - 5.25))
    # a box reaching the near edge: closer than the centre (the distance to the box's side)
    d_box = box_distance(cost, CELL, ORIGIN, np.array([[5.0, 5.1, 5.4, 5.4]]), 1.0, 0.5)
    assert d_box[10, 8] == pytest.approx(5.0 - 4.25)
    # far from the threshold's shell: the transform between centres, and the cell itself 0
    assert d[10, 0] == d_cells[10, 0] == 5.0 and d[10, 10] == 0.0


def test_a_gap_the_cell_centres_close_opens_when_measured_from_the_returns() -> None:
    from roverslam.sim.planner import box_distance

    # the wall at x in [20, 20.5) with its gap at y in [10, 13): between cell centres the
    # gap's cells are at most 1.5 m from the wall; its returns lie at the far side of each
    # wall cell from the gap, so measured from them the gap leaves 1.7 m
    cost = _wall_grid(slice(20, 26))
    start, target = np.array([5.0, 11.5]), np.array([35.0, 11.5])
    j = np.flatnonzero(~np.isfinite(cost[:, 40]))
    y = np.where(j < 20, j * CELL + 0.05, j * CELL + 0.45)
    boxes = np.column_stack([np.full(len(j), 20.05), y, np.full(len(j), 20.45), y])
    c, free = grid_space(cost, CELL, 1.6, start, ORIGIN)
    with pytest.raises(ConfigError):  # closed between centres ...
        plan_on_grid(start, target, c, free, ORIGIN, CELL)
    d = box_distance(cost, CELL, ORIGIN, boxes, 1.6, 0.0)
    c, free = grid_space(cost, CELL, 1.6, start, ORIGIN, dist=d)  # ... open from the returns
    wp = plan_on_grid(start, target, c, free, ORIGIN, CELL)
    assert legs_clear_grid(wp, free, ORIGIN, CELL).all()
    assert d[23, 40] == pytest.approx(1.7)
    assert (d >= hazard_distance(cost, CELL) - np.hypot(CELL, CELL) / 2 - 1e-12).all()
