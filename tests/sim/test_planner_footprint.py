"""The planner's two clearances (sim/planner.py ``Clearance``): the disc of the footprint's half
diagonal first, the swept half width only where the disc closes the way."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from roverslam.datasets.errors import ConfigError
from roverslam.sim.planner import Clearance, plan_path, segment_clear, swept_half_width

HALF = np.array([0.8175, 0.66])  # the paper rover's footprint: (L + 2 R_w) / 2, (t + b) / 2


def test_swept_half_width_is_the_half_width_straight_and_the_outer_corner_on_an_arc() -> None:
    assert swept_half_width(HALF, 0.675, 0.0) == 0.66
    R = 0.675 / math.tan(math.radians(12.0))
    got = swept_half_width(HALF, 0.675, math.radians(12.0))
    assert got == pytest.approx(math.hypot(R + 0.66, 0.8175) - R, abs=1e-12)
    assert 0.66 < got < math.hypot(*HALF)  # wider than straight, narrower than the disc
    # a tighter arc sweeps more
    assert swept_half_width(HALF, 0.675, math.radians(30.0)) > got


def test_clearance_is_its_disc_radius_as_a_float_and_keeps_its_lateral_one() -> None:
    c = Clearance(1.65, 1.35)
    assert float(c) == 1.65 and c + 0.0 == 1.65 and c.lateral_m == 1.35
    assert pickle.loads(pickle.dumps(c)).lateral_m == 1.35
    with pytest.raises(ValueError, match="lateral"):
        Clearance(1.0, 1.2)


def _gate(gap_m: float) -> tuple[np.ndarray, np.ndarray]:
    """A wall of rocks (radius 0.25 m) across y = 10, one gap of ``gap_m`` between two rock
    edges at x = 0."""
    half = gap_m / 2.0 + 0.25
    xs = np.concatenate([-half - 0.5 * np.arange(60), half + 0.5 * np.arange(60)])
    return np.column_stack([xs, np.full(len(xs), 10.0)]), np.full(len(xs), 0.25)


def test_a_gap_the_disc_cannot_pass_is_planned_with_the_lateral_clearance() -> None:
    centres, radii = _gate(2.2)  # the disc needs 2 x 1.3 m, the swept half width 2 x 1.0 m
    start, target = np.array([0.0, 0.0]), np.array([0.0, 20.0])
    with pytest.raises(ConfigError, match="no rock-free path"):
        plan_path(start, target, centres, radii, 1.3, margin_m=5.0)
    wp = plan_path(start, target, centres, radii, Clearance(1.3, 1.0), margin_m=5.0)
    legs = zip(wp[:-1], wp[1:], strict=True)
    assert all(segment_clear(a, b, centres, radii + 1.0) for a, b in legs)
    # and a gap narrower than the lateral clearance is still closed
    with pytest.raises(ConfigError):
        plan_path(start, target, *_gate(1.9), Clearance(1.3, 1.0), margin_m=5.0)


def test_where_the_disc_finds_a_path_the_clearance_changes_nothing() -> None:
    centres, radii = _gate(3.0)
    start, target = np.array([0.3, 0.0]), np.array([-0.4, 20.0])
    a = plan_path(start, target, centres, radii, 1.3, margin_m=5.0)
    b = plan_path(start, target, centres, radii, Clearance(1.3, 1.0), margin_m=5.0)
    assert np.array_equal(a, b)


def test_the_tight_release_frees_only_the_way_out_not_the_neighbours_margins() -> None:
    from roverslam.sim.planner import grid_space

    cost = np.ones((40, 40))  # 10 m square, cells of 0.25 m
    cost[20, 20] = np.inf  # the hazard the start stands inside the margin of (1 m)
    cost[20, 26] = np.inf  # a neighbour 1.5 m from it
    start = np.array([5.125 - 0.6, 5.125])  # 0.6 m from the first, inside its margin
    origin = np.zeros(2)
    _, wide = grid_space(cost, 0.25, 1.0, start, origin)
    _, tight = grid_space(cost, 0.25, 1.0, start, origin, tight_release=True)
    j, i = 20, 26 - 3  # 0.75 m beside the neighbour, 2.2 m from the start
    assert wide[j + 2, i] and not tight[j + 2, i]
    jj, ii = int(start[1] / 0.25), int(start[0] / 0.25)
    assert wide[jj, ii] and tight[jj, ii]  # both let the start out
    assert tight[jj, ii - 2]  # ... away from the hazard
