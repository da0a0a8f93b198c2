"""Slip prediction: the rover's steady slip against slope angle on a soil, as a table.

The mean is the steady longitudinal slip of the rover driving straight at v_c on a uniform
plane (``slope.steady_uphill_slip``, the ``roverslam slope --steer 0`` experiment: the
paper's Sec. II.B terramechanics, Fig. 2), uphill for positive angles and head-on downhill
for negative ones (braking slip, negative), on a grid of angles; 1.0 where the rover is
immobilised. ``immobile_rad`` is the smallest uphill angle at which it stalls, found by
bisection between the grid's last climbable and first stalled angles.

The spread is what the table cannot know at an angle it is asked about, two parts in
quadrature (``_spread``):

- the angle's own error: the table is read at a sensed slope (the IMU's pitch), which errs by
  ``tilt_sigma_deg``; the slip then spreads by Var[s(theta + e)], e ~ N(0, tilt_sigma^2),
  taken by Gauss-Hermite quadrature on the interpolated mean (it grows where the curve is
  steep, near immobilisation);
- ``floor_sigma``: the slip's variation the steady plane model leaves out (the start and the
  turns' transients, the relief under the six wheels, rocks), a constant.

A table is computed once per soil, vehicle and parameters and memoised (``slip_table``); a
query is an interpolation (``datasets.slip_table.SlipTable.lookup``), never a simulation.
"""

from __future__ import annotations

import json
import math

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.config import Scenario
from roverslam.datasets.slip_table import SlipTable

from .slope import run_slope, steady_uphill_slip

Array = NDArray[np.float64]
GRID_DEG = tuple(float(a) for a in np.arange(-30.0, 30.0 + 1e-9, 2.0))  # [deg] the default grid
REFINE_DEG = 0.5  # [deg] grid step from the last climbable grid angle to the stall
IMMOBILE_TOL_DEG = 0.1  # [deg] the bisection's tolerance on the immobilisation angle
STALLED = 1.0  # the slip of an immobilised rover (the wheels turn, the rover stands)
_CACHE: dict[tuple, SlipTable] = {}  # slip_table's, per models and parameters
_HERMITE = np.polynomial.hermite_e.hermegauss(7)  # nodes and weights for a standard normal


def steady_slip(scenario: Scenario, soil: str, slope_deg: float, dt_s: float = 2.0) -> float:
    """Steady slip of the rover driving straight at v_c on a plane of ``slope_deg`` [deg]
    (uphill > 0: ``slope.steady_uphill_slip``; downhill < 0: head-on down the slope, median
    over 300-600 s, braking slip < 0); ``STALLED`` when immobilised."""
    if slope_deg >= 0.0:
        return float(steady_uphill_slip(scenario, soil, slope_deg, dt_s=dt_s))
    run = run_slope(
        scenario,
        soil,
        -slope_deg,
        steer_deg=0.0,
        heading_deg=-90.0,  # head-on down the slope (it rises towards +y)
        duration_s=600.0,
        dt_s=dt_s,
        _steady=False,
    )
    if run.summary["immobilized"]:
        return STALLED
    return float(np.median(run.slip[run.t >= 300.0]))


def immobilisation_angle(
    scenario: Scenario,
    soil: str,
    ok_deg: float,
    stuck_deg: float,
    tol_deg: float = IMMOBILE_TOL_DEG,
) -> float:
    """[deg] the smallest angle in (``ok_deg``, ``stuck_deg``] at which the rover stalls,
    by bisection to ``tol_deg`` (the rover climbs ``ok_deg`` and stalls at ``stuck_deg``)."""
    while stuck_deg - ok_deg > tol_deg:
        mid = 0.5 * (ok_deg + stuck_deg)
        if steady_slip(scenario, soil, mid) >= STALLED:
            stuck_deg = mid
        else:
            ok_deg = mid
    return stuck_deg


def _refine(
    scenario: Scenario, soil: str, grid: Array, mean: Array, ok_deg: float, immobile_deg: float
) -> tuple[Array, Array]:
    """The grid with the steep end of the curve resolved: angles every ``REFINE_DEG`` from
    ``ok_deg`` to just below ``immobile_deg`` (the bisection's tolerance), and the stall."""
    last_ok = immobile_deg - IMMOBILE_TOL_DEG
    extra = [*np.arange(ok_deg + REFINE_DEG, last_ok - 1e-9, REFINE_DEG), last_ok, immobile_deg]
    extra = [a for a in extra if not np.any(np.isclose(grid, a, atol=1e-9))]
    vals = [steady_slip(scenario, soil, a) if a < immobile_deg else STALLED for a in extra]
    g = np.concatenate([grid, extra])
    order = np.argsort(g, kind="stable")
    return g[order], np.concatenate([mean, vals])[order]


def _spread(grid_deg: Array, mean: Array, tilt_sigma_deg: float, floor_sigma: float) -> Array:
    """(K,) spread of the slip at each grid angle: the floor and Var[s(theta + e)] in
    quadrature, e ~ N(0, tilt_sigma^2) (7-point Gauss-Hermite on the interpolated mean)."""
    nodes, weights = _HERMITE
    weights = weights / weights.sum()
    at = grid_deg[:, None] + tilt_sigma_deg * nodes[None, :]
    s = np.interp(at, grid_deg, mean)
    m = s @ weights
    var = np.maximum((s - m[:, None]) ** 2 @ weights, 0.0)
    return np.sqrt(floor_sigma**2 + var)


def build_slip_table(
    scenario: Scenario,
    soil: str | None = None,
    *,
    grid_deg: tuple[float, ...] = GRID_DEG,
    tilt_sigma_deg: float = 0.2,
    floor_sigma: float = 0.03,
) -> SlipTable:
    """The slip table of the scenario's rover on ``soil`` (default: the site's) over
    ``grid_deg`` [deg] (increasing; uphill > 0), with the spread of the module docstring.
    One steady run per grid angle and a bisection for the immobilisation
    angle; use ``slip_table`` for the memoised one."""
    soil = scenario.soil_name(soil or scenario.site.soil, "soil")
    grid = np.asarray(grid_deg, dtype=np.float64)
    if grid.ndim != 1 or len(grid) < 2 or np.any(np.diff(grid) <= 0.0):
        raise ValueError("grid_deg must increase strictly, at least two angles")
    mean = np.array([steady_slip(scenario, soil, a) for a in grid])
    stalled = np.flatnonzero((mean >= STALLED) & (grid > 0.0))
    immobile = math.inf
    if len(stalled):
        k = int(stalled[0])
        ok = float(grid[k - 1]) if k > 0 and grid[k - 1] >= 0.0 else 0.0
        immobile = immobilisation_angle(scenario, soil, ok, float(grid[k]))
        mean[k:][grid[k:] > 0.0] = STALLED  # past the first stall it stalls on steeper too
        grid, mean = _refine(scenario, soil, grid, mean, ok, immobile)
    std = _spread(grid, mean, tilt_sigma_deg, floor_sigma)
    return SlipTable(
        slope_rad=np.deg2rad(grid),
        mean=mean,
        std=std,
        immobile_rad=math.radians(immobile) if math.isfinite(immobile) else math.inf,
        soil=soil,
        source="steady slip on a plane at v_c (sim/slope.py), Gauss-Hermite tilt spread",
        meta={"tilt_sigma_deg": tilt_sigma_deg, "floor_sigma": floor_sigma},
    )


def slip_table(
    scenario: Scenario,
    soil: str | None = None,
    *,
    grid_deg: tuple[float, ...] = GRID_DEG,
    tilt_sigma_deg: float = 0.2,
    floor_sigma: float = 0.03,
) -> SlipTable:
    """``build_slip_table``, computed once per soil, vehicle, dynamics and parameters in a
    process (memoised on their values, not on the scenario object)."""
    soil = scenario.soil_name(soil or scenario.site.soil, "soil")
    models = {
        "soil": scenario.soils[soil].model_dump(mode="json"),
        "rover": scenario.rover.model_dump(mode="json"),
        "dynamics": scenario.dynamics.model_dump(mode="json"),
        "planet": scenario.planet.model_dump(mode="json"),
    }
    key = (json.dumps(models, sort_keys=True), tuple(grid_deg), tilt_sigma_deg, floor_sigma)
    if key not in _CACHE:
        _CACHE[key] = build_slip_table(
            scenario,
            soil,
            grid_deg=grid_deg,
            tilt_sigma_deg=tilt_sigma_deg,
            floor_sigma=floor_sigma,
        )
    return _CACHE[key]


def memoised_tables() -> dict[tuple, SlipTable]:
    """A copy of ``slip_table``'s memo of this process, to hand to another (``remember_tables``)."""
    return dict(_CACHE)


def remember_tables(tables: dict[tuple, SlipTable]) -> None:
    """``slip_table``'s memo extended with ``tables`` (``memoised_tables`` of another process:
    the same models and parameters give the same table, bit for bit)."""
    _CACHE.update(tables)
