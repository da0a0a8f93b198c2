"""Association end to end: clutter, the truth wall, bad input, the IMU reference sample."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from roverslam.datasets.records import RangeBearing
from roverslam.slam import metrics as M
from roverslam.slam.association import Gating
from roverslam.slam.dead_reckoning import run_dead_reckoning
from roverslam.slam.ekf import EkfOptions, run_ekf
from roverslam.slam.estimate import Epoch, EstimationError, epochs_from_frames
from roverslam.slam.graph import GraphOptions, run_graph
from roverslam.slam.motion import OdometryNoise

from roverslam.synthetic import synthetic_dataset
from tests.slam.loops import square_loop_dataset
from tests.slam.scoring import truth_ids, with_clutter

P0 = np.diag([5.0**2, 5.0**2, np.deg2rad(0.001) ** 2])  # paper Sec. IV
NOISE = OdometryNoise()


def _estimate(name: str, epochs, q0, ids=None, gating: Gating | None = None):
    gating = gating or Gating()
    family, _, assoc = name.partition("-")
    if family == "ekf":
        opt = EkfOptions(association=assoc, gating=gating)  # type: ignore[arg-type]
        return run_ekf(epochs, q0, P0, NOISE, opt, seed=3, ids=ids)
    o = GraphOptions(family, assoc, gating, online_marginals=False)  # type: ignore[arg-type]
    return run_graph(epochs, q0, P0, NOISE, o, ids=ids)


@pytest.fixture(scope="module")
def cluttered():
    ds = synthetic_dataset(seed=7, n_epochs=80)
    epochs, ids = with_clutter(epochs_from_frames(ds), truth_ids(ds), seed=8)
    q0 = ds.groundtruth.planar[0] + np.random.default_rng(9).multivariate_normal(np.zeros(3), P0)
    oracle = _estimate("ekf-oracle", epochs, q0, ids)
    return ds, epochs, ids, q0, oracle


@pytest.mark.parametrize("name", ["ekf-jcbb", "isam2-jcbb", "ekf-nn"])
def test_association_with_clutter_is_precise_and_maps_no_clutter(cluttered, name) -> None:
    ds, epochs, ids, q0, oracle = cluttered
    n_clutter = sum(i is None for e in ids for i in e)
    assert n_clutter >= 80  # 1-2 per epoch
    est = _estimate(name, epochs, q0)
    s = M.association_scores(est.associations, ids, len(est.landmark_xy))
    assert s["association_precision"] >= 0.99 and s["association_recall"] >= 0.95, s
    assert s["landmarks_clutter"] == 0 and s["rocks_split"] == 0
    rocks = np.array([r.centre[:2] for r in ds.landmarks])
    truth = ds.groundtruth.planar
    To = M.origin_alignment(est.poses, truth)
    err = M.position_errors(M.apply_se2(To, est.poses), truth)[-1]
    err_oracle = M.position_errors(
        M.apply_se2(M.origin_alignment(oracle.poses, truth), oracle.poses), truth
    )[-1]
    # the graph adds a confirmed landmark's earlier sightings, the EKF holds it in its state
    # from first sight: either way the map is anchored at the first epoch, as the oracle's is.
    # Origin-aligned final error within 5 cm of the oracle EKF's, every landmark within 1 m of
    # a rock.
    assert err < err_oracle + 0.05, (err, err_oracle)
    assert M.map_assignment(est.landmark_xy, rocks, To)["map_unassigned"] == 0
    c = est.notes["counts"]
    assert est.notes["association"] == name.split("-")[1]
    assert (est.notes["confirm_hits"], est.notes["confirm_window"]) == (2, 10)
    assert c["tentative_started"] >= c["confirmed"] == len(est.landmark_xy)
    # clutter is never confirmed: it expires, unless first seen within the last window
    old = sum(i is None for e in ids[: -est.notes["confirm_window"]] for i in e)
    assert c["expired"] >= 0.9 * old


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ekf-jcbb", "ekf-nn", "isam2-jcbb", "lm-jcbb", "isam2-nn"])
def test_the_truth_stream_cannot_reach_a_non_oracle_estimator(cluttered, name) -> None:
    ds, epochs, ids, q0, _ = cluttered
    epochs, ids = epochs[:40], ids[:40]
    rng = np.random.default_rng(0)
    shuffled = [list(rng.permutation(np.array(i, dtype=object))) for i in ids]
    a = _estimate(name, epochs, q0, ids)
    b = _estimate(name, epochs, q0, shuffled)
    c = _estimate(name, epochs, q0, None)
    assert np.array_equal(a.poses, b.poses) and np.array_equal(a.poses, c.poses)
    assert all(np.array_equal(x, y) for x, y in zip(a.associations, b.associations, strict=True))
    # the wall can fail: the oracle does read them
    o1 = _estimate(name.split("-")[0] + "-oracle", epochs, q0, ids)
    o2 = _estimate(name.split("-")[0] + "-oracle", epochs, q0, shuffled)
    assert not np.array_equal(o1.poses, o2.poses)


@pytest.mark.parametrize("name", ["ekf-oracle", "isam2-oracle"])
def test_oracle_needs_ids_and_rejects_clutter(cluttered, name) -> None:
    ds, epochs, ids, q0, _ = cluttered
    with pytest.raises(ValueError, match="ids"):
        _estimate(name, epochs[:5], q0, None)
    est = _estimate(name, epochs[:20], q0, ids[:20])
    for a, i in zip(est.associations, ids[:20], strict=True):
        assert all(aj == -1 for aj, ij in zip(a, i, strict=True) if ij is None)
    assert est.notes["counts"]["tentative_started"] == 0


def test_a_tiny_jcbb_budget_falls_back_to_nn_and_is_counted(cluttered) -> None:
    ds, epochs, ids, q0, _ = cluttered
    est = _estimate("ekf-jcbb", epochs[:20], q0, gating=Gating(max_nodes=3))
    assert est.notes["counts"]["jcbb_fallbacks"] > 0
    assert est.notes["gates"]["max_nodes"] == 3
    full = _estimate("ekf-jcbb", epochs[:20], q0)
    assert full.notes["counts"]["jcbb_fallbacks"] == 0
    assert full.notes["counts"]["jcbb_max_nodes"] > 3


@pytest.mark.parametrize("name", ["ekf-jcbb", "isam2-jcbb", "ekf-oracle"])
def test_empty_epochs_and_nonfinite_observations_keep_predicting(cluttered, name) -> None:
    ds, epochs, ids, q0, _ = cluttered
    bad, bad_ids, n_bad = [], [], 0
    for k, (e, i) in enumerate(zip(epochs[:40], ids[:40], strict=True)):
        obs, ii = list(e.observations), list(i)
        if 10 <= k < 15:
            obs, ii = [], []
        elif k % 3 == 0:
            o = obs[0]
            obs[0] = RangeBearing(o.t, float("nan"), o.bearing, o.covariance)
            obs.append(RangeBearing(o.t, 10.0, float("inf"), o.covariance))
            ii.append(ii[0])
            n_bad += 2
        bad.append(Epoch(e.t, e.odometry, tuple(obs)))
        bad_ids.append(ii)
    est = _estimate(name, bad, q0, bad_ids)
    assert est.notes["counts"]["dropped_nonfinite"] == n_bad
    assert np.all(np.isfinite(est.poses))
    for k, (a, e) in enumerate(zip(est.associations, bad, strict=True)):
        assert len(a) == len(e.observations)
        for aj, o in zip(a, e.observations, strict=True):
            assert aj == -1 or np.isfinite(o.range + o.bearing)
        if 10 <= k < 15:
            assert len(a) == 0
    truth = ds.groundtruth.planar[:40]
    To = M.origin_alignment(est.poses, truth)
    tol_m = 0.5
    if name == "ekf-jcbb":  # the delayed insertion's map rotation (see the clutter test)
        tol_m += M.distance_travelled(truth)[-1] * 3 * np.deg2rad(0.8) * np.sqrt(2)
    assert M.position_errors(M.apply_se2(To, est.poses), truth).max() < tol_m


@pytest.mark.parametrize("name", ["ekf-oracle", "ekf-jcbb", "isam2-oracle"])
def test_a_singular_innovation_covariance_names_the_epoch(name) -> None:
    ds = square_loop_dataset(noise_free=True)
    zero = np.zeros((2, 2))
    epochs = [
        dataclasses.replace(
            e, observations=tuple(dataclasses.replace(o, covariance=zero) for o in e.observations)
        )
        for e in epochs_from_frames(ds)
    ]
    noise = OdometryNoise(0.0, 0.0)
    opt = EkfOptions(association=name.split("-")[1])  # type: ignore[arg-type]
    q0 = ds.groundtruth.planar[0]
    with pytest.raises(EstimationError, match=r"epoch \d+ \(t = \d+\.\d+ s\)") as e:
        if name.startswith("ekf"):
            run_ekf(epochs, q0, np.zeros((3, 3)), noise, opt, ids=truth_ids(ds))
        else:
            run_graph(epochs, q0, P0, noise, GraphOptions(association="oracle"), ids=truth_ids(ds))
    if name == "ekf-oracle":  # inserted at epoch 0, first re-observed at epoch 1
        assert "epoch 1 (t = 60.000 s)" in str(e.value)


@pytest.mark.parametrize("name", ["dr", "ekf-jcbb", "ekf-oracle", "isam2-jcbb", "lm-oracle"])
def test_the_start_heading_from_p0_survives_the_imu_reference_sample(name) -> None:
    # the IMU's reference reading at t = 0 is the true heading (0, noise-free); the start
    # drawn from P0 is 0.05 rad off. The reference sample must set the yaw the increments are
    # taken from, not turn the rover onto the IMU's heading.
    ds = square_loop_dataset(noise_free=True)
    assert ds.odometry[0].dt == 0.0
    epochs = epochs_from_frames(ds)
    q0 = ds.groundtruth.planar[0] + [0.3, -0.2, 0.05]
    if name == "dr":
        est = run_dead_reckoning(epochs, q0, P0, NOISE)
    else:
        est = _estimate(name, epochs, q0, truth_ids(ds))
    assert est.poses[0, 2] == pytest.approx(q0[2], abs=1e-6)
    # and the heading offset persists (unobservable from relative sensors)
    assert np.median(est.poses[:, 2] - ds.groundtruth.planar[:, 2]) == pytest.approx(0.05, abs=1e-3)


@pytest.mark.parametrize("name", ["ekf-jcbb", "isam2-jcbb"])
def test_the_ambiguity_rule_keeps_the_synthetic_association(cluttered, name) -> None:
    # the synthetic rocks lie metres apart against centimetres of noise: an observation is
    # never inside two gates, and the rule (on for Victoria Park, roverslam/realdata/) pairs
    # exactly what the default does, clutter included
    _, epochs, ids, q0, _ = cluttered
    off = _estimate(name, epochs, q0)
    on = _estimate(name, epochs, q0, gating=Gating(ambiguity_d2=4.0))
    for a, b in zip(off.associations, on.associations, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(off.poses, on.poses)
