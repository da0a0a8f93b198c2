"""LIDAR odometry as a pose measurement in its drifting map frame (slam/lo_pose.py): the
Jacobians against central differences, the frame's start (the first pose, error and all),
the inputs per epoch, and a Monte Carlo check that the EKF with the map frame in its state is
consistent on a simulated run with a frame jump (Bar-Shalom, Li & Kirubarajan 2001, 5.4.2)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from roverslam.datasets.geometry import wrap_angle
from roverslam.slam.ekf import EkfOptions, EkfSlam
from roverslam.slam.increment import compose
from roverslam.slam.lo_pose import (
    LoPose,
    LoPoseModel,
    lo_pose_inputs,
    offset_jump_jacobian,
    pose_in_frame,
    pose_in_frame_jacobians,
)
from roverslam.slam.motion import OdometryNoise
from scipy.stats import chi2

from tests.conftest import numerical_jacobian


def _inverse(q: np.ndarray) -> np.ndarray:
    c, s = np.cos(q[2]), np.sin(q[2])
    return np.array([-c * q[0] - s * q[1], s * q[0] - c * q[1], -q[2]])


@pytest.mark.parametrize("yaw_o", [0.0, 0.7, -2.5])
def test_pose_in_frame_jacobians_match_central_differences(yaw_o: float) -> None:
    q, o = np.array([12.0, -3.0, yaw_o + 0.4]), np.array([2.0, 1.5, yaw_o])
    H_q, H_o = pose_in_frame_jacobians(q, o)
    assert_allclose(H_q, numerical_jacobian(lambda q_: pose_in_frame(q_, o), q), atol=1e-7)
    assert_allclose(H_o, numerical_jacobian(lambda o_: pose_in_frame(q, o_), o), atol=1e-7)


def test_pose_in_frame_inverts_composition() -> None:
    o, y = np.array([3.0, -1.0, 2.0]), np.array([4.0, 0.5, -0.3])
    assert_allclose(pose_in_frame(compose(o, y), o), y, atol=1e-12)


@pytest.mark.parametrize("yaw", [0.0, 1.2, -2.9])
def test_offset_jump_jacobian_matches_the_exact_frame_move(yaw: float) -> None:
    # o' = q (+) e^-1 (+) q^-1 (+) o: the map frame after the scan's pose took the error e
    q, o = np.array([20.0, 7.0, yaw]), np.array([1.0, -2.0, 0.3])

    def moved(e: np.ndarray) -> np.ndarray:
        return compose(compose(compose(q, _inverse(e)), _inverse(q)), o)

    J = offset_jump_jacobian(q, o)
    assert_allclose(J, numerical_jacobian(moved, np.zeros(3)), atol=1e-6)
    # and the frame so moved sees the erred pose where the rover is: y' = y (+) e
    e = np.array([0.02, -0.01, 0.004])
    y = pose_in_frame(q, o)
    assert_allclose(pose_in_frame(q, moved(e)), compose(y, e), atol=1e-12)


def test_the_frame_starts_as_the_first_pose_so_its_origin_tells_nothing() -> None:
    P0 = np.diag([25.0, 25.0, 0.01])
    ekf = EkfSlam(np.array([5.0, -3.0, 0.4]), P0, OdometryNoise(), EkfOptions(lo_frame=True))
    x, P = ekf.x.copy(), ekf.P.copy()
    ekf.lidar_pose(LoPose(np.zeros(3), np.diag([1e-6, 1e-6, 1e-8]), np.zeros((3, 3))))
    assert_allclose(ekf.x, x, atol=1e-12)
    assert_allclose(ekf.P, P, atol=1e-9)
    assert ekf.lo_nis == [pytest.approx(0.0)]
    with pytest.raises(ValueError, match="lo_frame"):
        EkfSlam(np.zeros(3), P0, OdometryNoise()).lidar_pose(LoPose(None, None, np.eye(3)))


def test_inputs_update_where_accepted_and_jump_elsewhere() -> None:
    m = LoPoseModel((0.05, 0.05, 0.002), (0.01, 0.01, 0.0001))
    y = np.arange(12.0).reshape(4, 3)
    Cw = [np.eye(3) * k for k in range(4)]
    d = np.array([0.3, 0.0, 2 * np.pi + 0.1])  # a yaw difference across the cut
    out = lo_pose_inputs(y, [False, True, False, False], Cw, [None, None, d, None], m)
    assert out[0].y is None and not np.any(out[0].C_e)  # the origin
    assert all(o.rows == (2,) for o in out)  # the yaw alone, by default
    assert_allclose(out[1].y, y[1])
    assert_allclose(out[1].R, np.diag(np.square(m.measurement_sigma)))
    assert_allclose(out[1].C_e, np.diag(np.square(m.drift_sigma)))
    dw = np.array([0.3, 0.0, 0.1])
    assert out[2].y is None and out[3].y is None
    assert_allclose(out[2].C_e, Cw[2] + np.outer(dw, dw), atol=1e-12)
    assert_allclose(out[3].C_e, Cw[3])


def _run(rng: np.random.Generator, n: int = 60, jump_at: int = 30):
    """One simulated run: noisy increments in, the map frame's poses with white noise and one
    jump of the frame (flagged, not updated) at ``jump_at``; the pose errors and NEES."""
    C = np.diag([0.02**2, 0.03**2, np.deg2rad(0.8) ** 2])  # per step: the IMU's yaw noise
    m = LoPoseModel((0.05, 0.05, np.deg2rad(0.15)), (0.0, 0.0, 0.0))
    R = np.diag(np.square(m.measurement_sigma))
    C_jump = np.diag([0.1**2, 0.1**2, np.deg2rad(2.0) ** 2])
    P0 = np.diag([1.0, 1.0, np.deg2rad(2.0) ** 2])
    q = np.zeros(3)
    q_hat = q + rng.multivariate_normal(np.zeros(3), P0)
    ekf = EkfSlam(q_hat, P0, OdometryNoise(), EkfOptions(lo_frame=True))
    y_true = np.zeros(3)  # the true pose in the (erring) map frame
    nees, nis = [], []
    for k in range(1, n):
        u = np.array([0.6, 0.0, 0.02 * np.sin(k / 5.0)])
        q = compose(q, u)
        ekf.predict_increment(u + rng.multivariate_normal(np.zeros(3), C), C)
        y_true = compose(y_true, u)
        if k == jump_at:  # the registration failed: the map frame takes its error
            y_true = compose(y_true, rng.multivariate_normal(np.zeros(3), C_jump))
            ekf.lidar_pose(LoPose(None, None, C_jump))
        else:
            y = y_true + rng.multivariate_normal(np.zeros(3), R)
            ekf.lidar_pose(LoPose(y, R, np.zeros((3, 3))))
            nis.append(ekf.lo_nis[-1])
        e = q - ekf.x[:3]
        e[2] = wrap_angle(e[2])
        nees.append(float(e @ np.linalg.solve(ekf.P[:3, :3], e)))
    return np.array(nees), np.array(nis), ekf


@pytest.mark.slow
def test_the_map_frame_filter_is_consistent_over_monte_carlo_runs() -> None:
    rng = np.random.default_rng(7)
    runs = [_run(rng) for _ in range(40)]
    nees = np.array([r[0] for r in runs])  # (M, N)
    nis = np.concatenate([r[1] for r in runs])
    M = nees.shape[0]
    lo, hi = chi2.ppf([0.025, 0.975], 3 * M) / M
    inside = np.mean((nees.mean(axis=0) >= lo) & (nees.mean(axis=0) <= hi))
    assert inside >= 0.85  # ANEES in its 95 % band at most epochs (~95 % when consistent)
    n_lo, n_hi = chi2.ppf([0.0005, 0.9995], 3 * len(nis)) / len(nis)
    assert n_lo <= nis.mean() <= n_hi  # the pose updates' NIS pools to 3 dof
    # the heading relative to the map frame stays within the map's noise, not the IMU's
    # walk (sqrt(59) x 0.8 deg uncorrected); the absolute heading keeps the start's and the
    # jump's uncertainty, which the frame carries
    ekf = runs[0][2]
    a = np.zeros(ekf.n)
    a[2], a[ekf.io + 2] = 1.0, -1.0
    assert np.rad2deg(np.sqrt(a @ ekf.P @ a)) < 0.2
    assert ekf.lo_counts == {"updates": 58, "frame_jumps": 1, "gated": 0}


def test_a_yaw_only_update_measures_the_heading_against_the_frame() -> None:
    P0 = np.diag([1.0, 1.0, np.deg2rad(1.0) ** 2])
    ekf = EkfSlam(np.zeros(3), P0, OdometryNoise(), EkfOptions(lo_frame=True))
    C = np.diag([0.02**2, 0.02**2, np.deg2rad(2.0) ** 2])
    ekf.predict_increment(np.array([1.0, 0.0, 0.0]), C)
    R = np.diag([1e-4, 1e-4, np.deg2rad(0.1) ** 2])
    x_before = ekf.x.copy()
    ekf.lidar_pose(LoPose(np.array([5.0, 5.0, np.deg2rad(1.0)]), R, np.zeros((3, 3)), (2,)))
    # the heading relative to the frame moved towards 1 deg; the measured (x, y) were ignored
    rel = np.rad2deg(ekf.x[2] - ekf.x[ekf.io + 2])
    assert 0.9 < rel < 1.0
    assert abs(ekf.x[0] - x_before[0]) < 0.05 and abs(ekf.x[1] - x_before[1]) < 0.05
    assert ekf.lo_dof == 1 and ekf.lo_nis[-1] == pytest.approx(
        np.deg2rad(1.0) ** 2 / (np.deg2rad(2.0) ** 2 + np.deg2rad(0.1) ** 2), rel=1e-6
    )


def _settled_filter() -> EkfSlam:
    """A map-frame filter that knows its heading to 0.1 deg and the frame's to 0.05 deg
    relative to it (as after a landmark update), 10 m from the frame's origin."""
    ekf = EkfSlam(
        np.zeros(3), np.diag([1e-4, 1e-4, 1e-12]), OdometryNoise(), EkfOptions(lo_frame=True)
    )
    ekf.predict_increment(np.array([10.0, 0.0, 0.0]), np.diag([1e-4, 1e-4, np.deg2rad(0.1) ** 2]))
    return ekf


def test_a_registration_that_jumps_moves_the_frame_not_the_heading() -> None:
    """A yaw step of 2 deg at one scan (a registration that slipped on a start with few
    rocks) fails the innovation gate (chi^2 1 dof at 0.999): the heading stays, the frame's
    yaw variance takes the step, and the next scans' same offset moves the frame, not the
    rover. Without the gate the filter turns the rover by a third of the step at once."""
    model = LoPoseModel()
    R = np.diag(np.square(model.measurement_sigma))
    step = np.deg2rad(2.0)
    y = np.array([10.0, 0.0, step])
    gated = _settled_filter()
    psi0, var_o = gated.x[2], gated.P[gated.io + 2, gated.io + 2]
    gated.lidar_pose(LoPose(y, R, np.zeros((3, 3)), model.rows, model.gate_d2))
    assert model.gate_d2 == pytest.approx(chi2.ppf(0.999, 1))
    assert gated.lo_counts == {"updates": 0, "frame_jumps": 1, "gated": 1}
    assert gated.x[2] == psi0
    assert gated.P[gated.io + 2, gated.io + 2] - var_o > step**2
    for _ in range(5):  # the registration keeps its offset: accepted, absorbed by the frame
        gated.lidar_pose(LoPose(y, R, np.zeros((3, 3)), model.rows, model.gate_d2))
    assert gated.lo_counts["updates"] == 5 and gated.lo_counts["gated"] == 1
    assert abs(np.rad2deg(gated.x[2] - psi0)) < 0.2
    rel = np.rad2deg(wrap_angle(gated.x[2] - gated.x[gated.io + 2]))
    assert rel == pytest.approx(2.0, abs=0.2)
    free = _settled_filter()
    free.lidar_pose(LoPose(y, R, np.zeros((3, 3)), model.rows))  # no gate
    assert np.rad2deg(free.x[2] - psi0) > 0.5  # a third of the step in one update
