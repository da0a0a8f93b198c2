"""Tentative landmarks: the frame change and its Jacobians, M-of-N confirmation, expiry."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from roverslam.slam.motion import observe
from roverslam.slam.tentative import TentativeMap, into_next_frame, into_next_frame_jacobians

from tests.conftest import numerical_jacobian

W = np.diag([0.02**2, np.deg2rad(0.3) ** 2])


@pytest.mark.parametrize("dpsi", [0.0, 0.3, -2.8])
def test_frame_change_jacobians_match_central_differences(dpsi: float) -> None:
    p, rel = np.array([12.0, -3.0]), np.array([0.6, 0.1, dpsi])
    A, B = into_next_frame_jacobians(p, rel)
    assert_allclose(A, numerical_jacobian(lambda p_: into_next_frame(p_, rel), p), atol=1e-7)
    assert_allclose(B, numerical_jacobian(lambda r_: into_next_frame(p, r_), rel), atol=1e-7)
    # a point seen from the moved rover: the observation model from pose rel
    assert_allclose(np.hypot(*into_next_frame(p, rel)), observe(rel, p)[0], atol=1e-12)


def _z(p_body: np.ndarray) -> np.ndarray:
    return observe(np.zeros(3), p_body)[None, :]


def test_three_hits_in_five_epochs_confirm_and_a_lone_one_expires() -> None:
    tm = TentativeMap(confirm_hits=3, confirm_window=5, gate_prob=0.999)
    rock, clutter = np.array([20.0, 5.0]), np.array([-30.0, 40.0])
    assert tm.observe(0, [0, 1], np.vstack([_z(rock), _z(clutter)]), np.array([W, W])) == []
    tm.move(np.zeros(3), np.zeros((3, 3)))
    assert tm.observe(1, [], np.zeros((0, 2)), np.zeros((0, 2, 2))) == []  # a missed epoch
    assert tm.observe(2, [4], _z(rock), np.array([W])) == []
    confirmed = tm.observe(3, [2], _z(rock + 0.01), np.array([W]))
    assert confirmed == [[(0, 0), (2, 4), (3, 2)]]
    assert tm.counts["tentative_started"] == 2 and tm.counts["confirmed"] == 1
    tm.observe(5, [], np.zeros((0, 2)), np.zeros((0, 2, 2)))
    assert tm.counts["expired"] == 1 and tm.items == []  # the clutter point, first seen at 0


def test_a_detection_outside_the_gate_starts_its_own_tentative() -> None:
    tm = TentativeMap(confirm_hits=2, confirm_window=5, gate_prob=0.999)
    tm.observe(0, [0], _z(np.array([20.0, 0.0])), np.array([W]))
    assert tm.observe(1, [0], _z(np.array([20.0, 1.0])), np.array([W])) == []  # 1 m off
    assert len(tm.items) == 2


def test_motion_carries_a_tentative_into_the_next_frame() -> None:
    tm = TentativeMap(confirm_hits=2, confirm_window=5, gate_prob=0.999)
    rock = np.array([20.0, 5.0])
    tm.observe(0, [0], _z(rock), np.array([W]))
    rel = np.array([1.0, 0.0, 0.2])
    tm.move(rel, np.diag([1e-4, 1e-4, 1e-6]))
    assert tm.observe(1, [0], observe(rel, rock)[None, :], np.array([W])) == [[(0, 0), (1, 0)]]


def test_bad_counts_are_refused() -> None:
    with pytest.raises(ValueError, match="confirm_hits"):
        TentativeMap(confirm_hits=4, confirm_window=3, gate_prob=0.999)
