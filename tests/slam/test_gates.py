"""The --assert and --baseline gate expressions."""

from __future__ import annotations

import pytest
from roverslam.datasets.errors import ConfigError
from roverslam.slam.gates import (
    check_assertions,
    check_baseline,
    parse_assertion,
    parse_tolerance,
)

METRICS = {
    "variants": {
        "ekf": {"final_error_m": 0.4, "ate_rmse_m": 0.3},
        "isam2": {"final_error_m": 0.2, "ate_rmse_m": 0.25},
        "kiss-icp": {"final_error_m": None, "ate_rmse_m": 1.0},
    }
}


def test_assertions_pass_and_fail_with_their_figures() -> None:
    assert (
        check_assertions(
            [
                "ekf.final_error_m < 0.5",
                "isam2.ate_rmse_m <= ekf.ate_rmse_m",
                "kiss-icp.ate_rmse_m>=1",
            ],
            METRICS,
        )
        == []
    )
    fails = check_assertions(["ekf.final_error_m < 0.1", "kiss-icp.final_error_m < 9"], METRICS)
    assert len(fails) == 2
    assert "ekf.final_error_m = 0.4" in fails[0] and "0.1" in fails[0]
    assert "nan" in fails[1]  # a missing figure fails its gate


@pytest.mark.parametrize(
    "bad",
    [
        "ekf.final_error_m <<< 0.5",
        "ekf.final_error_m",
        "< 3",
        "ekf final_error_m < 1",
        "ekf.final_error_m < 1 < 2",
    ],
)
def test_malformed_gates_raise_config_error(bad: str) -> None:
    with pytest.raises(ConfigError, match="malformed"):
        parse_assertion(bad)


def test_unknown_variant_or_metric_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="no variant 'lm'"):
        check_assertions(["lm.final_error_m < 1"], METRICS)
    with pytest.raises(ConfigError, match="no metric"):
        check_assertions(["ekf.speed < 1"], METRICS)


def test_baseline_tolerance() -> None:
    old = {"variants": {"ekf": {"final_error_m": 0.38, "ate_rmse_m": 0.2}}}
    fails = check_baseline(METRICS, old, parse_tolerance("10%"))
    assert len(fails) == 1 and "ekf.ate_rmse_m" in fails[0] and "0.3 > 0.2" in fails[0]
    assert check_baseline(METRICS, old, parse_tolerance("0.6")) == []
    with pytest.raises(ConfigError):
        parse_tolerance("ten")


def test_baseline_fails_a_variant_that_did_not_run_and_reports_improvements() -> None:
    from roverslam.slam.gates import baseline_changes

    old = {"variants": {"ekf": {"final_error_m": 0.5}, "lm": {"final_error_m": 0.1}}}
    fails = check_baseline(METRICS, old, parse_tolerance("10%"))
    assert fails == [f"FAILED baseline lm: not in this run (ran: {', '.join(METRICS['variants'])})"]
    # ekf improved from 0.5: reported, not failed
    rows = baseline_changes(METRICS, old)
    assert ("ekf", "final_error_m", 0.5, METRICS["variants"]["ekf"]["final_error_m"]) in rows
