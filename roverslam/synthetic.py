"""The paper-like synthetic dataset: a kinematic traverse, ideal range/bearing, optional scans.

No dynamics and no meshes: the path, the rocks and the odometry come from ``sim/kinematic.py``
(constant speed, rate-limited steering towards waypoints, no slip; by default the paper's
Fig. 3 route from (0, 0) heading north to (100, 350) m at 38 m/h, about 370 m and ~580 epochs
at 60 s), the observations from the paper's sensor without occlusion
(``perception.ideal.gated_observations``; ``Frame.observations`` holds the same list, as
nothing is extracted), the optional scans from ``perception/relief_lidar.py``. The true rock
ids and point labels go to the truth stream (``FrameTruth``), never into the observations.
"""

from __future__ import annotations

import numpy as np

from roverslam.datasets.config import Scenario
from roverslam.datasets.dataset import Frame, InMemoryDataset
from roverslam.datasets.geometry import se3_from_planar
from roverslam.datasets.records import FrameTruth, Landmark, OdometryStep, Trajectory
from roverslam.perception.ideal import gated_observations
from roverslam.perception.relief_lidar import render_relief_scan
from roverslam.sim.kinematic import (
    PAPER_WAYPOINTS,
    Relief,
    kinematic_odometry,
    scatter_rocks,
    waypoint_path,
)


def _frames(
    sc: Scenario,
    fine: np.ndarray,
    dt: float,
    n_frames: int,
    steps: tuple[OdometryStep, ...],
    rocks: tuple[Landmark, ...],
    rng: np.random.Generator,
    noise_free: bool,
    scan_options: dict | None,
) -> tuple[list[Frame], list[FrameTruth]]:
    """Frames every LIDAR period (odometry since the previous one, observations, scan) and the
    truth of each; ``scan_options`` None: no scans, else keywords of ``render_relief_scan``
    with ``relief``."""
    lid = sc.sensors.lidar
    frames, truths = [], []
    k_odo = 0
    for k in range(n_frames):
        t = k * lid.period_s
        q = fine[int(round(t / dt))]
        mine = []
        while k_odo < len(steps) and steps[k_odo].t <= t + 1e-9:
            mine.append(steps[k_odo])
            k_odo += 1
        obs, ids = gated_observations(q, rocks, lid, t, rng, noisy=not noise_free)
        scan = labels = None
        if scan_options is not None:
            kw = {"max_range_m": lid.max_range_m} | scan_options
            relief = kw.pop("relief")
            lidar_h = sc.rover.lidar_height_m
            scan, labels = render_relief_scan(q, t, rocks, relief.height, lidar_h, rng=rng, **kw)
        T_q = se3_from_planar(q[0:1], q[1:2], q[2:3])[0]
        truths.append(FrameTruth(k, T_q, tuple(ids), tuple(ids), labels))
        frames.append(
            Frame(
                index=k,
                t=t,
                odometry=tuple(mine),
                observations=tuple(obs),
                ideal_observations=tuple(obs),
                scan=scan,
            )
        )
    return frames, truths


def synthetic_dataset(
    scenario: Scenario | None = None,
    *,
    seed: int = 0,
    waypoints=PAPER_WAYPOINTS,
    rocks: tuple[Landmark, ...] | None = None,
    n_epochs: int | None = None,
    noise_free: bool = False,
    scans: bool = False,
    relief: Relief | None = None,
    scan_kwargs: dict | None = None,
    max_rate_deg_s: float = 0.05,
) -> InMemoryDataset:
    """The paper-like dataset of ``scenario`` (default the paper's), seeded; see module doc.

    ``rocks`` None: ``site.rocks.count`` rocks scattered clear of the path; ``n_epochs``: at
    most that many LIDAR periods; ``noise_free``: no odometry, IMU or observation noise (the
    covariances stay the sensors'); ``scan_kwargs``: options of ``render_relief_scan``."""
    sc = scenario or Scenario()
    rng = np.random.default_rng(seed)
    odo, imu, lid = sc.sensors.odometry, sc.sensors.imu, sc.sensors.lidar
    dt = min(1.0, odo.period_s, lid.period_s)
    t_max = (n_epochs * lid.period_s) if n_epochs else 3.0e5
    start_heading = np.deg2rad(sc.mission.start_heading_deg)
    speed = sc.mission.v0_m_per_h / 3600.0
    max_rate = np.deg2rad(max_rate_deg_s)
    times, fine = waypoint_path(
        sc.mission.start_m, start_heading, tuple(waypoints), speed, dt, max_rate, t_max
    )
    if rocks is None:
        diameters = (sc.site.rocks.min_diameter_m, sc.site.rocks.max_diameter_m)
        rocks = scatter_rocks(
            sc.site.rocks.count, sc.site.extent_m, fine[:, :2], rng, diameter_m=diameters
        )
    n_frames = int(times[-1] // lid.period_s) + 1
    if n_epochs:
        n_frames = min(n_frames, n_epochs + 1)
    s_d = 0.0 if noise_free else odo.sigma_d_m
    s_y = 0.0 if noise_free else np.deg2rad(imu.sigma_yaw_deg)
    t_end = (n_frames - 1) * lid.period_s
    steps = kinematic_odometry(fine, dt, t_end, odo.period_s, s_d, s_y, imu.yaw_mode, rng)
    scan_options = ({"relief": relief or Relief()} | dict(scan_kwargs or {})) if scans else None
    frames, truths = _frames(sc, fine, dt, n_frames, steps, rocks, rng, noise_free, scan_options)
    truth = np.array([fine[int(round(f.t / dt))] for f in frames])
    mount = np.eye(4)
    mount[2, 3] = sc.rover.lidar_height_m
    return InMemoryDataset(
        frames=tuple(frames),
        odometry_steps=steps,
        groundtruth=Trajectory(
            times=np.array([f.t for f in frames]),
            poses=se3_from_planar(truth[:, 0], truth[:, 1], truth[:, 2]),
        ),
        landmarks=tuple(rocks),
        mount=mount,
        source_scenario=sc,
        truths=tuple(truths),
    )
