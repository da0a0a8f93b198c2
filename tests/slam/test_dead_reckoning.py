"""Dead reckoning: covariance growth against its closed form on a straight line."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from roverslam.datasets.records import OdometryStep
from roverslam.slam.dead_reckoning import DeadReckoning
from roverslam.slam.motion import OdometryNoise


@pytest.mark.parametrize("N", [1, 10, 600])
def test_straight_line_covariance_matches_closed_form(N: int) -> None:
    # heading +x, distance d per sample, no turn. Linearised Eqs. (6)-(7) with the midpoint
    # heading give y_N = y_0 + d N psi_0 + d sum_m (m + 1/2) v_m, so
    # var y = s_y0^2 + d^2 N^2 s_p0^2 + d^2 s_p^2 (N^3/3 - N/12), var psi = s_p0^2 + N s_p^2,
    # cov(y, psi) = d N s_p0^2 + d s_p^2 N^2 / 2, var x = s_x0^2 + N s_d^2.
    d, s_d, s_p = 0.63, 0.03, np.deg2rad(0.8)
    s_x0, s_y0, s_p0 = 5.0, 4.0, np.deg2rad(0.001)
    dr = DeadReckoning(np.zeros(3), np.diag([s_x0**2, s_y0**2, s_p0**2]), OdometryNoise(s_d, s_p))
    dr.predict([OdometryStep(t=60.0 * (k + 1), dt=60.0, distance=d, yaw=0.0) for k in range(N)])
    expected = np.zeros((3, 3))
    expected[0, 0] = s_x0**2 + N * s_d**2
    expected[1, 1] = s_y0**2 + d**2 * N**2 * s_p0**2 + d**2 * s_p**2 * (N**3 / 3 - N / 12)
    expected[2, 2] = s_p0**2 + N * s_p**2
    expected[1, 2] = expected[2, 1] = d * N * s_p0**2 + d * s_p**2 * N**2 / 2
    assert_allclose(dr.P, expected, rtol=1e-10, atol=1e-15)
    assert_allclose(dr.q, [N * d, 0.0, 0.0], atol=1e-12)


def test_absolute_yaw_keeps_the_heading_variance_bounded() -> None:
    s_p = np.deg2rad(0.8)
    dr = DeadReckoning(
        np.zeros(3), np.diag([1.0, 1.0, 1e-10]), OdometryNoise(0.03, s_p, "absolute")
    )
    dr.predict([OdometryStep(t=k + 1.0, dt=1.0, distance=0.5, yaw=0.0) for k in range(100)])
    assert dr.P[2, 2] == pytest.approx(s_p**2)


def test_a_reference_sample_moves_nothing_and_sets_the_yaw_reference() -> None:
    # the IMU reads 0.3 rad at t = 0 (its own reference), then 0.31 rad: the increment is
    # 0.01 rad from the start heading q0 = 0.05 rad, with one sample's noise only
    s_p = np.deg2rad(0.8)
    P0 = np.diag([1.0, 1.0, 1e-6])
    dr = DeadReckoning(np.array([0.0, 0.0, 0.05]), P0, OdometryNoise(0.03, s_p))
    dr.predict([OdometryStep(t=0.0, dt=0.0, distance=0.0, yaw=0.3)])
    assert_allclose(dr.q, [0.0, 0.0, 0.05]) and np.array_equal(dr.P, P0)
    dr.predict([OdometryStep(t=60.0, dt=60.0, distance=1.0, yaw=0.31)])
    assert dr.q[2] == pytest.approx(0.06) and dr.P[2, 2] == pytest.approx(1e-6 + s_p**2)
    # without the reference sample (older data) the start heading is the reference
    old = DeadReckoning(np.array([0.0, 0.0, 0.05]), P0, OdometryNoise(0.03, s_p))
    old.predict([OdometryStep(t=60.0, dt=60.0, distance=1.0, yaw=0.06)])
    assert old.q[2] == pytest.approx(0.06)
