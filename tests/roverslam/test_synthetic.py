"""The paper-like synthetic dataset: what it claims about the path, sensors and seeds."""

from __future__ import annotations

import numpy as np
import pytest
from roverslam.datasets.config import Scenario
from roverslam.slam.metrics import distance_travelled

from roverslam.synthetic import synthetic_dataset
from tests.slam.loops import square_loop_dataset


@pytest.mark.slow
def test_paper_like_path_and_observations() -> None:
    ds = synthetic_dataset(seed=1)
    truth = ds.groundtruth.planar
    # Sec. III: from (0, 0) to about (100, 350) m at 38 m/h, one LIDAR epoch per 60 s
    assert np.hypot(*(truth[-1, :2] - [100.0, 350.0])) < 2.0
    assert 550 < len(ds) < 650 and len(ds.landmarks) == 200
    assert np.diff(ds.times) == pytest.approx(60.0)
    step = distance_travelled(truth)[-1] / (len(ds) - 1)
    assert step == pytest.approx(38.0 / 3600 * 60, rel=1e-3)
    for f in ds.frames[:50]:
        ids = ds.frame_truth(f.index).ideal_observation_ids  # truth, a stream of its own
        assert len(ids) == len(f.ideal_observations) and None not in ids
        for z in f.ideal_observations:
            assert 0.5 <= z.range <= 80.2
    # one reference sample (dt = 0) at t = 0, then one per epoch
    assert sum(len(f.odometry) for f in ds.frames) == len(ds.odometry) == len(ds)
    assert ds.odometry[0].dt == 0.0 and ds.odometry[0].distance == 0.0


@pytest.mark.slow
def test_odometry_noise_follows_the_yaw_mode() -> None:
    inc = synthetic_dataset(seed=3, n_epochs=300)
    ab = synthetic_dataset(
        Scenario.model_validate({"sensors": {"imu": {"yaw_mode": "absolute"}}}),
        seed=3,
        n_epochs=300,
    )
    t_inc = inc.groundtruth.planar[:, 2]  # the reference sample at t = 0, then one per epoch
    err_inc = np.array([s.yaw for s in inc.odometry]) - t_inc
    err_ab = np.array([s.yaw for s in ab.odometry]) - ab.groundtruth.planar[:, 2]
    s = np.deg2rad(0.8)
    assert np.std(err_ab) == pytest.approx(s, rel=0.2)  # bounded, sigma_psi
    assert np.std(np.diff(err_inc)) == pytest.approx(s, rel=0.2)  # a random walk's steps


def test_same_seed_same_bits_and_noise_free() -> None:
    a, b = synthetic_dataset(seed=5, n_epochs=30), synthetic_dataset(seed=5, n_epochs=30)
    za = [(z.range, z.bearing) for z in a.frames[10].ideal_observations]
    zb = [(z.range, z.bearing) for z in b.frames[10].ideal_observations]
    assert za == zb and len(za) > 0
    assert a.frame_truth(10).ideal_observation_ids == b.frame_truth(10).ideal_observation_ids
    assert a.odometry == b.odometry
    sq = square_loop_dataset()
    assert np.allclose(sq.groundtruth.planar[-1, :2], 0.0)
    d = np.array([s.distance for s in sq.odometry])
    assert set(np.round(d, 9)) == {0.0, 1.0}
