"""Metrics against hand-computed values (a known offset, a known rotation)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from numpy.testing import assert_allclose
from roverslam.slam import metrics as M
from scipy.stats import chi2


def _straight(n: int = 11, step: float = 10.0) -> np.ndarray:
    return np.column_stack([np.arange(n) * step, np.zeros(n), np.zeros(n)])


def test_a_known_offset() -> None:
    truth = _straight()
    est = truth + [3.0, 4.0, 0.0]  # 5 m everywhere
    m = M.trajectory_metrics(est, truth)
    assert m["final_error_m"] == pytest.approx(5.0)
    assert m["ate_rmse_m"] == pytest.approx(5.0)
    assert m["final_error_origin_m"] == pytest.approx(0.0, abs=1e-12)
    assert m["ate_se2_rmse_m"] == pytest.approx(0.0, abs=1e-9)
    assert m["rpe_10m"] == pytest.approx(0.0, abs=1e-12)


def test_error_vs_distance_by_hand() -> None:
    # truth every 4 m along x; the estimate 3 m off at the start and drifting 1 m in y per step
    n = 8
    truth = np.column_stack([4.0 * np.arange(n), np.zeros(n), np.zeros(n)])
    est = truth + np.column_stack([np.full(n, 3.0), np.arange(n, dtype=float), np.zeros(n)])
    full = M.error_vs_distance(est, truth)
    assert_allclose(full["distance_m"], 4.0 * np.arange(n))
    assert_allclose(full["error_m"], np.hypot(3.0, np.arange(n)))
    assert_allclose(full["error_origin_m"], np.arange(n), atol=1e-12)  # the start offset removed
    assert_allclose(M.origin_aligned_errors(est, truth), full["error_origin_m"])
    # every 10 m: the first epochs at or past 0, 10 and 20 m (0, 12 and 20 m travelled)
    sub = M.error_vs_distance(est, truth, every_m=10.0)
    assert_allclose(sub["distance_m"], [0.0, 12.0, 20.0])
    assert_allclose(sub["error_origin_m"], [0.0, 3.0, 5.0], atol=1e-12)


def test_a_known_rotation() -> None:
    # the estimate turned 1 deg about the first pose: at 100 m the error is 2 * 100 * sin(0.5 deg)
    truth = _straight()
    a = np.deg2rad(1.0)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    est = np.column_stack([truth[:, :2] @ R.T, np.full(len(truth), a)])
    m = M.trajectory_metrics(est, truth)
    chord = 2 * 100.0 * np.sin(a / 2)
    assert m["final_error_m"] == pytest.approx(chord)
    # the first estimated pose carries the 1 deg: origin alignment rotates it away
    assert m["final_error_origin_m"] == pytest.approx(0.0, abs=1e-9)
    assert m["final_yaw_error_deg"] == pytest.approx(1.0)
    errs = 2 * np.arange(11) * 10.0 * np.sin(a / 2)
    assert m["ate_rmse_m"] == pytest.approx(np.sqrt(np.mean(errs**2)))
    assert m["ate_se2_rmse_m"] == pytest.approx(0.0, abs=1e-9)
    # origin alignment of a shifted and rotated copy undoes both
    est2 = M.apply_se2(M.se2_matrix(np.array([5.0, -2.0, 0.3])), truth)
    assert_allclose(M.apply_se2(M.origin_alignment(est2, truth), est2), truth, atol=1e-12)


def test_rpe_counts_segments_of_the_travelled_distance() -> None:
    # a 10 % scale error: each 10 m segment is measured 11 m long, so RPE(10 m) = 1 m
    truth = _straight()
    est = truth * [1.1, 1.0, 1.0]
    assert M.rpe(est, truth, 10.0) == pytest.approx(1.0)
    assert M.rpe(est, truth, 100.0) == pytest.approx(10.0)
    assert np.isnan(M.rpe(est, truth, 1000.0))
    assert_allclose(M.distance_travelled(truth), np.arange(11) * 10.0)


def test_nees_and_chi2_bounds() -> None:
    truth = np.zeros((2, 3))
    est = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.1]])
    covs = np.array([np.eye(3), np.diag([1.0, 4.0, 0.01])])
    assert_allclose(M.nees(est, covs, truth), [1.0, 2.0])
    lo, hi = M.chi2_mean_bounds(100, 2)
    assert lo == pytest.approx(chi2.ppf(0.025, 200) / 100) and hi == pytest.approx(
        chi2.ppf(0.975, 200) / 100
    )
    assert lo < 2.0 < hi
    assert M.sqrt_det(np.array([np.diag([4.0, 9.0, 1.0])]))[0] == pytest.approx(6.0)


def test_map_assignment_is_one_to_one_within_the_gate_after_alignment() -> None:
    rocks = np.array([[0.0, 10.0], [20.0, 0.0], [40.0, 40.0]])
    # two landmarks near rock 0 (a duplicate), one near rock 1, one far from every rock
    est = np.array([[0.3, 10.4], [0.2, 9.9], [20.3, 0.4], [70.0, 70.0]])
    m = M.map_assignment(est, rocks, gate_m=1.0)
    assert m["map_assigned"] == 2 and m["map_unassigned"] == 1 and m["map_near_duplicates"] == 1
    # Hungarian: rock 0 takes its nearer landmark (0.2, 9.9), so the RMSE is over 0.224 and 0.5
    assert m["map_rmse_m"] == pytest.approx(np.sqrt((0.2**2 + 0.1**2 + 0.5**2) / 2))
    T = M.se2_matrix(np.array([-0.3, -0.4, 0.0]))  # moves (20.3, 0.4) onto rock 1
    assert M.map_assignment(est[2:3], rocks, T)["map_rmse_m"] == pytest.approx(0.0, abs=1e-12)
    assert M.map_assignment(np.zeros((0, 2)), rocks)["map_unassigned"] == 0


def test_association_scores_by_hand() -> None:
    # epoch 0: obs of rocks 1, 2 and a clutter; epoch 1: rocks 1, 2 (rock 2 on the wrong landmark)
    assoc = [np.array([0, 1, -1]), np.array([0, 0])]
    ids = [(1, 2, None), (1, 2)]
    s = M.association_scores(assoc, ids, n_landmarks=2)
    # landmark 0's identity: rock 1 (2 votes of 3); landmark 1's: rock 2
    assert s["association_precision"] == pytest.approx(3 / 4)
    assert s["association_recall"] == pytest.approx(3 / 4)
    assert s["observations_of_rocks"] == 4 and s["landmarks_clutter"] == 0
    s = M.association_scores([np.array([0, 0])], [(None, None)], 1)
    assert s["landmarks_clutter"] == 1 and s["association_precision"] == 0.0


def test_segment_drift_by_hand() -> None:
    # a straight 200 m path at 1 m per pose; the estimate runs 2 % long and turns 0.01 deg/m
    n = 201
    s = np.arange(n, dtype=float)
    truth = np.column_stack([s, np.zeros(n), np.zeros(n)])
    est = np.column_stack([1.02 * s, np.zeros(n), np.zeros(n)])
    d = M.segment_drift(est, truth)
    for L in (10, 20, 50, 100):
        assert d[f"drift_t_pct_{L}m"] == pytest.approx(2.0)  # sub-paths of exactly L here
        assert d[f"drift_r_deg_per_m_{L}m"] == pytest.approx(0.0, abs=1e-12)
    # a pure heading rate: rotational error = the rate, whatever the length
    rate = np.deg2rad(0.01)
    est = truth.copy()
    est[:, 2] = rate * s
    d = M.segment_drift(est, truth, (10.0, 50.0))
    assert d["drift_r_deg_per_m_10m"] == pytest.approx(0.01)
    assert d["drift_r_deg_per_m"] == pytest.approx(0.01)
    assert M.segment_drift(truth[:5], truth[:5], (10.0,))["drift_t_pct"] is None


def _kalman_nees(rng: np.random.Generator, runs: int, epochs: int, q_model: float) -> np.ndarray:
    """A 3-D random walk observed directly: x_k = x_{k-1} + w (Q = I), z = x + v (R = I/4),
    filtered with a model Q = q_model I; per run and epoch, the NEES (3 dof)."""
    Q, R = np.eye(3), 0.25 * np.eye(3)
    out = np.zeros((runs, epochs))
    for m in range(runs):
        x, xh, P = np.zeros(3), np.zeros(3), np.zeros((3, 3))
        for k in range(epochs):
            x = x + rng.multivariate_normal(np.zeros(3), Q)
            P = P + q_model * np.eye(3)
            z = x + rng.multivariate_normal(np.zeros(3), R)
            K = P @ np.linalg.inv(P + R)
            xh = xh + K @ (z - xh)
            P = (np.eye(3) - K) @ P
            e = x - xh
            out[m, k] = e @ np.linalg.solve(P, e)
    return out


@pytest.mark.slow
def test_monte_carlo_anees_of_a_consistent_linear_gaussian_filter_is_in_its_band() -> None:
    # Bar-Shalom, Li & Kirubarajan (2001), Sec. 5.4.2: ANEES_k ~ chi^2_{nM} / M
    rng = np.random.default_rng(4)
    good = M.mc_consistency(_kalman_nees(rng, 40, 150, 1.0), 3)
    lo, hi = chi2.ppf(0.025, 3 * 40) / 40, chi2.ppf(0.975, 3 * 40) / 40
    assert_allclose(good["lo"], lo) and assert_allclose(good["hi"], hi)
    assert 0.90 <= good["fraction_inside"] <= 0.99  # about 95 % of the epochs
    assert good["average"] == pytest.approx(3.0, rel=0.05)
    bad = M.mc_consistency(_kalman_nees(rng, 40, 150, 0.25), 3)  # process noise underrated 4x
    assert bad["fraction_inside"] < 0.2 and bad["average"] > 4.0


def test_monte_carlo_anis_pools_each_epochs_observations() -> None:
    rng = np.random.default_rng(5)
    count = rng.integers(0, 4, size=(30, 200)).astype(float)  # observations per run and epoch
    sums = np.array([[rng.chisquare(2 * c) if c else 0.0 for c in row] for row in count])
    r = M.mc_consistency(sums, 2 * count)
    D = 2 * count.sum(axis=0)
    assert_allclose(r["lo"], chi2.ppf(0.025, D) / (D / 2))
    assert 0.9 <= r["fraction_inside"] <= 0.99
    assert r["pooled_lo"] < r["pooled"] < r["pooled_hi"]
    assert r["pooled"] == pytest.approx(sums.sum() / count.sum())


def _pairs_by_brute_force(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Pairwise precision and recall counted over every one of the n (n - 1) / 2 pairs."""
    both = est = true = 0
    for i, j in itertools.combinations(range(len(a)), 2):
        t = a[i] == a[j]
        e = b[i] >= 0 and b[i] == b[j]
        true += t
        est += e
        both += t and e
    return both / est, both / true


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pairwise_association_matches_counting_every_pair(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = rng.integers(0, 8, 120)
    b = np.where(rng.random(120) < 0.8, a + 10, rng.integers(-1, 12, 120))  # relabelled, noisy
    got = M.pairwise_association(a, b)
    p, r = _pairs_by_brute_force(a, b)
    assert got["pair_precision"] == pytest.approx(p, abs=1e-12)
    assert got["pair_recall"] == pytest.approx(r, abs=1e-12)
    assert got["unassociated"] == int(np.sum(b < 0))


def test_pairwise_association_by_hand() -> None:
    # five measurements of two landmarks: 3 + 1 = 4 true pairs
    a = np.array([5, 5, 5, 7, 7])
    same = M.pairwise_association(a, np.array([1, 1, 1, 0, 0]))  # relabelled only
    assert same["pair_precision"] == same["pair_recall"] == 1.0 and same["pairs_true"] == 4
    split = M.pairwise_association(a, np.array([1, 1, 2, 0, 0]))  # one landmark mapped twice
    assert split["pair_precision"] == 1.0 and split["pair_recall"] == pytest.approx(2 / 4)
    merged = M.pairwise_association(a, np.array([1, 1, 1, 1, 1]))  # two merged: 10 pairs
    assert merged["pair_recall"] == 1.0 and merged["pair_precision"] == pytest.approx(4 / 10)
    none = M.pairwise_association(a, np.full(5, -1))  # nothing associated: no pair joined
    assert none["pair_recall"] == 0.0 and none["unassociated"] == 5
    assert np.isnan(none["pair_precision"])
    with pytest.raises(ValueError, match="differ in length"):
        M.pairwise_association(a, np.zeros(4, dtype=int))
