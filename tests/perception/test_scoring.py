"""Perception scores on tiny hand-built label arrays: the counts, the ratios and the tables
are worked out by hand in each test."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from roverslam.datasets.errors import DatasetError
from roverslam.datasets.records import Landmark
from roverslam.perception.clustering import EuclideanParams, detect_euclidean, euclidean_clusters
from roverslam.perception.evaluation import ScanTruth, score_scan
from roverslam.perception.landmarks import Detection
from roverslam.perception.scoring import (
    RETURN_BINS,
    class_scores,
    detection_summary,
    from_semantic_kitti,
    ground_counts,
    instance_counts,
    instances_from_supports,
    nees_band,
    rock_point_counts,
)


def test_semantic_kitti_labels_decode_class_and_instance() -> None:
    # datasets/format.py: lower 16 bits the class (72 ground, 99 rock), upper 16 the rock id
    raw = np.array([72, (3 << 16) | 99, (7 << 16) | 99, 72, (65535 << 16) | 99], np.uint32)
    assert_array_equal(from_semantic_kitti(raw), [0, 3, 7, 0, 65535])


def test_semantic_kitti_labels_of_another_class_are_refused_naming_the_point() -> None:
    with pytest.raises(DatasetError, match="point 2: class 40"):
        from_semantic_kitti(np.array([72, 99, 40], np.uint32))


def test_ground_scores_of_a_hand_counted_scan() -> None:
    labels = np.array([0, 0, 0, 0, 5, 5, 0, 5], np.uint32)
    pred = np.array([1, 1, 1, 0, 1, 0, 1, 0], bool)
    rng_m = np.array([1.0, 2.0, 15.0, 15.0, 15.0, 25.0, 25.0, 90.0])
    s = ground_counts(pred, labels, rng_m).scores()
    # tp: points 0, 1, 2, 6; fp: point 4; fn: point 3
    assert (s["tp"], s["fp"], s["fn"]) == (4, 1, 1)
    assert s["precision"] == pytest.approx(0.8)
    assert s["recall"] == pytest.approx(0.8)
    assert s["f1"] == pytest.approx(0.8)
    assert s["iou"] == pytest.approx(4 / 6)
    rows = {(r["lo"], r["hi"]): r for r in s["by_range"]}
    assert rows[(0.0, 10.0)]["f1"] == 1.0  # points 0, 1: both ground, both found
    assert rows[(10.0, 20.0)]["precision"] == pytest.approx(0.5)  # 2 right, 4 wrongly ground
    assert rows[(10.0, 20.0)]["recall"] == pytest.approx(0.5)  # 2 found, 3 missed
    assert rows[(20.0, 30.0)]["iou"] == 1.0  # point 6 found, point 5 (rock) left out
    assert rows[(60.0, 80.0)]["f1"] is None  # no point there: undefined, not 0


def test_counts_add_up_to_the_pooled_points() -> None:
    rng = np.random.default_rng(3)
    labels = rng.integers(0, 3, 200).astype(np.uint32)
    pred = rng.random(200) < 0.6
    r = rng.uniform(0, 80, 200)
    whole = ground_counts(pred, labels, r)
    halves = ground_counts(pred[:90], labels[:90], r[:90]) + ground_counts(
        pred[90:], labels[90:], r[90:]
    )
    assert whole.scores() == halves.scores()


def test_class_scores_are_undefined_without_points() -> None:
    assert class_scores(0, 0, 0) == {"precision": None, "recall": None, "f1": None, "iou": None}
    assert class_scores(0, 3, 0)["precision"] == 0.0


def test_rock_point_iou_and_instances() -> None:
    # rock 3 has points 0-3, rock 7 points 4-8, points 9-11 are ground
    labels = np.array([3, 3, 3, 3, 7, 7, 7, 7, 7, 0, 0, 0], np.uint32)
    supports = [np.array([0, 1, 2, 9]), np.array([4, 5])]  # IoU 3/5 = 0.6 and 2/5 = 0.4
    inst = instances_from_supports(supports, len(labels))
    assert_array_equal(inst, [0, 0, 0, -1, 1, 1, -1, -1, -1, 0, -1, -1])
    c = instance_counts(inst, labels).scores()
    assert (c["true"], c["predicted"], c["matched"]) == (2, 2, 1)
    assert c["recall"] == 0.5 and c["precision"] == 0.5
    p = rock_point_counts(inst >= 0, labels, np.ones(len(labels))).scores()
    assert (p["tp"], p["fp"], p["fn"]) == (5, 1, 4)
    assert p["iou"] == pytest.approx(0.5)


def test_instances_at_exactly_half_iou_do_not_match() -> None:
    # Kirillov et al. (2019): matches strictly above IoU 0.5 are unique
    labels = np.array([4, 4, 0, 0], np.uint32)
    inst = np.array([0, 0, 0, 0])  # IoU 2/4
    assert instance_counts(inst, labels).matched == 0


def _truth(returns, found) -> ScanTruth:
    n = len(returns)
    f = np.asarray(found, bool)
    return ScanTruth(
        rock_range_m=np.linspace(5.0, 35.0, n),
        rock_diameter_m=np.full(n, 0.5),
        rock_returns=np.asarray(returns, np.int64),
        rock_found=f,
        rock_error_m=np.where(f, 0.1, np.nan),
        det_range_m=np.full(int(f.sum()), 10.0),
        det_matched=np.ones(int(f.sum()), bool),
        det_nees=np.full(int(f.sum()), 2.0),
    )


def test_detection_population_by_returns() -> None:
    assert RETURN_BINS == (1, 5, 10, 20)
    scans = [_truth([0, 1, 3, 5], [0, 0, 0, 1]), _truth([8, 12, 25], [0, 1, 1])]
    s = detection_summary(scans)
    rows = [(r["lo"], r["hi"], r["rocks"], r["recall"]) for r in s["by_returns"]]
    assert rows == [(1, 5, 2, 0.0), (5, 10, 2, 0.5), (10, 20, 1, 1.0), (20, None, 1, 1.0)]
    assert s["recall"] == pytest.approx(3 / 6)  # the rock without a return is not scored
    assert s["recall_min_returns"] == {"5": 0.75, "10": 1.0, "20": 1.0}
    assert s["precision"] == 1.0
    assert s["nees_mean"] == pytest.approx(2.0) and s["nees_n"] == 3
    assert s["nees_within_chi2_95"] == 1.0


def test_nees_by_range_splits_the_gates_region_from_its_tails() -> None:
    # chi^2_2 0.999 = 13.816 (Abramowitz & Stegun, Table 26.8): 20 is beyond the gate
    t = _truth([8, 12, 25, 30], [1, 1, 1, 1])
    t.det_range_m = np.array([5.0, 45.0, 50.0, 70.0])
    t.det_nees = np.array([1.0, 2.0, 20.0, 3.0])
    t.det_matched = np.array([True, True, True, True])
    rows = {r["lo"]: r for r in detection_summary([t])["nees_by_range"]}
    assert [r["detections"] for r in rows.values()] == [1, 0, 0, 0, 2, 1]
    assert rows[0.0]["nees_mean_in_gate"] == 1.0 and rows[0.0]["beyond_gate"] == 0.0
    assert rows[40.0]["nees_mean_in_gate"] == 2.0 and rows[40.0]["beyond_gate"] == 0.5
    assert rows[10.0]["nees_mean_in_gate"] is None and rows[10.0]["beyond_gate"] is None
    assert rows[60.0]["nees_mean_in_gate"] == 3.0


def test_nees_band_matches_the_chi_square_table() -> None:
    # chi^2_2 quantiles 0.025 / 0.975: 0.0506 and 7.378 (Abramowitz & Stegun, Table 26.8)
    lo, hi = nees_band(1)
    assert lo == pytest.approx(0.0506, abs=1e-4) and hi == pytest.approx(7.378, abs=1e-3)
    lo, hi = nees_band(100)  # chi^2_200 / 100: about 2 +- 1.96 sqrt(400) / 100 = 2 +- 0.39
    assert lo == pytest.approx(1.61, abs=0.02) and hi == pytest.approx(2.41, abs=0.02)
    assert nees_band(0) is None


def _det(x: float, y: float, support) -> Detection:
    """A detection at (x, y) [m] with a 0.1 m isotropic horizontal standard deviation."""
    cov = np.eye(2) * 0.01
    return Detection(np.array([x, y, 0.0]), 0.3, len(support), 0.0, cov, np.asarray(support))


def test_detections_are_matched_to_the_true_rocks_and_their_nees_computed() -> None:
    rocks = (
        Landmark(1, np.array([10.0, 0.0, 0.0]), 0.3),
        Landmark(2, np.array([0.0, 20.0, 0.0]), 0.3),
        Landmark(3, np.array([-30.0, 0.0, 0.0]), 0.3),
    )
    labels = np.array([1] * 12 + [2] * 6 + [0] * 5, np.uint32)  # rock 3 returned nothing
    dets = [_det(10.1, 0.0, range(12)), _det(5.0, 5.0, [18, 19])]  # a hit, a clutter patch
    truth = score_scan(dets, labels, rocks, np.eye(4), np.eye(4))
    assert_array_equal(truth.rock_returns, [12, 6, 0])
    assert_array_equal(truth.rock_found, [True, False, False])
    assert truth.rock_error_m[0] == pytest.approx(0.1)
    assert truth.det_nees[0] == pytest.approx(0.1**2 / 0.01)  # e^T C^-1 e
    s = detection_summary([truth])
    assert s["recall"] == 0.5 and s["precision"] == 0.5
    assert s["recall_min_returns"]["10"] == 1.0 and s["recall_min_returns"]["5"] == 0.5


def _blobs(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.normal([5.0, 0.0, 0.0], 0.1, (30, 3))
    b = rng.normal([0.0, 8.0, 0.0], 0.1, (20, 3))
    return np.vstack([a, b, [[20.0, 20.0, 0.0]]])  # and a lone return


def test_euclidean_clusters_split_separated_blobs_and_keep_their_centroids() -> None:
    pts = _blobs(0)
    ids = euclidean_clusters(pts, 0.5)
    assert len(set(ids[:30])) == 1 and len(set(ids[30:50])) == 1
    assert len({ids[0], ids[30], ids[50]}) == 3
    dets = detect_euclidean(pts, np.zeros(len(pts), bool), EuclideanParams(min_points=5))
    assert len(dets) == 2  # the lone return is below min_points
    centres = sorted((tuple(d.centre[:2]) for d in dets), key=lambda c: c[0])
    assert_allclose(centres[0], pts[30:50, :2].mean(axis=0))
    assert_allclose(centres[1], pts[:30, :2].mean(axis=0))


def test_euclidean_detection_is_deterministic_and_skips_the_ground() -> None:
    pts = _blobs(1)
    ground = np.zeros(len(pts), bool)
    ground[:30] = True  # the first blob is called ground
    one = detect_euclidean(pts, ground)
    two = detect_euclidean(pts.copy(), ground.copy())
    assert len(one) == 1 and set(one[0].support) == set(range(30, 50))
    for a, b in zip(one, two, strict=True):
        assert a.centre.tobytes() == b.centre.tobytes()
        assert a.cov_xy.tobytes() == b.cov_xy.tobytes()
        assert_array_equal(a.support, b.support)


def test_scores_are_the_same_bits_for_the_same_input() -> None:
    rng = np.random.default_rng(11)
    labels = rng.integers(0, 4, 500).astype(np.uint32)
    pred, r = rng.random(500) < 0.5, rng.uniform(0, 80, 500)
    assert ground_counts(pred, labels, r).scores() == ground_counts(pred, labels, r).scores()
