"""Matching and the issue-5 figures on hand-made truth."""

from __future__ import annotations

import numpy as np
import pytest
from roverslam.perception.evaluation import ScanTruth, match, population_errors, summarise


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
