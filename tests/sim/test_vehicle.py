"""The rover on slopes: force balance, braking downhill, the paper's slope figures (Fig. 2)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from roverslam.datasets.config import Scenario
from roverslam.sim.control import M_PER_H, steer_pattern, wheel_rim_speeds
from roverslam.sim.slope import run_slope, steady_uphill_slip
from roverslam.sim.vehicle import (
    PlaneGround,
    Vehicle,
    bogie_loads,
    wheel_kinematics,
    wheel_layout,
    wheel_loads,
)

SC = Scenario()
M, G = SC.rover.mass_kg, SC.planet.gravity_m_s2


def test_layout_is_exomars_and_loads_balance_gravity() -> None:
    L = wheel_layout(1.35, 1.2)
    assert L.shape == (6, 2) and set(np.round(L[:, 0], 3)) == {0.675, 0.0, -0.675}
    i = math.radians(20.0)
    gx, gn = -G * math.sin(i), G * math.cos(i)  # heading up a 20 deg slope
    W = wheel_loads(M, gx, 0.0, gn, 0.5, 0.5, L)
    assert W.sum() == pytest.approx(M * gn, rel=1e-12)  # vertical equilibrium
    # moment balance about the contact patch centre: sum W_i x_i = m g_x h
    assert float(W @ L[:, 0]) == pytest.approx(M * gx * 0.5, rel=1e-12)
    assert W[4] > W[2] > W[0]  # rear wheels carry more going uphill


def test_slip_is_eq5_in_driving_and_braking() -> None:
    L = wheel_layout(1.35, 1.2)
    z = np.zeros(6)
    s, tb, _ = wheel_kinematics(0.01, 0.0, 0.0, np.full(6, 0.02), z, L)
    assert np.allclose(s, 0.5) and np.allclose(tb, 0.0)  # (Omega R - V) / (Omega R)
    s, _, _ = wheel_kinematics(0.02, 0.0, 0.0, np.full(6, 0.01), z, L)
    assert np.allclose(s, -0.5)  # (Omega R - V) / V


def _steady(soil: str, slope_deg: float, heading_deg: float, t_s: float = 600.0):
    veh = Vehicle(SC, PlaneGround(slope_deg, 90.0), soil)
    v = SC.rover.v_c_m_per_h * M_PER_H
    st = veh.initial_state(0.0, 0.0, math.radians(heading_deg), v)
    from roverslam.sim.control import SpeedController

    ctl = SpeedController(SC.dynamics, SC.rover.v_max_m_per_h * M_PER_H, v)
    for _ in range(int(t_s / 2.0)):
        veh.step(st, np.full(6, ctl.rim), np.zeros(6), 2.0)
        ctl.update(st.u, v, 2.0)
    return veh, st


def test_force_balance_at_steady_state_on_a_slope() -> None:
    veh, st = _steady("mixed", 15.0, 90.0)
    assert st.u == pytest.approx(SC.rover.v_c_m_per_h * M_PER_H, rel=1e-3)
    # the drawbar pulls carry the downslope weight: sum F_x = m g sin(i)
    assert st.forces[:, 0].sum() == pytest.approx(M * G * math.sin(math.radians(15.0)), rel=1e-6)
    assert abs(st.forces[:, 1].sum()) < 1e-6 and abs(st.v) < 1e-9


def test_braking_slip_downhill() -> None:
    veh, st = _steady("cloddy", 15.0, -90.0)
    v_c = SC.rover.v_c_m_per_h * M_PER_H
    assert st.u == pytest.approx(v_c, rel=1e-3)  # the PD holds v_c downhill
    assert np.all(st.slip < 0.0)  # braking slip (Omega R - V) / V < 0
    assert np.all(st.rim > 0.0)  # the wheels never lock
    assert st.forces[:, 0].sum() == pytest.approx(-M * G * math.sin(math.radians(15.0)), rel=1e-6)


def test_paper_slips_at_21_deg_and_soil_order() -> None:
    # paper Fig. 2(b): slip 0.71 on the 21 deg drift slope; cloddy < mixed < drift
    s = {n: steady_uphill_slip(SC, n, 21.0) for n in ("cloddy", "mixed", "drift")}
    assert s["drift"] == pytest.approx(0.71, abs=0.08)
    assert s["cloddy"] < s["mixed"] < s["drift"]


def test_paper_slip_mixed_26_deg() -> None:
    # paper Fig. 2(d): slip 0.70 on the 26 deg mixed slope, like drift at 21 deg
    assert steady_uphill_slip(SC, "mixed", 26.0) == pytest.approx(0.70, abs=0.08)


def test_bogie_statics_balance_and_equalise_each_bogie() -> None:
    # ExoMars 3-bogie (Patel et al. 2010): force and moment balance; one load per bogie pair
    L = wheel_layout(1.35, 1.2)
    i = math.radians(25.0)
    gx, gy, gn = -G * math.sin(i) * 0.8, G * math.sin(i) * 0.6, G * math.cos(i)
    W = bogie_loads(M, gx, gy, gn, 0.5, L)
    assert W.sum() == pytest.approx(M * gn, rel=1e-12)
    assert float(W @ L[:, 0]) == pytest.approx(M * gx * 0.5, rel=1e-12)
    assert float(W @ L[:, 1]) == pytest.approx(M * gy * 0.5, rel=1e-12)
    assert W[0] == W[2] and W[1] == W[3] and W[4] == W[5]


def test_load_transfer_is_what_settles_the_drift_heading() -> None:
    # with the paper's Eq. (1) loads (no load transfer) the drift rover loops like cloddy:
    # the downslope wheels' extra load is what balances the steering (sim/vehicle.py)
    sc = Scenario.model_validate({"dynamics": {"load_model": "equal"}})
    drift = run_slope(
        sc, "drift", 21.0, steer_deg=4.0, duration_s=20000.0, dt_s=5.0, _steady=False
    ).summary
    assert drift["heading_change_deg"] >= 330.0


def test_paper_slip_mixed_26_deg_with_the_papers_equal_loads() -> None:
    sc = Scenario.model_validate({"dynamics": {"load_model": "equal"}})
    assert steady_uphill_slip(sc, "mixed", 26.0) == pytest.approx(0.70, abs=0.08)
    assert steady_uphill_slip(sc, "drift", 21.0) == pytest.approx(0.71, abs=0.08)


@pytest.mark.parametrize(
    ("soil", "ok_deg", "stuck_deg"), [("drift", 20.0, 23.0), ("mixed", 25.0, 28.0)]
)
def test_trafficability_thresholds(soil: str, ok_deg: float, stuck_deg: float) -> None:
    ok = run_slope(SC, soil, ok_deg, steer_deg=0.0, duration_s=1000.0, dt_s=2.0).summary
    assert not ok["immobilized"] and ok["steady_uphill_slip"] < 0.95
    assert ok["uphill_progress_m"] > 0.8 * 1000.0 * SC.rover.v_c_m_per_h * M_PER_H
    stuck = run_slope(SC, soil, stuck_deg, steer_deg=0.0, duration_s=1000.0, dt_s=2.0).summary
    assert stuck["immobilized"] and stuck["uphill_progress_m"] < 0.01  # [m]: no progress
    assert stuck["max_slip"] >= 0.95


def test_heading_shapes_with_constant_steering() -> None:
    # paper Fig. 2(a): delta = 4 deg on 21 deg, 20,000 s: cloddy turns around, drift settles
    runs = {
        n: run_slope(
            SC, n, 21.0, steer_deg=4.0, duration_s=20000.0, dt_s=5.0, _steady=False
        ).summary
        for n in ("cloddy", "mixed", "drift")
    }
    assert runs["cloddy"]["heading_change_deg"] >= 330.0
    assert runs["drift"]["heading_change_deg"] <= 90.0
    assert runs["drift"]["heading_change_late_deg"] <= 5.0
    assert runs["drift"]["heading_change_deg"] < runs["mixed"]["heading_change_deg"]


def test_kinematic_policy_loops_every_soil() -> None:
    # with each wheel at its own arc speed, every soil loops alike
    sc = Scenario.model_validate({"dynamics": {"wheel_speed_policy": "kinematic"}})
    drift = run_slope(
        sc, "drift", 21.0, steer_deg=4.0, duration_s=20000.0, dt_s=5.0, _steady=False
    ).summary
    assert drift["heading_change_deg"] >= 330.0


def test_slope_run_is_deterministic() -> None:
    a = run_slope(SC, "mixed", 21.0, duration_s=400.0, dt_s=2.0, _steady=False)
    b = run_slope(SC, "mixed", 21.0, duration_s=400.0, dt_s=2.0, _steady=False)
    assert a.xy.tobytes() == b.xy.tobytes() and a.slip.tobytes() == b.slip.tobytes()


def test_steer_pattern_and_kinematic_speeds() -> None:
    L = wheel_layout(1.35, 1.2)
    d = steer_pattern(0.1, L)
    assert np.allclose(d, [0.1, 0.1, 0.0, 0.0, -0.1, -0.1])
    rims = wheel_rim_speeds(1.0, 0.1, L, "kinematic")
    Rt = 0.675 / math.tan(0.1)
    assert rims[3] == pytest.approx((Rt + 0.6) / Rt)  # outer middle wheel (right, left turn)
    assert rims[2] == pytest.approx((Rt - 0.6) / Rt)
    assert np.allclose(wheel_rim_speeds(1.0, 0.1, L, "shared"), 1.0)


def test_rigid_wheel_immobilises_the_rover_on_a_few_degrees_of_drift() -> None:
    # with Table II the Wong-Reece rigid wheel sinks 3 cm and stalls on
    # drift at a few degrees, so only the flexible tyre can reproduce the paper
    sc = Scenario.model_validate({"dynamics": {"wheel_model": "rigid"}})
    assert steady_uphill_slip(sc, "drift", 6.0) == 1.0
    assert steady_uphill_slip(SC, "drift", 6.0) < 0.2


def test_backwards_wheel_is_the_mirror_image_and_continuous_at_rest() -> None:
    from roverslam.sim.terramechanics import soil_array, wheel_array
    from roverslam.sim.vehicle import V_EPS, signed_wheel_force

    soil, wheel = soil_array(SC.soils["mixed"]), wheel_array(SC.rover)
    fwd = signed_wheel_force(190.0, 0.01, 0.3, 0.1, 9.9, 9.9, soil, wheel, G, 0, 0.3)
    back = signed_wheel_force(190.0, -0.01, 9.9, 9.9, 0.3, 0.1, soil, wheel, G, 0, 0.3)
    assert back[0] == pytest.approx(-fwd[0]) and back[1] == pytest.approx(fwd[1])
    assert back[2] == pytest.approx(-fwd[2])
    # at standstill with locked wheels the compaction resistance no longer pushes backwards
    edge = [
        signed_wheel_force(190.0, V, 0.0, 0.0, 0.0, 0.0, soil, wheel, G, 0, 0.3)[0]
        for V in (-V_EPS, 0.0, V_EPS)
    ]
    assert edge[0] == pytest.approx(-edge[2]) and edge[1] == pytest.approx(0.0, abs=1e-9)


def test_locked_wheels_hold_the_rover_on_a_steep_slope() -> None:
    veh = Vehicle(SC, PlaneGround(25.0, 90.0), "drift")
    st = veh.initial_state(0.0, 0.0, math.pi / 2, 0.0)
    for _ in range(600):
        veh.step(st, np.zeros(6), np.zeros(6), 1.0)
    assert abs(st.y) < 1e-3 and abs(st.u) < 1e-5  # [m], [m/s]: creeps at most
