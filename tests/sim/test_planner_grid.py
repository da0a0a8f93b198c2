"""Planning on a cost grid (sim/planner.py, the perceived map's planner) on exact grids, and the
odometry sampled as the rover drives (sim/online_sensors.py)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from roverslam.datasets.config import Scenario
from roverslam.datasets.errors import ConfigError
from roverslam.sim.online_sensors import OnlineOdometry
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


class _Record:
    """A straight drive at 0.01 m/s, heading 0.3 rad turning at 1e-4 rad/s, level."""

    def __init__(self, t_end: float) -> None:
        self.times = list(np.arange(0.0, t_end + 1e-9, 1.0))
        self.dist = [0.01 * t for t in self.times]
        self.yaw = [0.3 + 1e-4 * t for t in self.times]
        self.tt = self.times
        self.T = [np.eye(4) for _ in self.times]


def test_online_odometry_is_the_same_cut_at_any_epochs() -> None:
    sensors = Scenario().sensors
    rec = _Record(600.0)
    whole = OnlineOdometry(sensors, np.random.default_rng(5)).samples_until(rec, 600.0)
    parts = OnlineOdometry(sensors, np.random.default_rng(5))
    cut = parts.samples_until(rec, 130.0) + parts.samples_until(rec, 130.0)
    cut += parts.samples_until(rec, 600.0)
    assert cut == whole
    period = sensors.odometry.period_s
    assert [s.t for s in whole] == [period * k for k in range(len(whole))]
    assert whole[0].dt == 0.0 and whole[0].distance == 0.0  # the reference sample
    d = np.array([s.distance for s in whole[1:]])
    # wheel distance per sample 0.01 m/s x period, noise sigma_d (3 cm): within 5 sigma
    assert np.all(np.abs(d - 0.01 * period) < 5 * sensors.odometry.sigma_d_m)


def test_online_odometry_noise_free_reads_the_record() -> None:
    s = Scenario().sensors
    quiet = s.model_copy(
        update={
            "odometry": s.odometry.model_copy(update={"sigma_d_m": 0.0}),
            "imu": s.imu.model_copy(update={"sigma_yaw_deg": 0.0, "sigma_tilt_deg": 0.0}),
        }
    )
    rec = _Record(300.0)
    out = OnlineOdometry(quiet, np.random.default_rng(0)).samples_until(rec, 300.0)
    period = quiet.odometry.period_s
    assert_allclose([s.distance for s in out[1:]], 0.01 * period, atol=1e-12)
    assert_allclose([s.yaw for s in out], [0.3 + 1e-4 * s.t for s in out], atol=1e-12)
    assert_allclose([s.roll for s in out], 0.0, atol=1e-12)
