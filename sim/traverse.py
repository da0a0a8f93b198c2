"""The paper's mission (Sec. III, Figs. 3-4): across the rocky cloddy site to the target.

``simulate_traverse`` plans a safe path around the known rocks (``planner``), follows it with
the paper's guidance and speed control (``control``), integrates the rover on the site's ground
(``vehicle``, wheel forces of ``terramechanics``) through the stepping interface
(``stepping.RoverStepper``: one advance to the end; a closed loop advances it epoch by epoch),
and samples the proprioception (``sensors``); the truth and the sensor streams come back apart
in a ``TraverseResult`` (``traverse_result``, shared with the closed loop).

The run ends at the target, at ``dynamics.max_time_s``, or once the rover is immobilised (the
slope study's verdict, ``vehicle.ImmobilityWatch``: mean slip >= 0.95 or no forward speed for
60 s while driven). The summary's ``steady_slip`` is the slope study's steady uphill slip
measured on the traverse (``steady_slip``), so the two can be compared.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.config import Scenario
from roverslam.datasets.records import OdometryStep, Site, Trajectory

from .planner import plan_route
from .sensors import odometry_stream, roll_pitch
from .stepping import RoverStepper

Array = NDArray[np.float64]
STEADY_AFTER_S = 300.0  # [s] start transient left out of the steady slip (as sim/slope.py)


@dataclass(frozen=True)
class TraverseResult:
    """The simulated traverse: truth, proprioception and the summary figures."""

    truth: Trajectory  # T_world_base every truth_period_s, 3-D on the terrain
    speed_m_s: Array  # (N,) [m/s] true forward speed at the truth times
    slip: Array  # (N, 6) longitudinal slip per wheel (Eq. 5)
    odometry: tuple[OdometryStep, ...]  # wheel odometry + IMU yaw every odometry.period_s
    summary: dict  # final_position_m, ..., sim_time_s, wall_time_s, immobilized, steady_slip
    speed_ref_m_s: Array = field(default_factory=lambda: np.zeros(0))  # (N,) commanded speed
    waypoints: Array = field(default_factory=lambda: np.zeros((0, 2)))  # (M, 2) planned legs


def footprint_clearance(planar: Array, half_extent: Array, centres: Array, radii: Array) -> Array:
    """(N,) [m] gap between the rover's footprint rectangle and the nearest rock circle at each
    planar pose (x, y, yaw); negative where they overlap."""
    out = np.full(len(planar), np.inf)
    if len(radii) == 0:
        return out
    for k0 in range(0, len(planar), 4096):
        p = planar[k0 : k0 + 4096]
        d = centres[None, :, :] - p[:, None, :2]  # (n, K, 2)
        c, s = np.cos(p[:, 2])[:, None], np.sin(p[:, 2])[:, None]
        lx = np.abs(c * d[..., 0] + s * d[..., 1]) - half_extent[0]
        ly = np.abs(-s * d[..., 0] + c * d[..., 1]) - half_extent[1]
        dist = np.hypot(np.maximum(lx, 0.0), np.maximum(ly, 0.0)) + np.minimum(
            np.maximum(lx, ly), 0.0
        )
        out[k0 : k0 + 4096] = (dist - radii[None, :]).min(axis=1)
    return out


def steady_slip(
    times: Array, slip: Array, speed_ref: Array, v_c: float, immobilized: bool
) -> float | None:
    """The traverse's steady slip: the median over the samples from ``STEADY_AFTER_S`` on
    where the guidance commands the nominal speed ``v_c`` [m/s] (on the legs: no turn on the
    spot, not slowing down for the target) of the mean slip of the wheels (Eq. 5), as
    ``slope.steady_uphill_slip`` takes it on a plane; 1.0 when the rover was immobilised (the
    slope study's convention), None without such samples. ``times`` (N,) [s], ``slip`` (N, n),
    ``speed_ref`` (N,) [m/s]."""
    if immobilized:
        return 1.0
    cruise = (times >= STEADY_AFTER_S) & (speed_ref >= v_c * (1.0 - 1e-9))
    if not cruise.any():
        return None
    return float(np.median(slip[cruise].mean(axis=1)))


def _summary(st, truth: Trajectory, clear: Array, target, arrived: bool, n_wp: int, t_wall):
    final = np.array([st.x, st.y])
    summary = {
        "final_position_m": final.tolist(),
        "final_error_to_target_m": float(np.hypot(*(final - np.array(target)))),
        "final_speed_m_s": float(abs(st.u)),
        "min_clearance_m": float(clear.min()),
        "sim_time_s": float(st.t),
        "wall_time_s": time.perf_counter() - t_wall,
        "arrived": bool(arrived),
        "n_waypoints": int(n_wp),
        "path_length_m": float(np.sum(np.hypot(*np.diff(truth.positions_xyz[:, :2], axis=0).T))),
    }
    summary["real_time_factor"] = summary["sim_time_s"] / summary["wall_time_s"]
    return summary


def traverse_result(
    stepper: RoverStepper,
    site: Site,
    waypoints: Array,
    rng: np.random.Generator,
    t_wall: float,
) -> TraverseResult:
    """The ``TraverseResult`` of a closed ``stepper`` run (``RoverStepper.close`` called) on
    ``site``: the truth, the odometry drawn from its records with ``rng``, the clearance to the
    rocks and the summary. ``waypoints`` (M, 2) [m] is the route reported (the plan the run
    started from); ``t_wall`` the ``time.perf_counter()`` at the run's start."""
    scenario, rec, st = stepper.scenario, stepper.record, stepper.state
    truth = Trajectory(np.array(rec.tt), np.array(rec.T))
    att = (truth.times, *roll_pitch(truth.poses))
    odo = odometry_stream(
        np.array(rec.times), np.array(rec.dist), np.array(rec.yaw), scenario.sensors, rng,
        attitude=att,
    )  # fmt: skip
    planar = np.column_stack(
        [truth.positions_xyz[:, :2], np.array([math.atan2(P[1, 0], P[0, 0]) for P in truth.poses])]
    )
    centres, radii = site.rock_centres[:, :2], site.rock_radii
    clear = footprint_clearance(planar, stepper.vehicle.half_extent, centres, radii)
    speed, slip, vref = np.array(rec.speed), np.array(rec.slip), np.array(rec.vref)
    target = scenario.mission.target_m
    summary = _summary(st, truth, clear, target, stepper.arrived, len(waypoints), t_wall)
    summary["immobilized"] = stepper.immobilized
    summary["steady_slip"] = steady_slip(truth.times, slip, vref, stepper.v_c, stepper.immobilized)
    return TraverseResult(truth, speed, slip, odo, summary, vref, waypoints)


def simulate_traverse(
    scenario: Scenario,
    site: Site,
    *,
    seed: int | None = None,
    truth_period_s: float = 1.0,
    progress: bool = False,
) -> TraverseResult:
    """Drive the scenario's rover from ``mission.start_m`` to ``mission.target_m`` on ``site``:
    one plan on the known rocks (``planner.plan_route``), one ``RoverStepper.advance`` to the
    end under its guidance.

    Deterministic for a given scenario, site and seed (``seed`` defaults to ``scenario.seed``;
    it draws only the sensor noise). Stops early, with ``summary["immobilized"]`` true, once
    the rover is immobilised (``vehicle.ImmobilityWatch``). Raises ConfigError when
    ``truth_period_s`` is not a multiple of ``dynamics.dt_s`` or no rock-free path exists.
    """
    t_wall = time.perf_counter()
    rng = np.random.default_rng(np.random.SeedSequence(scenario.seed if seed is None else seed))
    stepper = RoverStepper(scenario, site, truth_period_s=truth_period_s, progress=progress)
    dyn = scenario.dynamics
    centres, radii = site.rock_centres[:, :2], site.rock_radii
    wp = plan_route(scenario.mission, centres, radii, stepper.inflate_m, dyn.planner_resolution_m)
    stepper.advance(stepper.guidance(wp))
    stepper.close()
    return traverse_result(stepper, site, wp, rng, t_wall)
