"""Matching, recall, precision and centre error on hand-made truth."""

from __future__ import annotations

import numpy as np
import pytest
from roverslam.datasets.records import Landmark
from roverslam.perception.evaluation import (
    ScanTruth,
    match,
    observation_ids,
    population_errors,
    score_scan,
    summarise,
)
from roverslam.perception.landmarks import Detection


def test_match_is_one_to_one_closest_first_within_the_gate() -> None:
    det = np.array([[0.0, 0.1], [0.0, -0.05], [5.0, 5.0], [10.0, 0.0]])
    true = np.array([[0.0, 0.0], [10.0, 1.5]])
    radius = np.array([0.3, 2.0])
    # det 1 is closest to rock 0 and takes it; det 0 is then unmatched; det 3 is inside rock
    # 1's 2 m radius gate; det 2 is near nothing
    np.testing.assert_array_equal(match(det, true, radius), [-1, 0, -1, 1])


def test_summary_counts_only_the_population() -> None:
    s = ScanTruth(
        rock_range_m=np.array([5.0, 30.0, 39.0, 50.0, 10.0]),
        rock_diameter_m=np.array([0.5, 1.0, 0.2, 1.0, 0.4]),
        rock_returns=np.array([100, 25, 50, 40, 5]),
        rock_found=np.array([True, False, True, True, False]),
        rock_error_m=np.array([0.01, np.nan, 0.5, 0.02, np.nan]),
        det_range_m=np.array([5.0, 39.0, 50.0, 20.0]),
        det_matched=np.array([True, True, True, False]),
        det_nees=np.array([1.0, 3.0, 100.0, np.nan]),
    )
    out = summarise([s])
    # population: rock 0 (found) and rock 1 (missed); rock 2 too small, 3 too far, 4 too few
    assert out["population"]["rocks"] == 2
    assert out["recall"] == pytest.approx(0.5)
    assert out["precision"] == pytest.approx(2 / 3)  # detections within 40 m: 3, matched 2
    assert out["centre_error_median_m"] == pytest.approx(0.01)
    assert out["nees_mean"] == pytest.approx(2.0)  # matched detections within 40 m
    np.testing.assert_allclose(population_errors([s]), [0.01])
    by_range = {row["lo"]: row for row in out["by_range"]}
    assert by_range[0.0]["recall_any_return"] == 1.0  # rock 0
    assert by_range[10.0]["recall_any_return"] == 0.0  # rock 4: 5 returns, missed


def test_observation_ids_take_the_majority_label_of_the_support() -> None:
    # points 0-9: ground; 10-19: rock 4; 20-24: rock 7
    labels = np.array([0] * 10 + [4] * 10 + [7] * 5, np.uint32)
    supports = [
        np.arange(10, 20),  # all rock 4
        np.r_[np.arange(0, 3), np.arange(10, 14)],  # 3 ground, 4 rock 4: rock 4
        np.r_[np.arange(0, 6), np.arange(10, 15)],  # 6 ground, 5 rock 4: clutter
        np.r_[np.arange(0, 2), np.arange(12, 14), np.arange(20, 25)],  # 2, 2, 5: rock 7
        np.arange(0, 10),  # all ground: clutter
        np.zeros(0, np.int64),  # no support: clutter
    ]
    assert observation_ids(supports, labels) == (4, 4, None, 7, None, None)
    assert observation_ids([], labels) == ()
    ids = observation_ids([np.arange(10, 20)], labels)
    assert type(ids[0]) is int  # plain ints, as the truth files write them


def test_score_scan_counts_each_rocks_returns_from_the_truths_labels() -> None:
    rocks = (
        Landmark(1, np.array([10.0, 0.0, 0.2]), 0.5),
        Landmark(2, np.array([0.0, 20.0, 0.2]), 0.5),
        Landmark(3, np.array([200.0, 0.0, 0.2]), 0.5),  # beyond max_range_m
    )
    labels = np.array([0] * 7 + [1] * 30 + [2] * 4, np.uint32)
    det = Detection(
        centre=np.array([10.05, 0.0, 0.2]),
        radius=0.5,
        n_points=30,
        rms_m=0.01,
        cov_xy=np.eye(2) * 0.01,
        support=np.arange(7, 37),
    )
    s = score_scan([det], labels, rocks, np.eye(4), np.eye(4), max_range_m=80.0)
    np.testing.assert_array_equal(s.rock_returns, [30, 4])
    np.testing.assert_array_equal(s.rock_found, [True, False])
    np.testing.assert_array_equal(s.det_matched, [True])
    assert s.rock_error_m[0] == pytest.approx(0.05)
    assert s.det_nees[0] == pytest.approx(0.05**2 / 0.01)
