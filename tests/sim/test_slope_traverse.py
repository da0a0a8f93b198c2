"""One answer for the 21 deg drift slope: the traverse and the slope study agree on the steady
slip, and the site's relief is what stalls the traverse where the plane climbs."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from roverslam.datasets.config import Scenario, load_scenario
from roverslam.sim.slope import run_slope, steady_uphill_slip
from roverslam.sim.terrain import build_site
from roverslam.sim.traverse import simulate_traverse, steady_slip
from roverslam.sim.vehicle import IMMOBILE_SLIP, ImmobilityWatch

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "slope21_drift.yaml"
SLIP_ATOL = 0.05  # [-] traverse vs slope study, same rover, soil, slope and speed command


@pytest.fixture(scope="module")
def smooth() -> Scenario:
    return load_scenario(SCENARIO)


@pytest.fixture(scope="module")
def rough(smooth: Scenario) -> Scenario:
    # the scenario on the default relief (0.1 m rms fractal heights)
    site = smooth.site.model_copy(update={"roughness_m": Scenario().site.roughness_m})
    return smooth.model_copy(update={"site": site})


def test_the_scenario_climbs_at_the_slope_studys_steady_slip(smooth: Scenario) -> None:
    res = simulate_traverse(smooth, build_site(smooth))
    s = res.summary
    assert s["arrived"] and not s["immobilized"]
    plane = steady_uphill_slip(smooth, smooth.site.soil, smooth.site.slope_deg)
    assert s["steady_slip"] == pytest.approx(plane, abs=SLIP_ATOL)
    # paper Fig. 2(b): 0.71 on the 21 deg drift slope (the tests' +-0.08 of test_vehicle.py)
    assert s["steady_slip"] == pytest.approx(0.71, abs=0.08)


def test_relief_past_the_climbing_limit_is_what_stalls_the_traverse(rough: Scenario) -> None:
    res = simulate_traverse(rough, build_site(rough))
    s = res.summary
    assert s["immobilized"] and not s["arrived"] and s["steady_slip"] == 1.0
    assert s["sim_time_s"] < 300.0  # [s] stopped early, not at max_time_s
    assert res.slip[-60:].mean() >= IMMOBILE_SLIP
    # the contact plane under the stalled rover is steeper than the nominal slope, and the
    # slope study on a plane of that tilt is immobilised too: the same physics, another slope
    n = res.truth.poses[-1][:3, 2]
    tilt_deg = math.degrees(math.acos(n[2]))
    assert tilt_deg > rough.site.slope_deg + 0.5
    plane = run_slope(rough, "drift", tilt_deg, steer_deg=0.0, duration_s=600.0, _steady=False)
    assert plane.summary["immobilized"]


def _state(u: float, slip: float) -> SimpleNamespace:
    return SimpleNamespace(u=u, slip=np.full(6, slip))


def test_immobility_watch_needs_an_unbroken_window_while_driven() -> None:
    watch = ImmobilityWatch(window_s=60.0)
    assert not any(watch.update(_state(0.01, 0.96), 1.0) for _ in range(59))
    assert not watch.update(_state(0.01, 0.90), 1.0)  # a break resets the count
    assert not any(watch.update(_state(-0.001, 0.5), 1.0) for _ in range(59))  # sliding back
    assert not watch.update(_state(0.0, 1.0), 1.0, driving=False)  # a turn on the spot
    assert not any(watch.update(_state(0.0, 1.0), 1.0) for _ in range(59))
    assert watch.update(_state(0.0, 1.0), 1.0)


def test_steady_slip_takes_the_cruise_after_the_transient() -> None:
    v_c = 40.0 / 3600.0
    t = np.arange(0.0, 1000.0)
    slip = np.full((len(t), 6), 0.5)
    slip[t < 300.0] = 0.9  # the start transient
    vref = np.full(len(t), v_c)
    vref[t > 800.0] = 0.5 * v_c  # slowing down for the target
    slip[t > 800.0] = 0.1
    assert steady_slip(t, slip, vref, v_c, immobilized=False) == pytest.approx(0.5)
    assert steady_slip(t, slip, vref, v_c, immobilized=True) == 1.0
    assert steady_slip(t[:300], slip[:300], vref[:300], v_c, immobilized=False) is None
