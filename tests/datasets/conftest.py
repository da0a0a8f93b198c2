"""A hand-made dataset with every stream filled: the input of the format and exporter tests."""

from __future__ import annotations

import numpy as np
import pytest
from roverslam.datasets.config import Scenario
from roverslam.datasets.dataset import Frame, InMemoryDataset
from roverslam.datasets.geometry import rpy_to_matrix, se3
from roverslam.datasets.records import (
    FrameTruth,
    Landmark,
    OdometryStep,
    RangeBearing,
    Scan,
    Trajectory,
)
from roverslam.datasets.tables import partition_odometry


def make_tiny_dataset(n_frames: int = 4, n_points: int = 60, seed: int = 7) -> InMemoryDataset:
    """``n_frames`` scans 20 s apart, odometry every 10 s after the IMU's reference sample at
    t = 0, 3 rocks, a tilted LIDAR mount; the labels and observation ids in the truth stream
    (frame i's first extracted observation is clutter, id None)."""
    rng = np.random.default_rng(seed)
    frame_times = 20.0 * np.arange(1, n_frames + 1) + 0.1
    reference = OdometryStep(  # the IMU's reading at t = 0 (yaw well away from 0)
        t=0.0, dt=0.0, distance=0.0, yaw=0.05 + 0.01 * rng.standard_normal(), roll=0.002, pitch=0.0
    )
    steps = (reference,) + tuple(
        OdometryStep(
            t=10.0 * k + 0.1,
            dt=10.0,
            distance=0.1 + 0.01 * rng.standard_normal(),
            yaw=0.2 * k + 0.01 * rng.standard_normal(),
            roll=0.02 * k + 0.003 * rng.standard_normal(),
            pitch=-0.03 * k + 0.003 * rng.standard_normal(),
        )
        for k in range(1, 2 * n_frames + 1)
    )
    poses = np.stack(
        [
            se3(rpy_to_matrix(0.02 * k, -0.03 * k, 0.2 * k), [0.3 * k, 0.1 * k * k, 0.01 * k])
            for k in range(n_frames)
        ]
    )
    rocks = tuple(Landmark(k, rng.uniform(-5, 5, 3), 0.2 + 0.1 * k) for k in (1, 2, 3))
    per_frame = partition_odometry(steps, frame_times)
    frames, truths = [], []
    for i, t in enumerate(frame_times):
        labels = rng.integers(0, 4, n_points).astype(np.uint32)
        scan = Scan(
            t=float(t),
            points=rng.normal(0, 10, (n_points, 3)).astype(np.float32),
            intensity=rng.uniform(0, 1, n_points).astype(np.float32),
            ring=rng.integers(0, 16, n_points).astype(np.uint16),
            time_offset=np.sort(rng.uniform(0, 0.1, n_points)).astype(np.float32),
        )
        cov = np.array([[4e-4, 1e-6], [1e-6, 2.7e-5]])
        obs = tuple(RangeBearing(float(t), 5.0 + k, 0.3 * k - 0.5, cov) for k in range(i % 3))
        ideal = tuple(RangeBearing(float(t), 5.1 + k, 0.3 * k - 0.4, cov) for k in range(2))
        frames.append(Frame(i, float(t), per_frame[i], obs, ideal, scan))
        truths.append(
            FrameTruth(
                index=i,
                T_world_base=poses[i],
                observation_ids=tuple(k or None for k in range(i % 3)),
                ideal_observation_ids=tuple(k + 1 for k in range(2)),
                point_labels=labels,
            )
        )
    mount = se3(rpy_to_matrix(0.0, 0.05, 0.0), [0.2, 0.0, 1.8])
    return InMemoryDataset(
        tuple(frames),
        steps,
        Trajectory(frame_times.copy(), poses),
        rocks,
        mount,
        None,
        truths=tuple(truths),
    )


@pytest.fixture
def tiny_dataset() -> InMemoryDataset:
    return make_tiny_dataset()


@pytest.fixture
def tiny_scenario() -> Scenario:
    return Scenario.model_validate({"name": "tiny", "seed": 11})
