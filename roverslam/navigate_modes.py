"""The parts the closed loop swaps by mode (``roverslam navigate --map MAP --pose POSE``): what
the planner plans on, what the rover senses, and what guidance steers on.

- Maps. ``KnownMap`` (``--map known``): the scenario's rocks, the seed paper's "in this
  phase"; ``PerceivedMap`` (``--map perceived``): the rover's own hazard map
  (perception/hazard_map.py) from each epoch's scan, levelled with the IMU and placed with the
  pose the rover believes; it never reads the site's rock list (the truth stream). Its
  slope limit and slip costs come from the rover's slip table on the site's soil
  (``planner_slip_table``: the rover's own terramechanics, a model, not the site).
- Sensing (``Sensing``): the scan of each epoch rendered at the true pose (the simulator's
  side), the rocks extracted from it (perception/landmarks.py) levelled with the IMU's roll
  and pitch, and the epoch's odometry and IMU samples (sim/online_sensors.py).
- Poses. ``TruthPose`` (``--pose truth``); ``DeadReckoningPose`` (``--pose dr``, paper Eqs.
  6-7) and ``EkfPose`` (``--pose`` any EKF variant of the registry, its public
  predict/associate/update/augment ``EkfSlam.step`` driven one epoch at a time), and
  ``GraphPose`` (``--pose`` an iSAM2 variant: roverslam/navigate_graph.py). Between
  epochs guidance steers on the epoch's estimate moved on by the wheels' measured distance
  since then (less the slip the estimator expects) along the gyro's measured heading change
  (sim/online_sensors.py, the same sensors the estimator's samples come from): the dead
  reckoning an onboard navigator runs between LIDAR fixes. No truth reaches guidance.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict
from typing import Any

import numpy as np
from numpy.typing import NDArray

from roverslam.datasets.config import Scenario
from roverslam.datasets.errors import ConfigError
from roverslam.datasets.records import OdometryStep, Site
from roverslam.sim.planner import (
    box_distance,
    grid_space,
    legs_clear,
    legs_clear_grid,
    plan_on_grid,
    plan_through,
    pool_max,
)
from roverslam.sim.stepping import PoseSource, RoverStepper

log = logging.getLogger(__name__)
Array = NDArray[np.float64]
MAPS = ("known", "perceived")
MAP_MARGIN_M = 30.0  # [m] the perceived map's (and its planner's) reach beyond the mission's box
ODOMETRY_STREAM = 0x4F444F4D  # "ODOM": the spawn key of the loop's odometry noise
CHOICE_STREAM = 0x43484F49  # "CHOI": the EKF's random landmark choice
# dense fields (``PerceivedMap.lateral``): a metre between the swept half width's and the
# disc's clearance costs up to 1 + BAND_COST metres in the open (``grid_space`` ``band_m``)
BAND_COST = 4.0


def check_modes(map_: str, pose: str) -> None:
    """ConfigError unless ``map_`` is a map mode and ``pose`` is ``truth``, ``dr`` or an EKF
    variant with an incremental step here (the others named with why not)."""
    if map_ not in MAPS:
        raise ConfigError(f"--map {map_}: unknown; one of {', '.join(MAPS)}")
    pose_variant(pose)


def pose_variant(pose: str) -> tuple[str, Any]:
    """(name as run, options) of a ``--pose`` value: ``truth``, ``dr``, an EKF or an iSAM2
    variant (``ekf-all-fej`` -> ``ekf-all-fej-jcbb``); ConfigError for a variant without a step
    interface in the loop (LM, KISS-ICP, the LIDAR-odometry EKFs, plug-ins) or with the
    oracle association (the truth's ids stay out of the loop)."""
    if pose == "truth":
        return "truth", None
    from roverslam.variants import resolve_name, spec, split_variant

    name = resolve_name(pose, "jcbb")
    s = spec(name)
    if s.family == "dr":
        return name, None
    if s.family == "graph" and s.options.solver != "isam2":
        raise ConfigError(f"--pose {pose}: LM is a batch smoother (all epochs solved at once), "
                          "with no online pose to steer on; use an isam2 variant")  # fmt: skip
    if s.family not in ("ekf", "graph"):
        raise ConfigError(
            f"--pose {pose}: the {s.family} variants have no incremental step interface in the "
            "closed loop yet; use truth, dr, an EKF or an isam2 variant (`roverslam variants`)"
        )
    if getattr(s.options, "motion", None) is not None:
        raise ConfigError(f"--pose {pose}: the LIDAR-odometry EKFs need a KISS-ICP stream, "
                          "which the loop does not run yet")  # fmt: skip
    if split_variant(name)[1] == "oracle":
        raise ConfigError(f"--pose {pose}: the oracle association reads the truth's rock ids; "
                          "the loop runs nn or jcbb")  # fmt: skip
    return name, s.options


def mission_box(scenario: Scenario, margin_m: float = MAP_MARGIN_M) -> tuple[Array, Array]:
    """(lo, hi) (2,) [m] the box around the mission's start, via points and target, grown by
    ``margin_m``."""
    ms = scenario.mission
    pts = np.array([ms.start_m, *ms.via_m, ms.target_m], dtype=np.float64)
    return pts.min(axis=0) - margin_m, pts.max(axis=0) + margin_m


# --- maps ------------------------------------------------------------------------------------


class KnownMap:
    """The scenario's rocks grown by the rover's margin (``--map known``). ``lateral``: a
    plan found no path with the disc and took the swept half width (sim/planner.py
    ``Clearance``); from then on its routes are driven stop and turn (sim/control.py
    ``Guidance.corners``)."""

    name = "known"

    def __init__(self, site: Site, inflate_m: float, resolution_m: float) -> None:
        self.centres, self.radii = site.rock_centres[:, :2], site.rock_radii
        self.inflate, self.res = inflate_m, resolution_m
        self.grown = (self.centres, self.radii + inflate_m)
        self.lateral = False  # the disc found no path once: plans may take the swept width

    def update(self, sensed: Any, pose: Array) -> None:
        """The known map does not change."""

    def plan(self, p: Array, stops: list[Array], from_inside: bool) -> tuple[Array, list[int]]:
        args = (self.centres, self.radii, self.inflate, self.res)
        if not self.lateral and getattr(self.inflate, "lateral_m", None) is not None:
            try:
                return plan_through(p, stops, self.centres, self.radii, float(self.inflate),
                                    self.res, from_inside=from_inside)  # fmt: skip
            except ConfigError:
                self.lateral = True
        return plan_through(p, stops, *args, from_inside=from_inside)

    def legs_clear(self, wp: Array) -> Array:
        return legs_clear(wp, *self.grown)


def planner_slip_table(scenario: Scenario) -> Any:
    """The rover's slip table on the site's soil (sim/slip_prediction.py ``slip_table``,
    memoised per process), with the spread parameters the estimators' slip prior takes
    (roverslam/slip_prior.py), so the two share one table."""
    from roverslam.sim.slip_prediction import slip_table

    return slip_table(scenario, tilt_sigma_deg=scenario.sensors.imu.sigma_tilt_deg,
                      floor_sigma=scenario.estimation.slip_sigma)  # fmt: skip


class PerceivedMap:
    """The rover's hazard map (``--map perceived``): cost grid at the planner's resolution
    (the hazard cells' largest cost, ``pool_max``), hazards grown by the rover's margin. With
    ``slip`` (the default) its slope limit and slip costs are the rover's slip table's
    (``planner_slip_table``, perception/hazard_map.py ``climb_limit_rad``, ``slip_cost``);
    without, the fixed slope limit and unit costs of the slip-blind map.

    Dense fields: an ``inflate_m`` with a ``lateral_m`` (sim/planner.py ``Clearance``) that
    finds no path on the hazards grown by the disc switches the map, for the rest of the
    run, to its obstacle cells (``HazardGrid.obstacles``) grown by ``lateral_m``
    (``lateral`` True): the patch's hazards already rate the rover centred on a cell, and
    growing them by the rover's clearance again closes such a field. From the switch on the
    cells nearer an obstacle than the disc cost more (``BAND_COST``, ``grid_space``
    ``band_m``: the rover turns on the spot at its waypoints, sim/control.py
    ``Guidance.corners``) and the nearer view of a cell wins (``HazardGrid.keep_nearest``).
    The obstacles' distance is measured from where their returns are inside their cells
    (``HazardGrid.obstacle_boxes``, sim/planner.py ``box_distance``), not from the cells'
    centres."""

    name = "perceived"

    def __init__(
        self, scenario: Scenario, mount: Array, inflate_m: float, res_m: float, slip: bool = True
    ) -> None:
        from roverslam.perception.hazard_map import HazardGrid, HazardParams

        table = planner_slip_table(scenario) if slip else None
        params = HazardParams(max_step_m=scenario.rover.wheel_radius_m, slip_table=table)
        self.factor = f = max(1, int(round(res_m / params.cell_m)))
        self.cell = params.cell_m * f
        lo, hi = mission_box(scenario)
        self.grid = HazardGrid(lo, hi, params)
        self.pooled = pool_max(self.grid.cost(), f)  # the planner's cost grid, kept up to date
        self.mount, self.inflate = mount, inflate_m
        self.lateral_m = getattr(inflate_m, "lateral_m", None)
        self.pooled_obstacles: Array | None = None  # the obstacles' cost grid, once ``lateral``
        self._space: tuple[Array, NDArray[np.bool_], Array] | None = None
        self._p = np.zeros(2)  # the believed position of the last update

    @property
    def origin(self) -> Array:
        return self.grid.origin

    @property
    def lateral(self) -> bool:
        """Planning on the obstacles grown by ``lateral_m`` (for good, once switched)."""
        return self.pooled_obstacles is not None

    def update(self, sensed: Any, pose: Array) -> None:
        """Map the epoch's scan and rocks (``sensed``) placed at the believed ``pose``; the
        planner's grid follows in the cells the scan changed."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        rel = sensed.rocks_xy
        rocks = pose[:2] + rel @ np.array([[c, s], [-s, c]]) if len(rel) else rel
        g, f = self.grid, self.factor
        g.add_scan(sensed.points, sensed.roll, sensed.pitch, self.mount, pose, rocks,
                   sensed.rocks_r)  # fmt: skip
        j0, j1, i0, i1 = g.changed
        J0, J1, I0, I1 = j0 // f, -(-j1 // f), i0 // f, -(-i1 // f)  # whole coarse cells
        if J1 > J0 and I1 > I0:
            win = (slice(J0 * f, J1 * f), slice(I0 * f, I1 * f))
            self.pooled[J0:J1, I0:I1] = pool_max(g.cost(win), f)[: J1 - J0, : I1 - I0]
            if self.pooled_obstacles is not None:
                sub = pool_max(g.cost(win, obstacles=True), f)[: J1 - J0, : I1 - I0]
                self.pooled_obstacles[J0:J1, I0:I1] = sub
        self._space, self._p = None, np.array(pose[:2], dtype=np.float64)

    def space(self, p: Array) -> tuple[Array, NDArray[np.bool_]]:
        """The planner's cost and free cells around the rover at ``p`` (``grid_space``): the
        hazards grown by the disc, or once ``lateral`` the obstacles grown by ``lateral_m``."""
        if self._space is None or not np.array_equal(self._space[2], p):
            dist = None
            if self.lateral:
                grid, grow = self.pooled_obstacles, self.lateral_m
                band = float(self.inflate)  # the disc: turns touch
                # measured from the obstacles' returns, not their cells' centres
                dist = box_distance(grid, self.cell, self.origin, self.grid.obstacle_boxes(),
                                    grow, band - grow)  # fmt: skip
            else:
                grid, grow, band = self.pooled, float(self.inflate), None
            c, free = grid_space(grid, self.cell, grow, p, self.origin,
                                 tight_release=self.lateral, band_m=band,
                                 band_cost=BAND_COST, dist=dist)  # fmt: skip
            self._space = (c, free, np.array(p, dtype=np.float64))
        return self._space[0], self._space[1]

    def plan(self, p: Array, stops: list[Array], from_inside: bool) -> tuple[Array, list[int]]:
        """Waypoints from ``p`` through ``stops`` and the index of each stop in them
        (``plan_on_grid`` per stretch); the switch to ``lateral`` the first time the disc
        finds none (the class's docstring). ConfigError when no free path exists."""
        try:
            return self._plan(p, stops)
        except ConfigError:
            if self.lateral or self.lateral_m is None or self.lateral_m >= float(self.inflate):
                raise
        log.info("navigate: no path on the hazards grown by %.2f m; planning on the obstacles "
                 "grown by the swept half width, %.2f m", float(self.inflate),
                 self.lateral_m)  # fmt: skip
        self.pooled_obstacles = pool_max(self.grid.cost(obstacles=True), self.factor)
        self.grid.keep_nearest = True
        self._space = None
        return self._plan(p, stops)

    def _plan(self, p: Array, stops: list[Array]) -> tuple[Array, list[int]]:
        cost, free = self.space(p)
        pts = [p] + list(stops)
        out, joints, n = [p[None]], [], 1
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            leg = plan_on_grid(a, b, cost, free, self.origin, self.cell)
            out.append(leg[1:])
            n += len(leg) - 1
            joints.append(n - 1)
        return np.concatenate(out, axis=0), joints

    def legs_clear(self, wp: Array) -> Array:
        """Whether each leg of ``wp`` crosses only free cells of the map as it stands."""
        free = self.space(self._p)[1]
        return legs_clear_grid(wp, free, self.origin, self.cell)


# --- sensing ---------------------------------------------------------------------------------


class Sensed:
    """What the rover senses at one epoch: the scan's points (LIDAR frame), the extracted
    observations, the rocks found (centres in the level base frame (K, 2) [m], radii (K,)),
    the odometry samples since the last epoch and the IMU's latest roll and pitch [rad]."""

    def __init__(self, points, observations, rocks_xy, rocks_r, odometry, roll, pitch) -> None:
        self.points, self.observations = points, observations
        self.rocks_xy, self.rocks_r = rocks_xy, rocks_r
        self.odometry, self.roll, self.pitch = odometry, roll, pitch


class Sensing:
    """The scan at the true pose, the rocks extracted from it, the odometry of the epoch."""

    def __init__(self, scenario: Scenario, site: Site, seed: int, scans: bool) -> None:
        from roverslam.perception.lidar import lidar_model, mount_from_config
        from roverslam.sim.online_sensors import OnlineOdometry

        self.scenario, self.seed, self.scans = scenario, seed, scans
        self.mount = mount_from_config(scenario)
        ss = np.random.SeedSequence(seed, spawn_key=(ODOMETRY_STREAM,))
        from roverslam.sim.control import M_PER_H

        v_c = scenario.rover.v_c_m_per_h * M_PER_H  # [m/s] the nominal speed
        self.odometry = OnlineOdometry(scenario.sensors, np.random.default_rng(ss), v_c)
        self.steps: list[OdometryStep] = []
        self.roll = self.pitch = math.nan
        if scans:
            from roverslam.perception.renderer import LidarRenderer
            from roverslam.perception.scene import LidarScene
            from roverslam.scan_pipeline import extract_params_for

            self.model = lidar_model(scenario.sensors.lidar)
            self.extract_params = extract_params_for(scenario)
            self.renderer = LidarRenderer(LidarScene.from_site(site), self.model)

    def sense(self, stepper: RoverStepper, index: int) -> Sensed:
        """Epoch ``index`` at the stepper's time: odometry since the last epoch, then (with
        scans) the scan rendered at the true pose and the rocks extracted from it."""
        from roverslam.generate import frame_rng
        from roverslam.perception.landmarks import (
            detect_rocks,
            level_from_attitude,
            offset_from_attitude,
            to_range_bearing,
        )

        t = stepper.t_s
        odo = self.odometry.samples_until(stepper.record, t)
        self.steps.extend(odo)
        if self.steps:
            self.roll, self.pitch = self.steps[-1].roll, self.steps[-1].pitch
        empty = np.zeros((0, 2))
        if not self.scans:
            return Sensed(np.zeros((0, 3)), (), empty, np.zeros(0), odo, self.roll, self.pitch)
        T_wl = stepper.vehicle.pose(stepper.state) @ self.mount  # the simulator's side
        scan = self.renderer.render_full(T_wl, t, frame_rng(self.seed, index), truth=False).scan
        T_lev = level_from_attitude(self.roll, self.pitch, self.mount)
        off = offset_from_attitude(self.roll, self.pitch, self.mount)
        dets = detect_rocks(scan, self.model, self.extract_params, T_level_lidar=T_lev)
        obs = tuple(to_range_bearing(d, t, self.extract_params, offset_xy=off) for d in dets)
        xy = np.array([d.centre[:2] + off[:2] for d in dets]).reshape(-1, 2)  # at the base
        r = np.array([d.radius for d in dets])
        return Sensed(scan.points, obs, xy, r, odo, self.roll, self.pitch)


# --- poses -----------------------------------------------------------------------------------


class TruthPose:
    """``--pose truth``: guidance and the map take the simulator's pose."""

    name = "truth"

    def __init__(self, stepper: RoverStepper) -> None:
        self.stepper = stepper
        self.history: list[tuple[float, Array, Array]] = []

    @property
    def q(self) -> Array:
        return np.array(self.stepper.planar)

    def step(self, sensed: Sensed, t: float) -> None:
        self.history.append((t, self.q, np.zeros((3, 3))))

    def source(self) -> PoseSource | None:
        return None


class _Estimated:
    """An estimator stepped once per epoch; between epochs guidance dead-reckons from its
    latest estimate on the rover's own wheels and gyro (``OnlineOdometry.reading``)."""

    name = "estimated"

    def __init__(self, stepper: RoverStepper, sensing: Sensing, noise: Any) -> None:
        self.stepper, self.sensing, self.noise = stepper, sensing, noise
        self.history: list[tuple[float, Array, Array]] = []
        self._dr: list[float] = []  # x, y, yaw [m, m, rad]; wheel distance, gyro heading read
        self._keep = 1.0

    def _fix(self, t: float) -> None:
        """Record the epoch's estimate and restart the dead reckoning between epochs from it:
        the wheel distance and heading read now, the distance kept after the slip expected at
        the IMU's latest pitch (slam/motion.py ``expected_shortfall``)."""
        from roverslam.slam.motion import expected_shortfall

        q, P = self.q.copy(), self.P.copy()
        self.history.append((t, q, P))
        d0, yaw0 = self.sensing.odometry.reading(self.stepper.record)
        self._keep = 1.0 - float(expected_shortfall(self.noise, self.sensing.pitch)[0])
        self._dr = [float(q[0]), float(q[1]), float(q[2]), d0, yaw0]

    def source(self) -> PoseSource:
        rec, odometry = self.stepper.record, self.sensing.odometry

        def pose(st: Any) -> tuple[float, float, float]:
            x, y, psi, d0, yaw0 = dr = self._dr
            d, yaw = odometry.reading(rec)
            if d != d0 or yaw != yaw0:  # each step's wheel distance along its gyro heading
                dd, dpsi = self._keep * (d - d0), yaw - yaw0
                h = psi + 0.5 * dpsi
                dr[:] = x + dd * math.cos(h), y + dd * math.sin(h), psi + dpsi, d, yaw
            return dr[0], dr[1], dr[2]

        return pose


class DeadReckoningPose(_Estimated):
    """``--pose dr``: wheel odometry and IMU yaw (paper Eqs. 6-7, slam/dead_reckoning.py)."""

    def __init__(self, stepper, sensing, q0, P0, noise) -> None:
        from roverslam.slam.dead_reckoning import DeadReckoning

        super().__init__(stepper, sensing, noise)
        self.name = "dr"
        self.dr = DeadReckoning(q0, P0, noise)

    @property
    def q(self) -> Array:
        return self.dr.q

    @property
    def P(self) -> Array:
        return self.dr.P

    def step(self, sensed: Sensed, t: float) -> None:
        self.dr.predict(sensed.odometry)
        self._fix(t)


class EkfPose(_Estimated):
    """``--pose`` an EKF variant: one ``EkfSlam.step`` (predict / associate / update /
    augment) per epoch with its odometry and its extracted observations."""

    def __init__(self, stepper, sensing, name, options, q0, P0, noise, walk_m, seed) -> None:
        from roverslam.slam.association import Gating
        from roverslam.slam.ekf import EkfOptions, EkfSlam
        from roverslam.variants import split_variant

        super().__init__(stepper, sensing, noise)
        self.name = name
        o = {k: v for k, v in asdict(options).items() if v is not None and k != "motion"}
        opts = EkfOptions(gating=Gating(), association=split_variant(name)[1], **o,
                          landmark_walk_m=walk_m)  # fmt: skip
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(CHOICE_STREAM,)))
        self.ekf = EkfSlam(q0, P0, noise, opts, rng)

    @property
    def q(self) -> Array:
        return self.ekf.x[:3]

    @property
    def P(self) -> Array:
        return self.ekf.P[:3, :3]

    def step(self, sensed: Sensed, t: float) -> None:
        from roverslam.slam.estimate import Epoch, epoch_error

        try:
            self.ekf.step(Epoch(t, tuple(sensed.odometry), tuple(sensed.observations)))
        except np.linalg.LinAlgError as e:
            raise epoch_error("singular innovation covariance", len(self.history), t) from e
        self._fix(t)


def make_pose(
    pose: str, stepper: RoverStepper, sensing: Sensing, scenario: Scenario, seed: int
) -> Any:
    """The pose source of ``--pose``: truth, dr, an EKF or an iSAM2 variant (``pose_variant``;
    ``GraphPose``, roverslam/navigate_graph.py), started
    at the true start pose (the one truth read of an estimator here, as ``roverslam bench
    --start truth``: the rover knows where it sets off, the mission's frame) with the
    scenario's initial covariance, the scenario's odometry noise and slip prior
    (``estimation.slip_prior``, roverslam/slip_prior.py); between epochs guidance reads
    ``sensing``'s wheels and gyro."""
    name, options = pose_variant(pose)
    if name == "truth":
        return TruthPose(stepper)
    from roverslam.bench import initial_covariance, noise_from_scenario
    from roverslam.slip_prior import with_slip_prior

    q0 = np.array(stepper.planar, dtype=np.float64)
    P0 = initial_covariance(scenario)
    noise = with_slip_prior(noise_from_scenario(scenario, True), scenario, None)
    if name == "dr":
        return DeadReckoningPose(stepper, sensing, q0, P0, noise)
    walk = scenario.estimation.landmark_walk_m  # extracted observations (bench.py's rule)
    if getattr(options, "solver", None) == "isam2":  # an iSAM2 variant (navigate_graph.py)
        from roverslam.navigate_graph import GraphPose

        return GraphPose(stepper, sensing, name, options, q0, P0, noise, walk)
    return EkfPose(stepper, sensing, name, options, q0, P0, noise, walk, seed)
