"""The lidar_odometry package's parts on their own: the seed's yaw CUSUM and the per-point
times handed to KISS-ICP."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from roverslam.datasets.geometry import se3_from_planar
from roverslam.slam.lidar_odometry import InitialGuess, KissOptions, deskew_stamps


def test_the_yaw_cusum_takes_the_imus_rotation_once_the_forgotten_sum_passes_3_sigma() -> None:
    # sigma 0.8 deg, lambda 0.8: the sum's 3 sigma is 3 * 0.8 / sqrt(1 - 0.64) = 4.0 deg;
    # 1.5 deg a scan sums to 1.5, 2.7, 3.66, 4.428 deg
    seed = InitialGuess(KissOptions(guess="odometry"), np.eye(4))
    v = se3_from_planar(0.6, 0.0, 0.0)
    o = se3_from_planar(0.6, 0.0, np.radians(1.0))  # 1 deg apart: inside this scan's 2.4 deg
    registered = se3_from_planar(0.6, 0.0, np.radians(-0.5))  # 1.5 deg short of the IMU's
    for k in range(4):
        assert np.array_equal(seed.seed(v, o), v), k
        seed.track(o, registered)
    assert np.degrees(seed.yaw_drift) == pytest.approx(4.428, abs=1e-9)
    inc = seed.seed(v, o)
    assert_allclose(inc[:3, :3], o[:3, :3])
    assert_allclose(inc[:3, 3], v[:3, 3])
    assert seed.switches == {"rotation": 1, "translation": 0} and seed.yaw_drift == 0.0


def test_other_guess_modes_pass_the_odometry_through_and_keep_no_sum() -> None:
    seed = InitialGuess(KissOptions(guess="wheel"), np.eye(4))
    o = se3_from_planar(0.6, 0.0, np.radians(10.0))
    assert seed.seed(se3_from_planar(0.6, 0.0, 0.0), o) is o
    assert seed.seed(np.eye(4), None) is None
    seed.track(o, np.eye(4))
    assert seed.yaw_drift == 0.0 and seed.switches == {"rotation": 0, "translation": 0}


def test_per_point_times_reach_kiss_icp_only_when_deskewing_and_spread() -> None:
    ts = np.linspace(0.0, 0.1, 5)
    assert np.array_equal(deskew_stamps(ts, True), ts)
    for times, deskew in ((ts, False), (np.full(5, 0.05), True), (None, True)):
        assert deskew_stamps(times, deskew).size == 0  # equal times: KISS-ICP would give NaN
