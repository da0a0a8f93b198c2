"""A square loop with eight landmarks: the test-only dataset of the estimator tests."""

from __future__ import annotations

import numpy as np
from roverslam.datasets.config import Scenario
from roverslam.datasets.dataset import Frame, InMemoryDataset
from roverslam.datasets.geometry import se3_from_planar, wrap_angle
from roverslam.datasets.records import FrameTruth, Landmark, OdometryStep, Trajectory
from roverslam.perception.ideal import gated_observations


def _square_states(side_m: float, step_m: float) -> list[np.ndarray]:
    """Planar states: straight legs of ``step_m`` samples and 90 deg turns in place."""
    states = [np.zeros(3)]
    for leg in range(4):
        psi = leg * np.pi / 2
        for _ in range(int(round(side_m / step_m))):
            x, y, _ = states[-1]
            states.append(np.array([x + step_m * np.cos(psi), y + step_m * np.sin(psi), psi]))
        if leg < 3:
            states.append(np.array([*states[-1][:2], psi + np.pi / 2]))
    return states


def square_loop_dataset(
    side_m: float = 10.0,
    step_m: float = 1.0,
    scenario: Scenario | None = None,
    seed: int = 0,
    noise_free: bool = True,
) -> InMemoryDataset:
    """A square loop, counter-clockwise from the origin heading east: straight legs of
    ``step_m`` samples and 90 deg turns in place (one sample of zero distance), an odometry
    sample and a LIDAR epoch every step, eight landmarks around the square (ids 1..8)."""
    sc = scenario or Scenario()
    rng = np.random.default_rng(seed)
    period = 60.0
    h = side_m / 2
    corners = [(-3, -3), (h, -4), (side_m + 3, -3), (side_m + 4, h)]
    corners += [(side_m + 3, side_m + 3), (h, side_m + 4), (-3, side_m + 3), (-4, h)]
    rocks = tuple(
        Landmark(id=i + 1, centre=np.array([x, y, 0.2]), radius=0.3)
        for i, (x, y) in enumerate(corners)
    )
    states = _square_states(side_m, step_m)
    imu, lid = sc.sensors.imu, sc.sensors.lidar
    s_d = 0.0 if noise_free else sc.sensors.odometry.sigma_d_m
    s_y = 0.0 if noise_free else np.deg2rad(imu.sigma_yaw_deg)
    yaw_meas = s_y * rng.standard_normal()  # the IMU's reading at t = 0 (a reference sample)
    frames, steps, truths = [], [OdometryStep(0.0, 0.0, 0.0, float(yaw_meas))], []
    for k, q in enumerate(states):
        t = k * period
        odo: tuple[OdometryStep, ...] = (steps[0],) if k == 0 else ()
        if k:
            prev = states[k - 1]
            d = float(np.hypot(*(q[:2] - prev[:2]))) + s_d * rng.standard_normal()
            if imu.yaw_mode == "increment":
                yaw_meas += q[2] - prev[2] + s_y * rng.standard_normal()
            else:
                yaw_meas = q[2] + s_y * rng.standard_normal()
            odo = (OdometryStep(t=t, dt=period, distance=d, yaw=float(wrap_angle(yaw_meas))),)
            steps.extend(odo)
        obs, ids = gated_observations(q, rocks, lid, t, rng, noisy=not noise_free)
        obs, ids = tuple(obs), tuple(ids)
        frames.append(Frame(index=k, t=t, odometry=odo, observations=obs, ideal_observations=obs))
        truths.append(FrameTruth(k, se3_from_planar(q[0:1], q[1:2], q[2:3])[0], ids, ids))
    S = np.array(states)
    T = se3_from_planar(S[:, 0], S[:, 1], S[:, 2])
    return InMemoryDataset(
        frames=tuple(frames),
        odometry_steps=tuple(steps),
        groundtruth=Trajectory(times=np.arange(len(S)) * period, poses=T),
        landmarks=rocks,
        source_scenario=sc,
        truths=tuple(truths),
    )
