"""The paper's mission (Sec. III, Figs. 3-4): across the rocky cloddy site to the target.

``simulate_traverse`` plans a safe path around the known rocks (``planner``), follows it with
the paper's guidance and speed control (``control``), integrates the rover on the site's ground
(``vehicle``, wheel forces of ``terramechanics``), and samples the proprioception
(``sensors``); the truth and the sensor streams come back apart in a ``TraverseResult``.

The run ends at the target, at ``dynamics.max_time_s``, or once the rover is immobilised (the
slope study's verdict, ``vehicle.ImmobilityWatch``: mean slip >= 0.95 or no forward speed for
60 s while driven). The summary's ``steady_slip`` is the slope study's steady uphill slip
measured on the traverse (``steady_slip``), so the two can be compared.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.config import Scenario
from roverslam.datasets.errors import ConfigError
from roverslam.datasets.records import OdometryStep, Site, Trajectory

from .control import (
    M_PER_H,
    Guidance,
    SpeedController,
    point_turn,
    steer_pattern,
    wheel_rim_speeds,
)
from .planner import plan_route
from .sensors import odometry_stream, roll_pitch
from .vehicle import HeightfieldGround, ImmobilityWatch, Vehicle

log = logging.getLogger(__name__)
Array = NDArray[np.float64]
STOP_SPEED_M_S = 1e-4  # the run ends once the rover has arrived and rolls slower than this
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


class _Record:
    """What a traverse keeps: the truth every ``every`` steps, the dense wheel distance and
    heading of every step (the odometry is sampled from them afterwards)."""

    def __init__(self, veh: Vehicle, st, v0: float) -> None:
        self.T, self.speed, self.slip, self.vref = [veh.pose(st)], [st.u], [st.slip.copy()], [v0]
        self.tt, self.times, self.dist, self.yaw = [0.0], [0.0], [0.0], [st.yaw]

    def step(self, st, rims: Array, dt: float) -> None:
        self.times.append(st.t)
        self.dist.append(self.dist[-1] + float(rims.mean()) * dt)
        self.yaw.append(st.yaw)

    def sample(self, veh: Vehicle, st, v_ref: float) -> None:
        self.T.append(veh.pose(st))
        self.speed.append(st.u)
        self.slip.append(st.slip.copy())
        self.vref.append(v_ref)
        self.tt.append(st.t)


def _drive(guide: Guidance, ctl: SpeedController, veh: Vehicle, st, dt: float, policy: str):
    """One control step: guidance, then a turn on the spot or speed control with steering;
    advances ``st`` and returns (v_ref, rim speed command, wheel rim speeds)."""
    v_ref, delta = guide.command(st.x, st.y, st.yaw)
    if guide.turn_rate != 0.0:
        steer, rims = point_turn(guide.turn_rate, veh.layout)
        rim = float(np.abs(rims).max())
        ctl.e_prev = None
    else:
        rim = ctl.update(st.u, v_ref, dt, stop=guide.arrived)
        rims = wheel_rim_speeds(rim, delta, veh.layout, policy)
        steer = steer_pattern(delta, veh.layout)
    veh.step(st, rims, steer, dt)
    return v_ref, rim, rims


def _truth_every(truth_period_s: float, dt: float) -> int:
    """Steps between truth samples; ConfigError unless ``truth_period_s`` is a multiple of dt."""
    every = max(1, int(round(truth_period_s / dt)))
    if abs(every * dt - truth_period_s) > 1e-9 * truth_period_s:
        raise ConfigError(
            f"truth_period_s: {truth_period_s} s is not a multiple of dynamics.dt_s = {dt} s"
        )
    return every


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


def simulate_traverse(
    scenario: Scenario,
    site: Site,
    *,
    seed: int | None = None,
    truth_period_s: float = 1.0,
    progress: bool = False,
) -> TraverseResult:
    """Drive the scenario's rover from ``mission.start_m`` to ``mission.target_m`` on ``site``.

    Deterministic for a given scenario, site and seed (``seed`` defaults to ``scenario.seed``;
    it draws only the sensor noise). Stops early, with ``summary["immobilized"]`` true, once
    the rover is immobilised (``vehicle.ImmobilityWatch``).
    """
    t_wall = time.perf_counter()
    dyn, ms, rv = scenario.dynamics, scenario.mission, scenario.rover
    rng = np.random.default_rng(np.random.SeedSequence(scenario.seed if seed is None else seed))
    veh = Vehicle(scenario, HeightfieldGround(site.heightfield))
    centres, radii = site.rock_centres[:, :2], site.rock_radii
    inflate = float(np.hypot(*veh.half_extent)) + dyn.planner_clearance_m
    wp = plan_route(ms, centres, radii, inflate, dyn.planner_resolution_m)
    v_c, v0 = rv.v_c_m_per_h * M_PER_H, ms.v0_m_per_h * M_PER_H
    guide = Guidance(wp, dyn, v_c, ms.approach_radius_m)
    ctl = SpeedController(dyn, rv.v_max_m_per_h * M_PER_H, v0)
    st = veh.initial_state(ms.start_m[0], ms.start_m[1], math.radians(ms.start_heading_deg), v0)
    dt = dyn.dt_s
    every = _truth_every(truth_period_s, dt)
    rec = _Record(veh, st, v0)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=int(dyn.max_time_s), unit="s", desc="traverse", leave=False, mininterval=1.0
        )
    v_ref = v0
    watch = ImmobilityWatch()
    immobilized = False
    for k in range(1, int(math.ceil(dyn.max_time_s / dt)) + 1):
        v_ref, rim, rims = _drive(guide, ctl, veh, st, dt, dyn.wheel_speed_policy)
        rec.step(st, rims, dt)
        if k % every == 0:
            rec.sample(veh, st, v_ref)
            if bar is not None and k % (500 * every) == 0:
                bar.update(int(500 * every * dt))
        if guide.arrived and abs(st.u) < STOP_SPEED_M_S and rim == 0.0:
            break
        if watch.update(st, dt, driving=guide.turn_rate == 0.0 and not guide.arrived):
            immobilized = True
            break
    if bar is not None:
        bar.close()
    if immobilized:
        log.warning(
            "traverse: immobilised at (%.2f, %.2f) m after %.0f s (mean slip %.3f)",
            st.x, st.y, st.t, float(st.slip.mean()),
        )  # fmt: skip
    elif not guide.arrived:
        log.warning("traverse: not at the target after %.0f s", st.t)
    if rec.tt[-1] != st.t:  # keep the final state in the truth
        rec.sample(veh, st, v_ref)
    truth = Trajectory(np.array(rec.tt), np.array(rec.T))
    att = (truth.times, *roll_pitch(truth.poses))
    odo = odometry_stream(
        np.array(rec.times), np.array(rec.dist), np.array(rec.yaw), scenario.sensors, rng,
        attitude=att,
    )  # fmt: skip
    planar = np.column_stack(
        [truth.positions_xyz[:, :2], np.array([math.atan2(P[1, 0], P[0, 0]) for P in truth.poses])]
    )
    clear = footprint_clearance(planar, veh.half_extent, centres, radii)
    speed, slip, vref = np.array(rec.speed), np.array(rec.slip), np.array(rec.vref)
    summary = _summary(st, truth, clear, ms.target_m, guide.arrived, len(wp), t_wall)
    summary["immobilized"] = immobilized
    summary["steady_slip"] = steady_slip(truth.times, slip, vref, v_c, immobilized)
    return TraverseResult(truth, speed, slip, odo, summary, vref, wp)
