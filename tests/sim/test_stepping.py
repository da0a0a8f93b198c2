"""The stepping interface: a run split at epochs is the run whole, bit for bit; advance stops at
the step boundary asked for; the pose guidance steers on is the caller's; the planner's route
helpers and the truth-side clearance kernels on exact geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from roverslam.datasets.config import Scenario
from roverslam.datasets.errors import ConfigError
from roverslam.datasets.records import Heightfield, Landmark, Mesh, Site, SoilMap
from roverslam.sim.clearance import body_clearance, rock_plan_radii
from roverslam.sim.planner import (
    legs_clear,
    path_length,
    plan_path,
    plan_route,
    plan_through,
    release_start,
    route_stops,
)
from roverslam.sim.stepping import RoverStepper
from roverslam.sim.terrain import build_site
from roverslam.sim.traverse import simulate_traverse, traverse_result

from tests.scenarios import tiny


@pytest.fixture(scope="module")
def small() -> Scenario:
    # a short leg past two rocks on the straight line: a detour with a corner, in seconds
    return Scenario.model_validate(
        tiny(
            name="step",
            site={"rocks": {"count": 10}},
            mission={"target_m": (6.0, 12.0), "approach_radius_m": 4.0},
            seed=5,
        )
    )


@pytest.fixture(scope="module")
def site(small: Scenario) -> Site:
    return build_site(small)


@pytest.fixture(scope="module")
def whole(small: Scenario, site: Site):
    return simulate_traverse(small, site)


def _route(sc: Scenario, site: Site, stepper: RoverStepper) -> np.ndarray:
    c, r = site.rock_centres[:, :2], site.rock_radii
    return plan_route(sc.mission, c, r, stepper.inflate_m, sc.dynamics.planner_resolution_m)


def test_a_run_split_at_epochs_is_the_run_whole_bit_for_bit(small, site, whole) -> None:
    stepper = RoverStepper(small, site)
    wp = _route(small, site, stepper)
    guide = stepper.guidance(wp)
    epochs = 0
    while not stepper.advance(guide, until_s=(epochs + 1) * 37.0):  # 37 s: no divisor of dt
        epochs += 1
        assert stepper.t_s == pytest.approx(epochs * 37.0)
    stepper.close()
    split = traverse_result(stepper, site, wp, np.random.default_rng(small.seed), 0.0)
    assert epochs > 10  # really split
    assert np.array_equal(split.truth.poses, whole.truth.poses)
    assert np.array_equal(split.slip, whole.slip)
    assert [o.distance for o in split.odometry] == [o.distance for o in whole.odometry]
    assert split.summary["final_position_m"] == whole.summary["final_position_m"]
    assert whole.summary["arrived"] and len(whole.waypoints) >= 3  # a detour was driven


def test_advance_stops_at_the_first_step_boundary_at_or_after_the_time(small, site) -> None:
    sc = small.model_copy(update={"dynamics": small.dynamics.model_copy(update={"dt_s": 0.5})})
    stepper = RoverStepper(sc, site)
    guide = stepper.guidance(_route(sc, site, stepper))
    assert not stepper.advance(guide, until_s=10.2)
    assert stepper.k == 21 and stepper.t_s == pytest.approx(10.5)  # ceil(10.2 / 0.5) steps
    assert not stepper.advance(guide, until_s=10.4)  # already past: no step
    assert stepper.k == 21
    stepper.advance(guide)
    assert stepper.ended and stepper.stopped and stepper.arrived
    k_end = stepper.k
    assert stepper.advance(guide, until_s=1e9) and stepper.k == k_end  # an ended run stays


def test_guidance_steers_on_the_pose_it_is_given(small, site, whole) -> None:
    """A pose source 1 m east of the truth: the guidance brings that pose to the target, so
    the rover ends about 1 m west of where it ends on the true pose."""
    stepper = RoverStepper(small, site)
    guide = stepper.guidance(_route(small, site, stepper))
    stepper.advance(guide, pose=lambda st: (st.x + 1.0, st.y, st.yaw))
    shift = np.array(stepper.planar[:2]) - np.array(whole.summary["final_position_m"])
    assert stepper.arrived
    assert shift == pytest.approx([-1.0, 0.0], abs=0.3)  # [m]


def test_truth_period_is_checked_by_the_stepper(small, site) -> None:
    with pytest.raises(ConfigError, match="truth_period_s"):
        RoverStepper(small, site, truth_period_s=1.5)


# --- the planner's route helpers ---------------------------------------------------------------


def test_plan_through_joins_the_stretches_and_indexes_the_stops() -> None:
    # off the grid's nodes (a grown circle through a node is a tie the test need not judge)
    centres, radii = np.array([[5.1, 0.05]]), np.array([1.03])
    stops = [np.array([10.0, 0.0]), np.array([10.0, 10.0])]
    wp, joints = plan_through(np.zeros(2), stops, centres, radii, 0.5, 0.25)
    for s, j in zip(stops, joints, strict=True):
        assert np.array_equal(wp[j], s)
    assert joints[-1] == len(wp) - 1 and len(wp) >= 4  # the rock forces a corner
    assert legs_clear(wp, centres, radii + 0.5).all()
    assert path_length(wp) > 20.0  # longer than the straight 10 m + 10 m


def test_plan_route_is_plan_through_the_missions_stops(small, site) -> None:
    c, r = site.rock_centres[:, :2], site.rock_radii
    assert len(route_stops(small.mission)) == 1
    wp, _ = plan_through(np.zeros(2), route_stops(small.mission), c, r, 1.5, 0.5)
    assert np.array_equal(plan_route(small.mission, c, r, 1.5, 0.5), wp)


def test_path_length_and_legs_clear_on_exact_geometry() -> None:
    assert path_length(np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 10.0]])) == pytest.approx(11.0)
    assert path_length(np.zeros((1, 2))) == 0.0
    wp = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    ok = legs_clear(wp, np.array([[5.0, 0.5]]), np.array([1.0]))
    assert ok.tolist() == [False, True]


def test_a_start_inside_a_grown_rock_plans_its_way_out_only_when_asked() -> None:
    centres, radii = np.array([[0.0, 2.0]]), np.array([0.5])
    start, target = np.array([0.0, 0.0]), np.array([0.0, 12.0])  # 1.5 m off the rock's edge
    with pytest.raises(ConfigError, match="no rock-free path"):
        plan_path(start, target, centres, radii, 2.0, 0.25)
    wp = plan_path(start, target, centres, radii, 2.0, 0.25, from_inside=True)
    assert np.array_equal(wp[0], start) and np.array_equal(wp[-1], target)
    assert np.hypot(*(wp[:, None] - centres[0]).T).min() > radii[0]  # never onto the rock
    shrunk = release_start(start, centres, radii + 2.0, 0.25)
    assert shrunk == pytest.approx([2.0 - 0.25])  # one grid cell inside the start's distance


# --- truth-side clearance --------------------------------------------------------------------


def _flat(height: float = 0.0) -> Heightfield:
    return Heightfield(np.array([-5.0, -5.0]), 0.5, np.full((21, 21), height))


def test_body_clearance_on_a_flat_ground_is_the_belly_height() -> None:
    P = np.repeat(np.eye(4)[None], 3, axis=0)
    P[1, :3, 3] = [1.0, 2.0, 0.0]
    c, s = math.cos(0.7), math.sin(0.7)
    P[2, :2, :2] = [[c, -s], [s, c]]
    got = body_clearance(P, _flat(), np.array([0.8, 0.7]), 0.25)
    assert got == pytest.approx(np.full(3, 0.25), abs=1e-12)  # [m]


def test_a_bump_under_the_body_is_a_negative_clearance() -> None:
    hf = _flat()
    H = hf.heights.copy()
    H[10, 10] = 0.6  # a spike at (0, 0), between the wheels
    got = body_clearance(
        np.eye(4)[None], Heightfield(hf.origin, hf.resolution, H), np.array([0.8, 0.7]), 0.25
    )
    assert got[0] == pytest.approx(0.25 - 0.6, abs=1e-12)  # [m] the sample at the centre


def test_rock_plan_radii_enclose_the_mesh() -> None:
    # a square "rock" of half width 1 around (3, 4): its enclosing circle has radius sqrt(2)
    v = np.array([[2, 3, 0], [4, 3, 0], [4, 5, 0], [2, 5, 0], [3, 4, 1.0]], dtype=np.float64)
    tri = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]], dtype=np.int32)
    mesh = Mesh(v, tri, np.full(4, 1, dtype=np.int32))
    rock = Landmark(id=1, centre=np.array([3.0, 4.0, 0.5]), radius=1.0)
    empty = Mesh(np.zeros((0, 3)), np.zeros((0, 3), np.int32), np.zeros(0, np.int32))
    site = Site(
        empty, _flat(), (rock,), mesh, SoilMap(("cloddy",), np.zeros((20, 20), np.uint8)),
        (-5.0, 5.0, -5.0, 5.0),
    )  # fmt: skip
    assert rock_plan_radii(site) == pytest.approx([math.sqrt(2.0)])


def test_inflate_m_is_the_half_diagonal_with_the_swept_half_width_beside(small, site) -> None:
    from roverslam.sim.planner import swept_half_width

    st = RoverStepper(small, site)
    he, dyn = st.vehicle.half_extent, small.dynamics
    assert float(st.inflate_m) == float(np.hypot(*he)) + dyn.planner_clearance_m
    swept = swept_half_width(he, small.rover.wheelbase_m / 2.0, math.radians(dyn.steer_max_deg))
    assert st.inflate_m.lateral_m == swept + dyn.planner_clearance_m
    assert he[1] + dyn.planner_clearance_m < st.inflate_m.lateral_m < float(st.inflate_m)
