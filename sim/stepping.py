"""The simulator as a stepping interface: the rover advanced under the current commands.

``RoverStepper`` holds what a traverse carries from one control step to the next: the rover on
the site's ground (``vehicle.Vehicle``), its speed controller (``control.SpeedController``),
the immobility watch (``vehicle.ImmobilityWatch``) and the records (``StepRecord``: the truth
every ``truth_period_s``, the wheel distance and heading of every step, from which the
odometry is sampled afterwards). ``advance(guide, until_s)`` integrates it, one
``dynamics.dt_s`` step at a time, under the commands of a ``control.Guidance`` until a time (a
LIDAR epoch) or the end of the run: the rover arrived and stopped, immobilised, or at
``dynamics.max_time_s``. A caller may swap the guidance between calls (a replanned route);
the controller, the watch and the records go on.

The open-loop traverse (``traverse.simulate_traverse``) is one ``advance`` to the end under the
one plan; a closed loop calls it once per epoch. Splitting a run at any step boundary gives the
same bits as running it whole: the step counter, not a sum of times, decides where a call ends.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.config import Scenario
from roverslam.datasets.errors import ConfigError
from roverslam.datasets.records import Site

from .control import (
    M_PER_H,
    Guidance,
    SpeedController,
    point_turn,
    steer_pattern,
    wheel_rim_speeds,
)
from .planner import Clearance, swept_half_width
from .vehicle import HeightfieldGround, ImmobilityWatch, Vehicle, VehicleState

log = logging.getLogger(__name__)
Array = NDArray[np.float64]
STOP_SPEED_M_S = 1e-4  # the run ends once the rover has arrived and rolls slower than this
# what guidance steers on: (x [m], y [m], yaw [rad]) from the state (default: the true pose)
PoseSource = Callable[[VehicleState], tuple[float, float, float]]


class StepRecord:
    """What a traverse keeps: the truth every ``every`` steps (pose, speed, slip, speed
    command, time), the dense wheel distance and heading of every step."""

    def __init__(self, veh: Vehicle, st: VehicleState, v0: float) -> None:
        self.T, self.speed, self.slip, self.vref = [veh.pose(st)], [st.u], [st.slip.copy()], [v0]
        self.tt, self.times, self.dist, self.yaw = [0.0], [0.0], [0.0], [st.yaw]

    def step(self, st: VehicleState, rims: Array, dt: float) -> None:
        self.times.append(st.t)
        self.dist.append(self.dist[-1] + float(rims.mean()) * dt)
        self.yaw.append(st.yaw)

    def sample(self, veh: Vehicle, st: VehicleState, v_ref: float) -> None:
        self.T.append(veh.pose(st))
        self.speed.append(st.u)
        self.slip.append(st.slip.copy())
        self.vref.append(v_ref)
        self.tt.append(st.t)


def drive_step(
    guide: Guidance,
    ctl: SpeedController,
    veh: Vehicle,
    st: VehicleState,
    dt: float,
    policy: str,
    pose: PoseSource | None = None,
) -> tuple[float, float, Array]:
    """One control step: guidance at ``pose(st)`` (default the true planar pose), then a turn
    on the spot or speed control with steering; advances ``st`` by ``dt`` [s] and returns
    (v_ref [m/s], rim speed command [m/s], wheel rim speeds (n,) [m/s])."""
    x, y, yaw = (st.x, st.y, st.yaw) if pose is None else pose(st)
    v_ref, delta = guide.command(x, y, yaw)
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


def truth_every(truth_period_s: float, dt: float) -> int:
    """Steps between truth samples; ConfigError unless ``truth_period_s`` is a multiple of dt."""
    every = max(1, int(round(truth_period_s / dt)))
    if abs(every * dt - truth_period_s) > 1e-9 * truth_period_s:
        raise ConfigError(
            f"truth_period_s: {truth_period_s} s is not a multiple of dynamics.dt_s = {dt} s"
        )
    return every


class RoverStepper:
    """The scenario's rover on ``site``, at ``mission.start_m`` facing
    ``mission.start_heading_deg`` and rolling at ``mission.v0_m_per_h``, advanced by
    ``advance``. Deterministic: it draws no random numbers (the sensor noise is drawn from the
    records afterwards, ``traverse.traverse_result``). ``progress`` shows a tqdm bar of the
    simulated time. Raises ConfigError when ``truth_period_s`` is not a multiple of
    ``dynamics.dt_s``."""

    def __init__(
        self, scenario: Scenario, site: Site, *, truth_period_s: float = 1.0, progress: bool = False
    ) -> None:
        dyn, ms, rv = scenario.dynamics, scenario.mission, scenario.rover
        self.scenario = scenario
        self.dt = dyn.dt_s
        self.every = truth_every(truth_period_s, self.dt)
        self.n_steps = int(math.ceil(dyn.max_time_s / self.dt))  # the run's step limit
        self.vehicle = Vehicle(scenario, HeightfieldGround(site.heightfield))
        self.v_c = rv.v_c_m_per_h * M_PER_H  # [m/s] nominal speed
        v0 = ms.v0_m_per_h * M_PER_H
        self.controller = SpeedController(dyn, rv.v_max_m_per_h * M_PER_H, v0)
        yaw0 = math.radians(ms.start_heading_deg)
        self.state = self.vehicle.initial_state(ms.start_m[0], ms.start_m[1], yaw0, v0)
        self.record = StepRecord(self.vehicle, self.state, v0)
        self.watch = ImmobilityWatch()
        self.k = 0  # control steps taken
        self.v_ref = v0  # [m/s] the last speed reference
        self.arrived = False  # the guidance's verdict after the last step
        self.stopped = False  # arrived and at rest: the run is over
        self.immobilized = False
        self._bar = None
        if progress:
            from tqdm import tqdm

            self._bar = tqdm(
                total=int(dyn.max_time_s), unit="s", desc="traverse", leave=False, mininterval=1.0
            )

    @property
    def inflate_m(self) -> Clearance:
        """[m] what the planner grows each rock by: the footprint's half diagonal plus
        ``dynamics.planner_clearance_m``, and as its ``lateral_m`` the footprint's swept half
        width at the steering limit plus the same margin (sim/planner.py ``Clearance``)."""
        dyn, veh = self.scenario.dynamics, self.vehicle
        swept = swept_half_width(veh.half_extent, float(veh.layout[:, 0].max()),
                                 math.radians(dyn.steer_max_deg))  # fmt: skip
        disc = float(np.hypot(*veh.half_extent)) + dyn.planner_clearance_m
        return Clearance(disc, swept + dyn.planner_clearance_m)

    def guidance(self, waypoints: Array) -> Guidance:
        """The scenario's guidance along ``waypoints`` (M, 2) [m]."""
        sc = self.scenario
        return Guidance(waypoints, sc.dynamics, self.v_c, sc.mission.approach_radius_m)

    @property
    def t_s(self) -> float:
        """[s] simulated time."""
        return float(self.state.t)

    @property
    def planar(self) -> tuple[float, float, float]:
        """The true planar pose: x [m], y [m], yaw [rad] (unwrapped)."""
        return self.state.x, self.state.y, self.state.yaw

    @property
    def ended(self) -> bool:
        """The run is over: stopped at the target, immobilised or at the step limit."""
        return self.stopped or self.immobilized or self.k >= self.n_steps

    def advance(
        self, guide: Guidance, until_s: float = math.inf, *, pose: PoseSource | None = None
    ) -> bool:
        """Step under ``guide`` until the simulated time reaches ``until_s`` [s] (the first
        step boundary at or after it) or the run ends; returns ``ended``. ``pose`` is what the
        guidance steers on (default the true planar pose)."""
        if self.ended:
            return True
        k_end = self.n_steps
        if math.isfinite(until_s):
            k_end = min(k_end, int(math.ceil(until_s / self.dt - 1e-9)))
        dyn, st, rec = self.scenario.dynamics, self.state, self.record
        every, bar, dt = self.every, self._bar, self.dt
        while self.k < k_end:
            self.k += 1
            k = self.k
            self.v_ref, rim, rims = drive_step(
                guide, self.controller, self.vehicle, st, dt, dyn.wheel_speed_policy, pose
            )
            rec.step(st, rims, dt)
            if k % every == 0:
                rec.sample(self.vehicle, st, self.v_ref)
                if bar is not None and k % (500 * every) == 0:
                    bar.update(int(500 * every * dt))
            if guide.arrived and abs(st.u) < STOP_SPEED_M_S and rim == 0.0:
                self.stopped = True
                break
            if self.watch.update(st, dt, driving=guide.turn_rate == 0.0 and not guide.arrived):
                self.immobilized = True
                break
        self.arrived = guide.arrived
        return self.ended

    def close(self) -> None:
        """End the run: the bar closed, the final state kept in the truth, a warning when the
        rover is immobilised or short of the target."""
        st = self.state
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self.immobilized:
            log.warning(
                "traverse: immobilised at (%.2f, %.2f) m after %.0f s (mean slip %.3f)",
                st.x, st.y, st.t, float(st.slip.mean()),
            )  # fmt: skip
        elif not self.arrived:
            log.warning("traverse: not at the target after %.0f s", st.t)
        if self.record.tt[-1] != st.t:  # keep the final state in the truth
            self.record.sample(self.vehicle, st, self.v_ref)
