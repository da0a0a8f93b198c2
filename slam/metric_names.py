"""The metric registry: every figure a bench run scores per variant, named once.

Each ``Metric`` carries its metrics.json key, the short label a printed table heads it with,
its unit, which way is better, whether it ranks the variants (its place in the leaderboard's
lead) and whether the baseline gate compares it, and one line saying what it is. The views
below (``BASELINE_METRICS``, ``MARKDOWN_COLUMNS``, ``CONSOLE_COLUMNS``, ``RANKING``, ``DRIFT``)
are selections of keys from it, in the order their readers show them; bench's metrics.md,
the console table, the gates and the HTML report read them, and a test checks that a bench
run writes exactly the registry's ``bench`` metrics. The metrics themselves are computed in
``slam.metrics`` (sources cited there) and the composition root's scoring.
"""

from __future__ import annotations

from dataclasses import dataclass

from .metrics import SEGMENT_LENGTHS_M


@dataclass(frozen=True, slots=True)
class Metric:
    """One scored figure of a variant."""

    key: str  # metrics.json key
    label: str  # short column header of a printed table
    unit: str  # SI unit, "" for a count or a ratio
    better: str  # "lower" | "higher" | "two-sided" (NEES/NIS: near their dof) | "none"
    description: str  # one line: what it is
    rank: int | None = None  # place in the leaderboard's lead (0 ranks the variants)
    gated: bool = False  # compared by the baseline gate (an error metric, lower is better)
    bench: bool = True  # written by ``roverslam bench`` for a variant (else by ``score``)


_E = "lower"  # the error metrics' direction


def _drift_per_length() -> tuple[Metric, ...]:
    """The segment drift per length in ``SEGMENT_LENGTHS_M`` (``slam.metrics.segment_drift``)."""
    out = []
    for L in SEGMENT_LENGTHS_M:
        n = f"{L:g}m"
        what = f"drift over {n} segments"
        out += [
            Metric(f"drift_t_pct_{n}", f"drift-t-{n}", "%", _E, "translational " + what),
            Metric(f"drift_r_deg_per_m_{n}", f"drift-r-{n}", "deg/m", _E, "rotational " + what),
        ]
    return tuple(out)


METRICS: tuple[Metric, ...] = (
    # the gated error metrics first, in the order the baseline gate reports them
    Metric("final_error_m", "final", "m", _E, "final position error, unaligned", gated=True),
    Metric(
        "final_error_origin_m",
        "final-orig",
        "m",
        _E,
        "final position error, origin-aligned",
        rank=2,
        gated=True,
    ),
    Metric("ate_rmse_m", "ate", "m", _E, "position RMSE (ATE), unaligned", gated=True),
    Metric(
        "ate_origin_rmse_m",
        "ate-orig",
        "m",
        _E,
        "position RMSE (ATE) after origin alignment",
        rank=3,
        gated=True,
    ),
    Metric(
        "ate_se2_rmse_m",
        "ate-se2",
        "m",
        _E,
        "position RMSE (ATE) after SE(2) alignment",
        rank=0,
        gated=True,
    ),
    Metric("rpe_10m", "rpe-10m", "m", _E, "relative translation error per 10 m", gated=True),
    Metric("rpe_100m", "rpe-100m", "m", _E, "relative translation error per 100 m", gated=True),
    Metric("map_rmse_m", "map", "m", _E, "landmark RMSE against the assigned rocks", gated=True),
    Metric(
        "map_origin_rmse_m",
        "map-orig",
        "m",
        _E,
        "landmark RMSE, origin-aligned (no writer: compared where a baseline holds it)",
        gated=True,
        bench=False,
    ),
    # what the score command writes for the same figures
    Metric("ate_se2_m", "ate-se2", "m", _E, "score's SE(2)-aligned ATE", rank=1, bench=False),
    Metric("ate_origin_m", "ate-orig", "m", _E, "score's origin-aligned ATE", rank=4, bench=False),
    Metric("final_yaw_error_deg", "final-yaw", "deg", _E, "final heading error"),
    Metric("drift_t_pct", "drift-t", "%", _E, "translational drift over every segment length"),
    Metric("drift_r_deg_per_m", "drift-r", "deg/m", _E, "rotational drift, every length"),
    *_drift_per_length(),
    Metric("map_assigned", "map-n", "", "higher", "landmarks assigned to a rock in the gate"),
    Metric("map_unassigned", "map-unas", "", _E, "landmarks with no rock within the gate"),
    Metric("map_near_duplicates", "map-dup", "", _E, "rocks nearest to several landmarks"),
    Metric("map_gate_m", "map-gate", "m", "none", "the map assignment's gate"),
    Metric("map_spurious", "spurious", "", _E, "landmarks made of clutter"),
    Metric("map_duplicates", "dup", "", _E, "rocks split into several landmarks"),
    Metric("association_precision", "assoc-P", "", "higher", "associations that were right"),
    Metric("association_recall", "assoc-R", "", "higher", "rock observations associated right"),
    Metric("observations_associated", "obs-assoc", "", "none", "observations associated"),
    Metric("observations_of_rocks", "obs-rocks", "", "none", "observations of a true rock"),
    Metric("landmarks_clutter", "clutter", "", _E, "landmarks whose votes name no rock"),
    Metric("rocks_split", "split", "", _E, "rocks that two or more landmarks claim"),
    Metric("slip_rmse", "slip-rmse", "", _E, "RMSE of the estimated slip ratio (slip state)"),
    Metric("slip_bias", "slip-bias", "", "none", "mean slip error, estimate minus truth"),
    Metric("slip_mean_est", "slip-est", "", "none", "mean estimated slip ratio"),
    Metric("slip_mean_true", "slip-true", "", "none", "mean true slip ratio"),
    Metric("nees_mean", "nees", "", "two-sided", "pose NEES averaged over time (3 dof)"),
    Metric("nees_position_mean", "nees-pos", "", "two-sided", "position NEES, time mean (2 dof)"),
    Metric("nis_mean", "nis", "", "two-sided", "NIS averaged over the observations (2 dof)"),
    Metric("nis_count", "nis-n", "", "none", "observations in nis_mean"),
    Metric("sqrt_det_P_final", "sqrt-det", "", "none", "sqrt(det P) of the final pose"),
    Metric("n_steps", "steps", "", "none", "epochs the estimator ran"),
    Metric("n_landmarks", "landmarks", "", "none", "landmarks in the final map"),
    Metric("runtime_s", "time-s", "s", _E, "wall time of the estimator"),
    Metric("runtime_per_step_ms", "ms/step", "ms", _E, "wall time per epoch"),
    Metric("cpu_s", "cpu-s", "s", _E, "CPU time of the estimator"),
    Metric("peak_rss_mib", "rss-MiB", "MiB", _E, "the process's peak resident memory"),
    Metric("rss_before_mib", "rss0-MiB", "MiB", "none", "resident memory before the run"),
)


def _rank(m: Metric) -> int:
    return -1 if m.rank is None else m.rank


BY_KEY: dict[str, Metric] = {m.key: m for m in METRICS}
BENCH_METRICS = tuple(m.key for m in METRICS if m.bench)
# error metrics the baseline gate compares (NEES/NIS are two-sided, run times machine noise)
BASELINE_METRICS = tuple(m.key for m in METRICS if m.gated)
# the leaderboard's lead: the ranking metric first (score's aliases beside bench's keys)
RANKING = tuple(m.key for m in sorted((m for m in METRICS if m.rank is not None), key=_rank))
DRIFT = ("drift_t_pct", "drift_r_deg_per_m")  # segment drift, after the ranking metrics
# bench's metrics.md, in its order
MARKDOWN_COLUMNS = (
    "final_error_m",
    "final_error_origin_m",
    "ate_rmse_m",
    "ate_origin_rmse_m",
    "ate_se2_rmse_m",
    "rpe_10m",
    "rpe_100m",
    "map_rmse_m",
    "map_spurious",
    "association_precision",
    "association_recall",
    "nees_mean",
    "nis_mean",
    "runtime_s",
)
# the printed table: the ranking metrics first, added in this order while they fit
CONSOLE_COLUMNS = (
    "ate_se2_rmse_m",
    "ate_origin_rmse_m",
    "rpe_10m",
    "rpe_100m",
    "final_error_origin_m",
    "map_rmse_m",
    "nees_mean",
    "runtime_s",
    "association_precision",
    "association_recall",
)
# bench's per-variant entries that are not figures: settings, labels, series, notes
NOT_METRICS = (
    "observations",
    "association",
    "variant",
    "variant_options",
    "notes",
    "error_vs_distance",
)


def label(key: str) -> str:
    """The short header of metric ``key``; KeyError when the registry lacks it."""
    return BY_KEY[key].label
