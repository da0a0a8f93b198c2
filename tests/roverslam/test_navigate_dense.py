"""Dense rock fields on the perceived map (roverslam/navigate_modes.py ``PerceivedMap``,
perception/hazard_map.py ``obstacles``): where the hazards grown by the disc close the way, the
map plans on its obstacle cells grown by the swept half width."""

from __future__ import annotations

import numpy as np
from roverslam.datasets.config import Scenario
from roverslam.perception.hazard_map import HazardGrid, HazardParams
from roverslam.sim.planner import Clearance

from roverslam.navigate_modes import PerceivedMap, Sensed
from tests.scenarios import tiny

MOUNT = np.eye(4)
MOUNT[2, 3] = 1.8


def _box_grid() -> HazardGrid:
    """A 20 m square map, one level scan from (10, 10): flat ground and a 0.3 m box at x in
    [12, 12.5), y in [9.5, 10.5)."""
    x, y = (g.ravel() for g in np.meshgrid(np.arange(1.0, 19.0, 0.05), np.arange(1.0, 19.0, 0.05)))
    z = np.where((x >= 12) & (x < 12.5) & (y >= 9.5) & (y < 10.5), 0.3, 0.0)
    g = HazardGrid(np.zeros(2), np.array([20.0, 20.0]), HazardParams())
    pts = np.column_stack([x, y, z]) - [10.0, 10.0, 1.8]
    g.add_scan(pts, 0.0, 0.0, MOUNT, np.array([10.0, 10.0, 0.0]))
    return g


def test_obstacles_are_the_box_itself_where_the_patch_hazards_spread_around_it() -> None:
    g = _box_grid()
    cell = g.params.cell_m

    def at(mask, x, y):
        return bool(mask[int(y / cell), int(x / cell)])

    hz, ob = g.hazard(), g.obstacles()
    assert at(ob, 12.2, 10.0) and at(hz, 12.2, 10.0)  # on the box: both
    # 0.6 m beside it the patch (1.75 m) still holds the box: a hazard, not an obstacle
    assert at(hz, 11.4, 10.0) and not at(ob, 11.4, 10.0)
    assert ob.sum() < hz.sum() / 3
    assert not ob[g.known & ~np.isfinite(g.cell_step)].any()
    c = g.cost(obstacles=True)
    assert np.isinf(c[ob]).all() and np.isfinite(c[g.known & ~ob]).all()


def _gate_map(gap_m: float) -> PerceivedMap:
    """A perceived map of flat ground (a scan from the origin) with a wall of rocks (radius
    0.25 m, 0.3 m tall: their returns and their extracted discs) across y = 8 past the map's
    sides, one gap of ``gap_m`` between rock edges at x = 0; the disc 1.3 m, the swept half
    width 1.0 m."""
    sc = Scenario.model_validate(
        tiny(name="gate", site={"rocks": {"count": 0}}, mission={"target_m": (0.0, 16.0)})
    )
    pm = PerceivedMap(sc, MOUNT, Clearance(1.3, 1.0), 0.25, slip=False)
    x, y = (g.ravel() for g in np.meshgrid(np.arange(-12, 12, 0.1), np.arange(-4, 20, 0.1)))
    half = gap_m / 2.0 + 0.25
    xs = np.concatenate([-half - 0.5 * np.arange(70), half + 0.5 * np.arange(70)])
    rocks = np.column_stack([xs, np.full(len(xs), 8.0)])
    on = np.hypot(x[:, None] - xs, y[:, None] - 8.0).min(axis=1) <= 0.25  # the rocks' returns
    pts = np.column_stack([x, y, np.where(on, 0.3, 0.0)]) - [0.0, 0.0, 1.8]
    pm.grid.params = HazardParams(max_range_m=30.0)
    sensed = Sensed(pts, (), rocks, np.full(len(xs), 0.25), (), 0.0, 0.0)
    pm.update(sensed, np.zeros(3))
    return pm


def test_a_gap_the_disc_closes_switches_the_map_to_the_swept_half_width() -> None:
    pm = _gate_map(2.4)
    wp, _ = pm.plan(np.zeros(2), [np.array([0.0, 16.0])], True)
    assert pm.lateral
    y = wp[:, 1]
    k = int(np.searchsorted(y, 8.0))  # the leg that crosses the wall, inside the gap
    x_at = np.interp(8.0, y[k - 1 : k + 1], wp[k - 1 : k + 1, 0])
    assert abs(x_at) < 0.3
    assert pm.legs_clear(wp).all()


def test_a_gap_the_disc_passes_keeps_the_disc() -> None:
    pm = _gate_map(5.0)  # the patch spreads a rock by 0.875 m, then the disc
    pm.plan(np.zeros(2), [np.array([0.0, 16.0])], True)
    assert not pm.lateral


def test_the_known_map_marks_when_the_disc_closes_the_way_and_its_plan_is_the_same() -> None:
    from types import SimpleNamespace

    from roverslam.sim.planner import plan_through

    from roverslam.navigate_modes import KnownMap

    def site(gap_m: float) -> SimpleNamespace:  # a wall across y = 10 past the planner's
        half = gap_m / 2.0 + 0.25  # box (40 m), one gap at x = 0
        xs = np.concatenate([-half - 0.5 * np.arange(100), half + 0.5 * np.arange(100)])
        c = np.column_stack([xs, np.full(len(xs), 10.0), np.zeros(len(xs))])
        return SimpleNamespace(rock_centres=c, rock_radii=np.full(len(xs), 0.25))

    stops = [np.array([0.0, 20.0])]
    for gap, lateral in ((3.0, False), (2.2, True)):
        s, clear = site(gap), Clearance(1.3, 1.0)
        km = KnownMap(s, clear, 0.5)
        wp, _ = km.plan(np.zeros(2), stops, False)
        assert km.lateral == lateral
        ref, _ = plan_through(np.zeros(2), stops, s.rock_centres[:, :2], s.rock_radii, clear, 0.5)
        assert np.array_equal(wp, ref)
