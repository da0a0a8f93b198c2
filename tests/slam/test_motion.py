"""Motion (Eqs. 6-7), observation and insertion (Eqs. 8-10) Jacobians vs central differences."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from roverslam.slam.motion import (
    OdometryNoise,
    compose_odometry,
    insert,
    insertion_jacobians,
    motion,
    motion_jacobians,
    observation_jacobians,
    observe,
    observe_many,
)

from tests.conftest import numerical_jacobian


@pytest.mark.parametrize("mode", ["increment", "absolute"])
@pytest.mark.parametrize("yaw", [0.0, np.pi / 4, -3.0, 3.1])
def test_motion_jacobians_match_central_differences(mode: str, yaw: float) -> None:
    q = np.array([1.0, 2.0, yaw])
    u = np.array([0.63, 0.02]) if mode == "increment" else np.array([0.63, yaw + 0.03])
    F_q, F_v = motion_jacobians(q, u, mode)
    assert_allclose(F_q, numerical_jacobian(lambda q_: motion(q_, u, mode), q), atol=1e-7)
    assert_allclose(F_v, numerical_jacobian(lambda u_: motion(q, u_, mode), u), atol=1e-7)


def test_motion_follows_the_chord_of_an_arc() -> None:
    # a quarter circle of radius R: arc pi R / 2 ends at (R, R) from (0, 0) heading +x; the
    # midpoint model moves along the chord direction (45 deg), by the arc length d
    R = 2.0
    q = motion(np.zeros(3), np.array([np.sqrt(2) * R, np.pi / 2]))
    assert_allclose(q, [R, R, np.pi / 2], atol=1e-12)


@pytest.mark.parametrize("yaw", [0.0, 1.0, -2.5])
def test_observation_jacobians_match_central_differences(yaw: float) -> None:
    q, l = np.array([1.0, -2.0, yaw]), np.array([7.0, 3.0])
    H_q, H_l = observation_jacobians(q, l)
    assert_allclose(H_q, numerical_jacobian(lambda q_: observe(q_, l), q), atol=1e-7)
    assert_allclose(H_l, numerical_jacobian(lambda l_: observe(q, l_), l), atol=1e-7)
    z, Hq_m, Hl_m = observe_many(q, l[None, :])
    assert_allclose(z[0], observe(q, l))
    assert_allclose(Hq_m[0], H_q)
    assert_allclose(Hl_m[0], H_l)


@pytest.mark.parametrize("yaw", [0.0, 2.0, -1.2])
def test_insertion_jacobians_match_central_differences(yaw: float) -> None:
    q, z = np.array([1.0, -2.0, yaw]), np.array([12.0, 0.7])
    G_q, G_z = insertion_jacobians(q, z)
    assert_allclose(G_q, numerical_jacobian(lambda q_: insert(q_, z), q), atol=1e-6)
    assert_allclose(G_z, numerical_jacobian(lambda z_: insert(q, z_), z), atol=1e-6)
    # insertion inverts the observation (Eq. 8 against h)
    assert_allclose(observe(q, insert(q, z)), z, atol=1e-12)


def test_compose_odometry_matches_chained_motion() -> None:
    us = [np.array([0.6, 0.01]), np.array([0.7, -0.02]), np.array([0.5, 0.03])]
    rel, P = compose_odometry(us, OdometryNoise())
    q = np.zeros(3)
    for u in us:
        q = motion(q, u)
    assert_allclose(rel, q)
    assert np.all(np.linalg.eigvalsh(P) > -1e-15) and P[2, 2] == pytest.approx(
        3 * OdometryNoise().sigma_yaw_rad ** 2
    )


def test_slip_model_scales_the_distance_and_grows_its_variance_with_it() -> None:
    from roverslam.datasets.records import OdometryStep
    from roverslam.slam.motion import odometry_inputs

    nz = OdometryNoise(sigma_d_m=0.03, slip_mean=0.024, slip_sigma=0.03)
    # Eq. (5), driving: the rover moves (1 - s) of the wheel distance
    steps = [OdometryStep(0.0, 0.0, 0.0, 0.1), OdometryStep(60.0, 60.0, 0.68, 0.12)]
    (u,), yaw = odometry_inputs(steps, 0.0, "increment", nz.slip_mean)
    assert u[0] == pytest.approx(0.68 * (1 - 0.024)) and u[1] == pytest.approx(0.02)
    assert yaw == pytest.approx(0.12)
    assert nz.V_at(0.0)[0, 0] == pytest.approx(0.03**2)
    assert nz.V_at(2.0)[0, 0] == pytest.approx(0.03**2 + (0.03 * 2.0) ** 2)
    assert_allclose(OdometryNoise().V_at(5.0), OdometryNoise().V)  # the paper's: no slip term
    # the composed covariance grows with the slip spread, along the direction of travel
    _, C0 = compose_odometry([np.array([1.0, 0.0])] * 5, OdometryNoise())
    _, C1 = compose_odometry([np.array([1.0, 0.0])] * 5, nz)
    assert C1[0, 0] == pytest.approx(C0[0, 0] + 5 * 0.03**2)


@pytest.mark.parametrize("yaw", [0.0, np.pi / 4, -3.0])
@pytest.mark.parametrize("slip", [0.0, 0.2, 0.7])
def test_slip_state_jacobians_match_central_differences(yaw: float, slip: float) -> None:
    from roverslam.slam.motion import motion_slip, motion_slip_jacobians

    q = np.array([1.0, 2.0, yaw, slip])
    u = np.array([0.68, 0.03])
    F_q, F_v = motion_slip_jacobians(q, u)
    assert_allclose(F_q, numerical_jacobian(lambda q_: motion_slip(q_, u), q), atol=1e-7)

    def with_noise(v: np.ndarray) -> np.ndarray:
        out = motion_slip(q, u + v[:2])
        out[3] += v[2]
        return out

    assert_allclose(F_v, numerical_jacobian(with_noise, np.zeros(3)), atol=1e-7)
    # the state's slip scales the distance (Eq. 5): s = 0 is the paper's motion
    assert_allclose(motion_slip(np.r_[q[:3], 0.0], u)[:3], motion(q[:3], u))


@pytest.mark.slow
def test_side_slip_covariance_matches_a_monte_carlo_of_sideways_motion() -> None:
    """A rover that slips sideways by n_lat ~ N(0, (sigma_lat d)^2) per sample across its
    mid-sample heading (``Estimation.slip_lateral_sigma``, datasets/config/), beside the wheel
    and IMU noise of Eq. (7): the propagated covariance (``compose_odometry``) matches the
    spread of 4000 simulated end poses, and leaving the side slip out underestimates it."""
    from roverslam.slam.motion import lateral_covariance

    nz = OdometryNoise(sigma_d_m=0.01, sigma_yaw_rad=0.002, slip_lateral_sigma=0.05)
    us = [np.array([0.7, 0.05])] * 12
    q_mean, C = compose_odometry(us, nz)
    _, C_no = compose_odometry(us, OdometryNoise(sigma_d_m=0.01, sigma_yaw_rad=0.002))
    rng = np.random.default_rng(3)
    ends = []
    for _ in range(4000):
        q = np.zeros(3)
        for u in us:
            v = u + rng.normal(0.0, [nz.sigma_d_m, nz.sigma_yaw_rad])
            mid = q[2] + 0.5 * v[1]
            q = motion(q, v, "increment")
            q[:2] += rng.normal(0.0, nz.slip_lateral_sigma * u[0]) * np.array(
                [-np.sin(mid), np.cos(mid)]
            )
        ends.append(q)
    C_mc = np.cov(np.array(ends).T)
    assert_allclose(np.array(ends).mean(axis=0), q_mean, atol=0.01)
    assert_allclose(C, C_mc, rtol=0.1, atol=2e-6)
    assert C_no[1, 1] < 0.5 * C_mc[1, 1]  # without the side slip: far too confident across
    # the term itself: (sigma_lat d)^2 along the normal of the mid heading, nothing in yaw
    q, u = np.array([0.0, 0.0, 0.3]), np.array([2.0, 0.2])
    L = lateral_covariance(q, u, nz, "increment")
    n = np.array([-np.sin(0.4), np.cos(0.4), 0.0])
    assert_allclose(L, (0.05 * 2.0) ** 2 * np.outer(n, n), atol=1e-15)
    assert_allclose(lateral_covariance(q, u, OdometryNoise(), "increment"), np.zeros((3, 3)))
