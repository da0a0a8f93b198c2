"""The EKF's vehicle-block models (slam/ekf_models.py) and its landmark book: every analytic
Jacobian against central differences, the models' bounds, the book's M-of-N rule."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from roverslam.datasets.geometry import wrap_angle
from roverslam.slam.ekf_landmarks import LandmarkBook
from roverslam.slam.ekf_models import SLIP_BOUNDS, MapFrame, PoseMotion, SlipMotion
from roverslam.slam.motion import OdometryNoise

from tests.conftest import numerical_jacobian

NOISE = OdometryNoise(slip_mean=0.1, slip_sigma=0.02, slip_lateral_sigma=0.01)


@pytest.mark.parametrize("mode", ["increment", "absolute"])
@pytest.mark.parametrize("yaw", [0.0, np.pi / 4, -3.0])
def test_pose_motion_jacobians_match_central_differences(mode: str, yaw: float) -> None:
    m = PoseMotion(mode)  # type: ignore[arg-type]
    q, u = np.array([1.0, 2.0, yaw]), np.array([0.6, 0.05 if mode == "increment" else yaw + 0.1])
    F_q, F_v = m.F(q, u)
    assert_allclose(F_q, numerical_jacobian(lambda q_: m.f(q_, u), q), atol=1e-7)
    assert_allclose(F_v, numerical_jacobian(lambda u_: m.f(q, u_), u), atol=1e-7)


@pytest.mark.parametrize(("yaw", "slip"), [(0.0, 0.0), (np.pi / 3, 0.3), (-2.5, 0.8)])
def test_slip_motion_jacobians_match_central_differences(yaw: float, slip: float) -> None:
    m = SlipMotion()
    q, u = np.array([1.0, 2.0, yaw, slip]), np.array([0.6, 0.05])

    def f_v(v: np.ndarray) -> np.ndarray:  # the noise: on d, on the yaw increment, s's walk
        x = m.f(q, u + v[:2])
        x[3] += v[2]
        return x

    F_q, F_v = m.F(q, u)
    assert_allclose(F_q, numerical_jacobian(lambda q_: m.f(q_, u), q), atol=1e-7)
    assert_allclose(F_v, numerical_jacobian(f_v, np.zeros(3)), atol=1e-7)


def test_slip_motion_starts_at_the_expected_slip_and_stays_in_bounds() -> None:
    m = SlipMotion(prior_sigma=0.07)
    x, P = np.zeros(4), np.zeros((4, 4))
    m.start(x, P, NOISE)
    assert x[3] == NOISE.slip_mean and P[3, 3] == pytest.approx(0.07**2, rel=1e-15)
    assert m.expected_slip((), NOISE, 0.0) == (0.0, None, 0.0)
    assert PoseMotion().expected_slip((), NOISE, 0.0) == (0.1, None, 0.0)
    for s, want in ((-0.2, SLIP_BOUNDS[0]), (1.3, SLIP_BOUNDS[1]), (0.4, 0.4)):
        x[3] = s
        m.constrain(x)
        assert x[3] == want


def test_slip_motion_noise_walks_the_slip_by_distance() -> None:
    m = SlipMotion()
    q, u = np.array([0.0, 0.0, 0.3, 0.2]), np.array([2.0, 0.0])
    Q = m.Q(q, u, NOISE, m.F(q, u)[1])
    assert Q[3, 3] == pytest.approx(NOISE.slip_walk**2 * 2.0, rel=1e-12)
    assert_allclose(Q, Q.T, atol=0.0)


def test_pose_motion_noise_takes_the_samples_slip_spread() -> None:
    m = PoseMotion()
    q, u = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0])
    F_v = m.F(q, u)[1]
    base = m.Q(q, u, NOISE, F_v)
    assert base[0, 0] == pytest.approx(0.03**2 + 0.02**2, rel=1e-12)  # V_at: sigma_d, sigma_s d
    wide = m.Q(q, u, NOISE, F_v, slip_sigma=0.1)
    assert wide[0, 0] == pytest.approx(0.03**2 + 0.1**2, rel=1e-12)


@pytest.mark.parametrize("opsi", [0.0, 1.0, -2.8])
def test_map_frame_measurement_jacobians_match_central_differences(opsi: float) -> None:
    f = MapFrame()
    q, o = np.array([3.0, -1.0, 0.4]), np.array([0.5, 0.2, opsi])
    H_q, H_o = f.H(q, o)
    assert_allclose(H_q, numerical_jacobian(lambda q_: f.h(q_, o), q), atol=1e-7)
    assert_allclose(H_o, numerical_jacobian(lambda o_: f.h(q, o_), o), atol=1e-7)
    assert_allclose(f.F(o), numerical_jacobian(f.f, o), atol=1e-9)


def _jump(q: np.ndarray, o: np.ndarray, e: np.ndarray) -> np.ndarray:
    """o' = q (+) e^-1 (+) q^-1 (+) o: the frame after an error e of the scan's pose at q."""

    def T(p: np.ndarray) -> np.ndarray:
        c, s = np.cos(p[2]), np.sin(p[2])
        return np.array([[c, -s, p[0]], [s, c, p[1]], [0.0, 0.0, 1.0]])

    M = T(q) @ np.linalg.inv(T(e)) @ np.linalg.inv(T(q)) @ T(o)
    return np.array([M[0, 2], M[1, 2], np.arctan2(M[1, 0], M[0, 0])])


@pytest.mark.parametrize("yaw", [0.0, 0.9, -2.0])
def test_map_frame_noise_jacobian_matches_central_differences(yaw: float) -> None:
    f = MapFrame()
    q, o = np.array([4.0, 1.0, yaw]), np.array([0.5, -0.3, 0.2])
    G = f.G(q, o)
    assert_allclose(G, numerical_jacobian(lambda e: _jump(q, o, e), np.zeros(3)), atol=1e-7)


def test_map_frame_measurement_in_the_filter_state() -> None:
    f = MapFrame()
    x = np.array([3.0, -1.0, 0.4, 0.01, 0.5, 0.2, 0.3, 7.0, 8.0])  # pose, slip, frame, landmark
    y = f.h(x[:3], x[4:7]) + np.array([0.1, -0.2, 0.05])
    R = np.diag([1.0, 2.0, 3.0])
    H, nu, Rk = f.measurement(x, 9, 4, y, R, (2,))
    assert H.shape == (1, 9) and Rk.tolist() == [[3.0]]
    assert nu == pytest.approx([0.05], abs=1e-12)
    full = numerical_jacobian(lambda x_: f.h(x_[:3], x_[4:7]), x)
    assert_allclose(H, full[[2]], atol=1e-7)
    o = np.array([0.0, 0.0, 3.2])
    f.constrain(o)
    assert o[2] == pytest.approx(wrap_angle(3.2), abs=1e-15)


def test_landmark_book_confirms_after_m_hits_and_expires_the_rest() -> None:
    book = LandmarkBook(confirm_hits=2, confirm_window=3)
    a = book.add(0, False, np.array([1.0, 2.0]))
    b = book.add(0, False, np.array([3.0, 4.0]))
    c = book.add(1, True, np.array([5.0, 6.0]))
    assert (a, b, c) == (0, 1, 2)
    assert book.hit(0)  # its second association confirms it
    assert book.expired(2) == []
    assert book.expired(3) == [1]  # b: provisional, three epochs after its first sighting
    assert book.uid == [0, 2] and book.confirmed == [True, True]
    assert book.counts == {"tentative_started": 2, "confirmed": 2, "expired": 1}
    slots, assoc = book.indices([np.array([0, 1, -1]), np.array([2])])
    assert slots.tolist() == [0, 1]
    assert [x.tolist() for x in assoc] == [[0, -1, -1], [1]]
