"""Proprioception: the IMU's reference sample at t = 0, increments after the truth, the tilt
noise the scenario states, and the same bits from the same seed."""

from __future__ import annotations

import math

import numpy as np
import pytest
from roverslam.datasets.config import Scenario
from roverslam.datasets.geometry import rpy_to_matrix, se3
from roverslam.sim.sensors import odometry_stream, roll_pitch

T_END_S = 6000.0


def _truth(period_s: float = 60.0):
    """Dense truth at 1 s: a rover driving 1 cm/s, turning, rolling and pitching slowly."""
    t = np.arange(0.0, T_END_S + 1.0)
    d = 0.01 * t
    yaw = 0.4 + 3e-4 * t + 0.05 * np.sin(t / 300.0)  # starts at 0.4 rad, not 0
    roll = 0.05 * np.sin(t / 500.0)
    pitch = -0.03 + 0.04 * np.cos(t / 700.0)
    return t, d, yaw, (t, roll, pitch)


def _sensors(period_s: float = 60.0, sigma_d_m: float = 0.03, **imu):
    odo = {"period_s": period_s, "sigma_d_m": sigma_d_m}
    return Scenario.model_validate({"sensors": {"odometry": odo, "imu": imu}}).sensors


def _bits(steps) -> bytes:
    return np.array([[s.t, s.dt, s.distance, s.yaw, s.roll, s.pitch] for s in steps]).tobytes()


def test_the_first_sample_is_the_imus_reference_reading() -> None:
    t, d, yaw, att = _truth()
    steps = odometry_stream(t, d, yaw, _sensors(), np.random.default_rng(1), attitude=att)
    ref = steps[0]
    assert (ref.t, ref.dt, ref.distance) == (0.0, 0.0, 0.0)
    assert ref.yaw != yaw[0]  # a reading: noise drawn, not the true initial heading
    assert abs(ref.yaw - yaw[0]) < 5 * math.radians(0.8)
    assert all(s.dt == 60.0 for s in steps[1:]) and steps[1].t == 60.0
    assert len(steps) == 101
    # the reading's error has sigma_psi (400 seeds: std's relative standard error 3.5 %)
    err = [
        odometry_stream(t, d, yaw, _sensors(), np.random.default_rng(s))[0].yaw - yaw[0]
        for s in range(400)
    ]
    assert np.std(err) == pytest.approx(math.radians(0.8), rel=0.15)
    assert abs(np.mean(err)) < 4 * math.radians(0.8) / math.sqrt(400)


def test_a_run_shorter_than_a_period_has_only_the_reference() -> None:
    t = np.arange(0.0, 30.0)
    steps = odometry_stream(t, 0.01 * t, 0.0 * t, _sensors(), np.random.default_rng(0))
    assert len(steps) == 1 and (steps[0].t, steps[0].dt, steps[0].distance) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("mode", ["increment", "absolute"])
def test_noise_free_samples_are_the_truth(mode: str) -> None:
    t, d, yaw, att = _truth()
    cfg = _sensors(sigma_yaw_deg=0.0, sigma_tilt_deg=0.0, sigma_d_m=0.0, yaw_mode=mode)
    steps = odometry_stream(t, d, yaw, cfg, np.random.default_rng(0), attitude=att)
    ts = np.array([s.t for s in steps])
    np.testing.assert_array_equal(ts, 60.0 * np.arange(101))
    wrap = np.vectorize(lambda a: math.remainder(a, 2 * math.pi))
    np.testing.assert_allclose(wrap([s.yaw for s in steps] - np.interp(ts, t, yaw)), 0, atol=1e-12)
    np.testing.assert_allclose([s.distance for s in steps[1:]], 0.6, atol=1e-12)
    np.testing.assert_allclose([s.roll for s in steps], np.interp(ts, *att[:2]), atol=1e-15)
    np.testing.assert_allclose([s.pitch for s in steps], np.interp(ts, att[0], att[2]), atol=1e-15)


def test_increments_after_the_reference_follow_the_truth() -> None:
    t, d, yaw, _ = _truth()
    sig = math.radians(0.8)
    steps = odometry_stream(t, d, yaw, _sensors(), np.random.default_rng(3))
    ts = np.array([s.t for s in steps])
    meas = np.unwrap([s.yaw for s in steps])
    # each increment is the true one plus N(0, sigma_psi): no jump after the reference, no bias
    e = np.diff(meas) - np.diff(np.interp(ts, t, yaw))
    assert len(e) == 100
    assert np.std(e) == pytest.approx(sig, rel=0.3)
    assert abs(np.mean(e)) < 4 * sig / math.sqrt(len(e))
    assert np.max(np.abs(e)) < 5 * sig


@pytest.mark.parametrize("sigma_tilt_deg", [0.2, 1.0])
def test_roll_and_pitch_carry_the_configured_noise(sigma_tilt_deg: float) -> None:
    t, d, yaw, att = _truth()
    cfg = _sensors(period_s=1.0, sigma_tilt_deg=sigma_tilt_deg)
    steps = odometry_stream(t, d, yaw, cfg, np.random.default_rng(5), attitude=att)
    assert len(steps) == 6001
    ts = np.array([s.t for s in steps])
    er = np.array([s.roll for s in steps]) - np.interp(ts, att[0], att[1])
    ep = np.array([s.pitch for s in steps]) - np.interp(ts, att[0], att[2])
    sig, n = math.radians(sigma_tilt_deg), len(er)
    # 6001 draws: the sample std's relative standard error is 1/sqrt(2n) ~ 0.9 %; 5 % is > 5 of
    # them, the mean's bound 4 standard errors; independent errors (correlation < 4/sqrt(n))
    for e in (er, ep):
        assert np.std(e) == pytest.approx(sig, rel=0.05)
        assert abs(np.mean(e)) < 4 * sig / math.sqrt(n)
    assert abs(np.corrcoef(er, ep)[0, 1]) < 4 / math.sqrt(n)
    assert abs(np.corrcoef(er[1:], er[:-1])[0, 1]) < 4 / math.sqrt(n)  # not integrated


def test_without_attitude_roll_and_pitch_are_not_measured() -> None:
    t, d, yaw, _ = _truth()
    steps = odometry_stream(t, d, yaw, _sensors(), np.random.default_rng(0))
    assert all(math.isnan(s.roll) and math.isnan(s.pitch) for s in steps)


def test_same_seed_same_bits_other_seed_other_noise() -> None:
    t, d, yaw, att = _truth()
    cfg = _sensors()
    a, b, c = (
        odometry_stream(t, d, yaw, cfg, np.random.default_rng(s), attitude=att) for s in (7, 7, 8)
    )
    assert _bits(a) == _bits(b)
    assert _bits(a) != _bits(c)
    assert [s.t for s in a] == [s.t for s in c]  # the noise differs, not the sampling


def test_roll_pitch_are_the_zyx_angles_of_the_poses() -> None:
    rpy = [(0.0, 0.0, 0.0), (0.1, -0.2, 2.5), (-0.3, 0.25, -3.0), (0.05, 1.2, 0.7)]
    poses = np.stack([se3(rpy_to_matrix(r, p, y), [1.0, 2.0, 3.0]) for r, p, y in rpy])
    roll, pitch = roll_pitch(poses)
    np.testing.assert_allclose(roll, [r for r, _, _ in rpy], atol=1e-12)
    np.testing.assert_allclose(pitch, [p for _, p, _ in rpy], atol=1e-12)
