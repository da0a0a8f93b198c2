"""The paper's ideal sensor without occlusion (``gated_observations``) on hand-placed rocks."""

from __future__ import annotations

import math

import numpy as np
from numpy.testing import assert_allclose
from roverslam.datasets.config import Lidar
from roverslam.datasets.records import Landmark
from roverslam.perception.ideal import gated_observations

ROCKS = (
    Landmark(1, np.array([4.0, 3.0, 0.2]), 0.3),  # 3 m due east of Q: bearing -psi
    Landmark(2, np.array([1.0, 0.0, 0.2]), 0.3),  # 3 m due south: bearing -90 deg - psi
    Landmark(3, np.array([1.0, 100.0, 0.2]), 0.3),  # beyond the 80 m gate (paper Sec. IV)
)
Q = np.array([1.0, 3.0, math.radians(30.0)])


def test_noise_free_ranges_and_bearings_by_hand() -> None:
    obs, ids = gated_observations(Q, ROCKS, Lidar(), 60.0, np.random.default_rng(0), noisy=False)
    assert ids == [1, 2]
    assert_allclose([z.range for z in obs], [3.0, 3.0], atol=1e-12)
    want = [0.0 - math.radians(30.0), -math.pi / 2 - math.radians(30.0)]
    assert_allclose([z.bearing for z in obs], want, atol=1e-12)
    # the covariance is the sensor's even without noise: sigma_r = 2 cm, sigma_beta = 0.3 deg
    assert_allclose(obs[0].covariance, np.diag([0.02**2, math.radians(0.3) ** 2]))
    assert all(z.t == 60.0 for z in obs)


def test_noise_is_seeded_and_of_the_sensors_size() -> None:
    a, _ = gated_observations(Q, ROCKS, Lidar(), 0.0, np.random.default_rng(4))
    b, _ = gated_observations(Q, ROCKS, Lidar(), 0.0, np.random.default_rng(4))
    assert [(z.range, z.bearing) for z in a] == [(z.range, z.bearing) for z in b]
    many = [Landmark(k, np.array([1.0 + 10.0, 3.0, 0.2]), 0.3) for k in range(1, 4001)]
    obs, _ = gated_observations(Q, tuple(many), Lidar(), 0.0, np.random.default_rng(5))
    r = np.array([z.range for z in obs])
    assert abs(r.std() - 0.02) < 0.002 and abs(r.mean() - 10.0) < 0.002  # 5 sigma of the mean
