"""The increment motion model (pose composition) and its EKF hook: Jacobians against central
differences, information fusion, and the wheel increment reproducing Eqs. (6)-(7)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from roverslam.datasets.records import OdometryStep
from roverslam.slam.ekf import EkfSlam
from roverslam.slam.increment import compose, compose_jacobians, fuse, wheel_increment
from roverslam.slam.motion import OdometryNoise

from tests.conftest import numerical_jacobian


@pytest.mark.parametrize("yaw", [0.0, np.pi / 4, -3.0, 3.1])
def test_compose_jacobians_match_central_differences(yaw: float) -> None:
    q, u = np.array([1.0, -2.0, yaw]), np.array([0.61, -0.04, 0.03])
    F_q, F_u = compose_jacobians(q, u)
    assert_allclose(F_q, numerical_jacobian(lambda q_: compose(q_, u), q), atol=1e-7)
    assert_allclose(F_u, numerical_jacobian(lambda u_: compose(q, u_), u), atol=1e-7)


def test_compose_moves_in_the_vehicle_frame() -> None:
    # heading +90 deg: 1 m forward is +y, 0.5 m left is -x
    assert_allclose(compose(np.array([2.0, 3.0, np.pi / 2]), np.array([1.0, 0.5, 0.1])),
                    [1.5, 4.0, np.pi / 2 + 0.1], atol=1e-12)  # fmt: skip


def test_fuse_weighs_by_information_and_ignores_unconstrained_directions() -> None:
    a, b = np.array([1.0, 0.0, 3.1]), np.array([0.0, 1.0, -3.1])
    u, C = fuse(a, np.eye(3), b, np.eye(3))
    # equal weights: the midpoint, the yaw across the +-pi cut at pi
    assert_allclose(u[:2], [0.5, 0.5])
    assert abs(abs(u[2]) - np.pi) < 1e-9
    assert_allclose(C, 0.5 * np.eye(3))
    # b leaves x unconstrained: x comes from a alone
    Cb = np.diag([np.inf, 1.0, 1.0])
    u, C = fuse(a, 4.0 * np.eye(3), b, Cb)
    assert u[0] == pytest.approx(1.0) and C[0, 0] == pytest.approx(4.0)
    assert u[1] == pytest.approx(0.8) and C[1, 1] == pytest.approx(0.8)


def _steps() -> tuple[OdometryStep, ...]:
    return (
        OdometryStep(t=0.0, dt=0.0, distance=0.0, yaw=0.3),  # the IMU's reference sample
        OdometryStep(t=60.0, dt=60.0, distance=0.7, yaw=0.35),
        OdometryStep(t=120.0, dt=60.0, distance=0.65, yaw=0.33),
    )


def test_the_wheel_increment_through_the_hook_is_the_odometry_prediction() -> None:
    # Eqs. (6)-(7) sample by sample, and the same samples composed into one increment with
    # its covariance: the same pose, the same P (vehicle block and cross-covariances)
    noise = OdometryNoise(slip_mean=0.03, slip_sigma=0.02)
    P0 = np.diag([0.2, 0.3, 0.01])
    a, b = (
        EkfSlam(np.array([1.0, 2.0, 0.5]), P0, noise),
        EkfSlam(np.array([1.0, 2.0, 0.5]), P0, noise),
    )
    for f in (a, b):  # one landmark in the state, correlated with the pose
        f.augment([_obs()])
    a.predict(_steps())
    u, C, yaw, _ = wheel_increment(_steps(), b.prev_yaw, noise)
    b.predict_increment(u, C, _steps())
    assert_allclose(b.x, a.x, atol=1e-12)
    assert_allclose(b.P, a.P, atol=1e-12)
    assert b.prev_yaw == a.prev_yaw == yaw == 0.33


def test_the_hook_propagates_by_its_jacobians() -> None:
    q0, P0 = np.array([0.0, 0.0, 1.0]), np.diag([0.1, 0.2, 0.05])
    f = EkfSlam(q0, P0, OdometryNoise())
    f.augment([_obs()])
    P_before = f.P.copy()
    u, C = np.array([0.6, 0.05, 0.02]), np.diag([1e-4, 4e-4, 1e-5])
    f.predict_increment(u, C)
    F_q, F_u = compose_jacobians(q0, u)
    assert_allclose(f.x[:3], compose(q0, u))
    assert_allclose(f.P[:3, :3], F_q @ P_before[:3, :3] @ F_q.T + F_u @ C @ F_u.T, atol=1e-14)
    assert_allclose(f.P[:3, 3:], F_q @ P_before[:3, 3:], atol=1e-14)
    assert_allclose(f.P[3:, 3:], P_before[3:, 3:])


def _obs():
    from roverslam.datasets.records import RangeBearing

    return RangeBearing(t=0.0, range=10.0, bearing=0.2, covariance=np.diag([0.02**2, 0.005**2]))


def test_fuse_with_one_wheel_sample_and_the_information_form() -> None:
    # one wheel sample: a rank-2 covariance (two noise inputs, three outputs): still fused
    noise = OdometryNoise()
    steps = (OdometryStep(t=60.0, dt=60.0, distance=0.7, yaw=0.02),)
    u_w, C_w, *_ = wheel_increment(steps, 0.0, noise)
    assert np.linalg.matrix_rank(C_w) == 2
    u_l, C_l = np.array([0.66, 0.01, 0.015]), np.diag([0.01, 0.01, 1e-3]) ** 2
    u, C = fuse(u_w, C_w, u_l, C_l)
    assert np.all(np.isfinite(u)) and np.all(np.linalg.eigvalsh(C) > -1e-15)
    assert u[0] == pytest.approx(0.66, abs=0.01)  # the LIDAR's 1 cm beats the wheel's 3 cm
    # both invertible: the information-weighted mean
    Ca, Cb = np.diag([0.04, 0.09, 0.01]), np.diag([0.01, 0.01, 0.04])
    a, b = np.array([1.0, 0.5, 0.1]), np.array([0.8, 0.7, 0.2])
    u, C = fuse(a, Ca, b, Cb)
    Ia, Ib = np.linalg.inv(Ca), np.linalg.inv(Cb)
    assert_allclose(C, np.linalg.inv(Ia + Ib), atol=1e-12)
    assert_allclose(u, C @ (Ia @ a + Ib @ b), atol=1e-12)


def test_a_lidar_increment_that_disagrees_with_the_wheels_is_not_fused() -> None:
    from roverslam.slam.estimate import Epoch
    from roverslam.slam.increment import AGREEMENT_D2, consistency_d2, lidar_motion_inputs

    Ca, Cb = np.diag([0.04, 0.09, 0.01]), np.diag([0.01, 0.01, 0.04])
    a, b = np.array([1.0, 0.5, 0.1]), np.array([0.8, 0.7, 0.2])
    d = b - a
    assert consistency_d2(a, Ca, b, Cb) == pytest.approx(d @ np.linalg.solve(Ca + Cb, d))
    # an unconstrained direction of b does not count; the yaw difference wraps
    Cb_inf = np.diag([0.01, np.inf, 0.04])
    assert consistency_d2(a, Ca, b, Cb_inf) == pytest.approx(0.2**2 / 0.05 + 0.1**2 / 0.05)
    wrapped = np.array([1.0, 0.5, 0.1 + 2 * np.pi])
    assert consistency_d2(a, Ca, wrapped, Cb) == pytest.approx(0.0, abs=1e-12)
    # one wheel sample of 0.7 m at a 0.02 rad heading; the LIDAR agrees, then turns 20 deg
    noise = OdometryNoise()
    steps = (OdometryStep(t=60.0, dt=60.0, distance=0.7, yaw=0.02),)
    ep = Epoch(t=60.0, odometry=steps, observations=())
    C_l = np.diag([0.03, 0.03, 0.002]) ** 2
    good = (np.array([0.68, 0.01, 0.02]), C_l)
    bad = (np.array([0.68, 0.01, 0.02 + np.radians(20.0)]), C_l)
    u_w, C_w, *_ = wheel_increment(steps, 0.0, noise)
    assert consistency_d2(u_w, C_w, *bad) > AGREEMENT_D2 > consistency_d2(u_w, C_w, *good)
    out = lidar_motion_inputs([ep, ep, ep], [good, bad, None], noise, 0.0)
    assert out[0] is not None and out[1] is None and out[2] is None
