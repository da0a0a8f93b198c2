"""Wheel-soil forces (paper Eqs. 1-5) against closed forms and physical invariants."""

from __future__ import annotations

import numpy as np
import pytest
from roverslam.datasets.config import Scenario
from roverslam.sim.terramechanics import (
    MODE_TYRE_RIGID,
    MODEL_FLEXIBLE,
    MODEL_RIGID,
    bekker_rigid_sinkage,
    drawbar_curve,
    flexible_contact,
    rigid_contact,
    soil_array,
    tyre_rigid_contact,
    wheel_array,
    wheel_force,
    wong_compaction_resistance,
)
from scipy.optimize import brentq

SC = Scenario()
G = SC.planet.gravity_m_s2
WHEEL = wheel_array(SC.rover)
W0 = SC.rover.mass_kg * G / 6.0  # [N] one wheel on level ground


@pytest.mark.parametrize("load_N", [60.0, 191.7, 400.0])
def test_bekker_closed_form_rigid_sinkage(load_N: float) -> None:
    # Bekker (1969): z_0 = (3W / ((3-n) b k sqrt(2R)))^(2/(2n+1)) for the pressure
    # sigma = k z^n on the front arc and no shear; integrate that arc exactly instead.
    soil = soil_array(SC.soils["cloddy"])
    soil[0], soil[1] = 0.0, 0.0  # no shear: c = 0, tan(phi) = 0
    k = soil[3] / WHEEL[1] + soil[4]

    def excess(z: float) -> float:
        wheel = WHEEL.copy()
        wheel[2] = k * z ** soil[2]  # the pressure at the bottom for sinkage z
        return flexible_contact(0.0, 0.0, 0.0, soil, wheel, G)[0] - load_N

    z = brentq(excess, 1e-5, 0.1, xtol=1e-12)
    # the parabola of Bekker's derivation departs from the circle as z / R grows
    # (3 % at z / R = 0.2, 4 % at z / R = 0.37)
    assert z == pytest.approx(bekker_rigid_sinkage(load_N, soil, WHEEL), rel=0.05)


@pytest.mark.parametrize("soil", ["cloddy", "mixed", "drift"])
def test_wong_closed_form_compaction_resistance(soil: str) -> None:
    # Wong (2010) Eq. 6.40, elastic mode: R_c = b p_gr^((n+1)/n) / ((n+1) k^(1/n)); at zero slip
    # the shear vanishes (j = s l), so the drawbar pull is exactly -R_c
    s = soil_array(SC.soils[soil])
    Rc = wong_compaction_resistance(s, WHEEL)
    assert Rc == pytest.approx(0.12 * 14600.0**2 / (2 * (1400 / 0.12 + 820000)), rel=1e-12)
    Fx, Fy, Mz, sink, th, mode = wheel_force(W0, 0.0, 0.0, s, WHEEL, G, 0, 0.3)
    assert mode == MODEL_FLEXIBLE  # p_gr = 14.6 kPa is below Wong's critical pressure here
    assert -Fx == pytest.approx(Rc, rel=1e-8)
    assert Fy == 0.0 and Mz == 0.0


@pytest.mark.parametrize("model", [MODEL_FLEXIBLE, MODEL_RIGID])
@pytest.mark.parametrize("slip", [-0.5, 0.0, 0.3, 0.9])
@pytest.mark.parametrize("tanb", [0.0, 0.2])
def test_vertical_equilibrium_fz_equals_load(model: int, slip: float, tanb: float) -> None:
    s = soil_array(SC.soils["mixed"])
    for W in (40.0, W0, 350.0):
        *_, th, mode = wheel_force(W, slip, tanb, s, WHEEL, G, model, 0.3)
        # Wong: a light flexible tyre stays below the critical pressure and rolls undeformed
        light = MODE_TYRE_RIGID if W == 40.0 else MODEL_FLEXIBLE
        assert mode == (MODEL_RIGID if model == MODEL_RIGID else light)
        contact = {
            MODEL_FLEXIBLE: flexible_contact,
            MODEL_RIGID: rigid_contact,
            MODE_TYRE_RIGID: tyre_rigid_contact,
        }[mode]
        assert contact(th, slip, tanb, s, WHEEL, G)[0] == pytest.approx(W, rel=1e-7)  # Eq. (1)


@pytest.mark.parametrize("soil", ["cloddy", "mixed", "drift"])
@pytest.mark.parametrize("model", ["flexible", "rigid"])
def test_drawbar_pull_monotone_in_slip(soil: str, model: str) -> None:
    # the rigid wheel's slip sinkage (Wong-Reece theta_m) flattens its curve past s ~ 0.8
    slips = np.linspace(-0.6, 0.95 if model == "flexible" else 0.6, 40)
    dp, sink = drawbar_curve(soil_array(SC.soils[soil]), WHEEL, W0, G, slips, model)
    assert np.all(np.diff(dp) > 0.0)
    assert dp[0] < 0.0 < dp[-1] or model == "rigid"
    assert np.all(sink > 0.0)


def test_rigid_wheel_is_weaker_than_flexible_on_table_ii_drift() -> None:
    # Table II with the rigid wheel: deep sinkage and large compaction resistance
    s = soil_array(SC.soils["drift"])
    slips = np.array([0.3])
    dp_r, z_r = drawbar_curve(s, WHEEL, W0, G, slips, "rigid")
    dp_f, z_f = drawbar_curve(s, WHEEL, W0, G, slips, "flexible")
    assert dp_r[0] < 0.1 < dp_f[0]
    assert z_r[0] > z_f[0]


def test_lateral_force_opposes_the_slip_angle_and_is_odd() -> None:
    s = soil_array(SC.soils["cloddy"])
    left = wheel_force(W0, 0.2, 0.1, s, WHEEL, G, 0, 0.3)
    right = wheel_force(W0, 0.2, -0.1, s, WHEEL, G, 0, 0.3)
    assert left[1] < 0.0
    assert right[1] == pytest.approx(-left[1], rel=1e-9)
    assert right[0] == pytest.approx(left[0], rel=1e-9)


def test_shear_strength_orders_the_soils() -> None:
    # at 21 deg (DP/W = tan 21 = 0.38) cloddy grips best, drift least (Table II: phi 37 > 26.4)
    slips = np.array([0.5])
    dps = [
        drawbar_curve(soil_array(SC.soils[n]), WHEEL, W0, G, slips)[0][0]
        for n in ("cloddy", "mixed", "drift")
    ]
    assert dps[0] > dps[1] > dps[2]


@pytest.mark.parametrize("slip", [0.0, 0.4])
def test_tyre_modes_meet_continuously_at_the_critical_pressure(slip: float) -> None:
    # Wong (2010): at the critical load the elastic tyre's flat section shrinks to nothing
    s = soil_array(SC.soils["mixed"])
    W_cr = flexible_contact(0.0, slip, 0.0, s, WHEEL, G)[0]
    above = wheel_force(W_cr * (1 + 1e-6), slip, 0.0, s, WHEEL, G, MODEL_FLEXIBLE, 0.3)
    below = wheel_force(W_cr * (1 - 1e-6), slip, 0.0, s, WHEEL, G, MODEL_FLEXIBLE, 0.3)
    assert above[5] == MODEL_FLEXIBLE and below[5] == MODE_TYRE_RIGID
    assert below[0] == pytest.approx(above[0], rel=1e-4, abs=1e-3)  # F_x [N]
    assert below[3] == pytest.approx(above[3], rel=1e-4)  # sinkage [m]


def test_batched_wheel_forces_match_one_wheel_at_a_time() -> None:
    # six wheels of two rovers (Monte Carlo) in one call
    from roverslam.sim.terramechanics import wheel_forces

    s = soil_array(SC.soils["drift"])
    rng = np.random.default_rng(0)
    W = rng.uniform(80.0, 300.0, 12)
    slip = rng.uniform(-0.5, 0.9, 12)
    tanb = rng.uniform(-0.2, 0.2, 12)
    guess = np.full(12, 0.3)
    out = wheel_forces(W, slip, tanb, s, WHEEL, G, 0, guess, np.zeros((12, 5)))
    for i in range(12):
        one = wheel_force(W[i], slip[i], tanb[i], s, WHEEL, G, 0, 0.3)
        assert np.allclose(out[i], one[:5], rtol=1e-7, atol=1e-9)
    assert np.array_equal(guess, out[:, 4])
