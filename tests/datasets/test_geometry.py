from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from roverslam.datasets.geometry import (
    compose,
    invert,
    planar_from_se3,
    rpy_to_matrix,
    se2_between,
    se3,
    se3_from_planar,
    transform_points,
    wrap_angle,
)


@pytest.mark.parametrize("yaw", [0.0, np.pi / 4, -3.0, 3.1])
def test_planar_round_trip(yaw: float) -> None:
    T = se3_from_planar(1.0, -2.0, yaw, z=0.5)
    assert_allclose(planar_from_se3(T), [1.0, -2.0, wrap_angle(yaw)], atol=1e-12)
    assert T[2, 3] == 0.5


def test_batched_planar() -> None:
    T = se3_from_planar(np.arange(3.0), np.zeros(3), np.array([0.1, 0.2, 0.3]))
    assert T.shape == (3, 4, 4)
    assert_allclose(planar_from_se3(T)[:, 2], [0.1, 0.2, 0.3])


def test_invert_and_compose() -> None:
    T = se3(rpy_to_matrix(0.1, -0.2, 0.7), [1.0, 2.0, 3.0])
    assert_allclose(compose(T, invert(T)), np.eye(4), atol=1e-12)
    batch = np.stack([T, invert(T)])
    assert_allclose(invert(batch)[0], invert(T))
    p = np.array([[1.0, 0.0, 0.0]])
    assert_allclose(transform_points(invert(T), transform_points(T, p)), p, atol=1e-12)


def test_rpy_is_a_rotation() -> None:
    R = rpy_to_matrix(0.3, 0.2, -1.0)
    assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(R), 1.0)
    # yaw alone turns +x into (cos, sin)
    assert_allclose(rpy_to_matrix(0, 0, np.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_se2_between_known_values() -> None:
    a = np.array([1.0, 1.0, np.pi / 2])
    b = np.array([1.0, 3.0, np.pi])
    # b is 2 m straight ahead of a, turned by +90 deg
    assert_allclose(se2_between(a, b), [2.0, 0.0, np.pi / 2], atol=1e-12)


def test_wrap_angle_range() -> None:
    a = wrap_angle(np.linspace(-20, 20, 101))
    assert np.all(a >= -np.pi) and np.all(a < np.pi)
