"""The paper's mission (Sec. III, Figs. 3-4): across the rocky cloddy site to the target.

``simulate_traverse`` plans a safe path around the known rocks (``planner``), follows it with
the paper's guidance and speed control (``control``), integrates the rover on the site's ground
(``vehicle``, wheel forces of ``terramechanics``), and samples the proprioception
(``sensors``); the truth and the sensor streams come back apart in a ``TraverseResult``.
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
from .vehicle import HeightfieldGround, Vehicle

log = logging.getLogger(__name__)
Array = NDArray[np.float64]
STOP_SPEED_M_S = 1e-4  # the run ends once the rover has arrived and rolls slower than this


@dataclass(frozen=True)
class TraverseResult:
    """The simulated traverse: truth, proprioception and the summary figures."""

    truth: Trajectory  # T_world_base every truth_period_s, 3-D on the terrain
    speed_m_s: Array  # (N,) [m/s] true forward speed at the truth times
    slip: Array  # (N, 6) longitudinal slip per wheel (Eq. 5)
    odometry: tuple[OdometryStep, ...]  # wheel odometry + IMU yaw every odometry.period_s
    summary: dict  # final_position_m, final_speed_m_s, min_clearance_m, sim_time_s, wall_time_s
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
    it draws only the sensor noise).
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
    for k in range(1, int(math.ceil(dyn.max_time_s / dt)) + 1):
        v_ref, rim, rims = _drive(guide, ctl, veh, st, dt, dyn.wheel_speed_policy)
        rec.step(st, rims, dt)
        if k % every == 0:
            rec.sample(veh, st, v_ref)
            if bar is not None and k % (500 * every) == 0:
                bar.update(int(500 * every * dt))
        if guide.arrived and abs(st.u) < STOP_SPEED_M_S and rim == 0.0:
            break
    if bar is not None:
        bar.close()
    if not guide.arrived:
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
    summary = _summary(st, truth, clear, ms.target_m, guide.arrived, len(wp), t_wall)
    speed, slip, vref = np.array(rec.speed), np.array(rec.slip), np.array(rec.vref)
    return TraverseResult(truth, speed, slip, odo, summary, vref, wp)
