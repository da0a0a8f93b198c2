"""The metric registry: one entry per key, its views drawn from it, the gated metrics errors."""

from __future__ import annotations

from roverslam.slam import metric_names as N
from roverslam.slam.metrics import SEGMENT_LENGTHS_M


def test_every_key_is_registered_once_with_a_known_direction() -> None:
    keys = [m.key for m in N.METRICS]
    assert len(keys) == len(set(keys))
    assert {m.better for m in N.METRICS} <= {"lower", "higher", "two-sided", "none"}
    assert all(m.label and m.description for m in N.METRICS)
    assert not set(keys) & set(N.NOT_METRICS)


def test_the_views_are_registry_keys_in_their_readers_order() -> None:
    for view in (N.BASELINE_METRICS, N.MARKDOWN_COLUMNS, N.CONSOLE_COLUMNS, N.RANKING, N.DRIFT):
        assert set(view) <= set(N.BY_KEY) and len(view) == len(set(view))
    # the baseline gate compares error metrics only (lower is better), in the order it reports
    assert all(N.BY_KEY[k].better == "lower" for k in N.BASELINE_METRICS)
    assert N.BASELINE_METRICS[:5] == (
        "final_error_m",
        "final_error_origin_m",
        "ate_rmse_m",
        "ate_origin_rmse_m",
        "ate_se2_rmse_m",
    )
    assert "nees_mean" not in N.BASELINE_METRICS and "runtime_s" not in N.BASELINE_METRICS
    # the SE(2)-aligned ATE ranks: no error of the unobservable start pose moves it
    assert N.RANKING[0] == "ate_se2_rmse_m"
    labels = [N.label(k) for k in N.CONSOLE_COLUMNS]
    assert len(labels) == len(set(labels))


def test_segment_drift_is_registered_for_every_length() -> None:
    for L in SEGMENT_LENGTHS_M:
        assert {f"drift_t_pct_{L:g}m", f"drift_r_deg_per_m_{L:g}m"} <= set(N.BENCH_METRICS)
