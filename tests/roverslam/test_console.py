"""What ``bench`` prints, read as a person reads it: the ranking metrics first in a table of
at most 100 columns, where it wrote, and one verdict line per gate (roverslam/cli/console.py,
slam/gates.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from roverslam.slam.gates import BASELINE_METRICS, baseline_report
from typer.testing import CliRunner

from roverslam.cli import app
from roverslam.cli.console import (
    COLUMNS,
    WIDTH,
    bench_table,
    consistency_table,
    fit_table,
    sweep_table,
)

runner = CliRunner()
BENCH = ["bench", "--synthetic", "--epochs", "30", "--variants", "dr,ekf", "--no-figures"]
FIGURES = {
    "final_error_m": 9.39,
    "final_error_origin_m": 0.15,
    "ate_rmse_m": 8.4,
    "ate_origin_rmse_m": 0.11,
    "ate_se2_rmse_m": 0.048,
    "rpe_10m": 0.093,
    "rpe_100m": 0.67,
    "map_rmse_m": 0.14,
    "map_gate_m": 3.0,
    "nees_mean": 3.9,
    "runtime_s": 3.8,
    "association_precision": 1.0,
    "association_recall": 0.9988,
}
LONG = "kiss-icp-noground-odom"  # the longest built-in name


def _metrics() -> dict:
    names = ["dr", "ekf-jcbb", "ekf-all-fej-jcbb", "isam2-jcbb", LONG]
    return {
        "options": {"setting": "full chain"},
        "variants": {n: dict(FIGURES, runtime_s=1e-5 * (i + 1)) for i, n in enumerate(names)},
    }


def test_the_bench_table_leads_with_the_ranking_metrics_and_fits_100_columns() -> None:
    lines = bench_table(_metrics()).splitlines()
    assert lines[0] == "Setting: full chain."
    assert lines[1].split()[:5] == ["variant", "ate-se2", "ate-orig", "rpe-10m", "rpe-100m"]
    assert max(map(len, lines)) <= WIDTH
    # the unaligned final error, which the start uncertainty dominates, is not a column
    assert "9.39" not in "\n".join(lines) and "final_error_m" not in lines[1]
    row = next(line for line in lines if line.startswith(LONG))
    assert row.split()[1:3] == ["0.048", "0.11"]


def test_fit_table_drops_trailing_columns_until_the_table_fits() -> None:
    header = ["variant", *(h for _, h in COLUMNS)]
    rows = [["x" * 30, *(["1.23e-05"] * len(COLUMNS))]]
    lines = fit_table(header, rows, width=60)
    assert max(map(len, lines)) <= 60
    assert lines[0].split() == header[: len(lines[0].split())]
    assert 2 <= len(lines[0].split()) < len(header)


def test_the_sweep_table_gives_one_row_per_variant_without_constants() -> None:
    table = {
        v: {
            k: {"mean": x, "median": x, "std": 0.1 * x, "min": x, "max": x, "n": 6}
            for k, x in FIGURES.items()
        }
        for v in ("dr", "ekf-jcbb", LONG)
    }
    lines = sweep_table(table).splitlines()
    assert max(map(len, lines)) <= WIDTH
    assert lines[0].split()[:4] == ["variant", "runs", "ate-se2", "std"]
    rows = [line for line in lines if line.split()[0] in table]
    assert len(rows) == 3 and all(r.split()[1:4] == ["6", "0.048", "0.0048"] for r in rows)
    assert "map_gate" not in "\n".join(lines)


def test_the_consistency_table_gives_one_row_per_variant() -> None:
    band = {"average": 3.1, "fraction_inside": 0.82}
    anis = {"pooled": 1.82, "pooled_lo": 1.7, "pooled_hi": 2.3}
    c = {LONG: {"runs": 10, "anees_pose": band, "anis": anis}, "dr": {"runs": 10}}
    lines = consistency_table(c).splitlines()
    assert max(map(len, lines)) <= WIDTH
    assert lines[1].split() == [LONG, "10", "3.1", "82%", "-", "-", "1.82", "1.70-2.30"]
    assert lines[2].split() == ["dr", "10", *["-"] * 6]


def test_the_baseline_report_names_only_what_moved_beyond_the_tolerance() -> None:
    now = _metrics()
    base = json.loads(json.dumps(now))
    base["variants"]["dr"]["ate_se2_rmse_m"] *= 0.5  # this run is twice as bad: fails
    base["variants"]["ekf-jcbb"]["rpe_10m"] *= 2.0  # this run is twice as good
    base["variants"]["isam2-jcbb"]["rpe_100m"] *= 1.05  # 5 % better: within 10 %
    moved, verdict = baseline_report(now, base, 0.1)
    assert len(moved) == 2
    assert moved[0].startswith("FAILED baseline dr.ate_se2_rmse_m")
    assert moved[1] == "improved baseline ekf-jcbb.rpe_10m: 0.186 -> 0.093 (-50.0%)"
    compared = 5 * len(set(BASELINE_METRICS) & set(FIGURES))  # 5 variants x 8 figures
    assert verdict == (
        f"FAILED baseline: {compared - 2} of {compared} figures within 10%, "
        "1 improved beyond it, 1 failed"
    )
    assert baseline_report(now, now, 0.1) == (
        [],
        f"ok baseline: {compared} of {compared} figures within 10%, 0 improved beyond it, 0 failed",
    )


@pytest.fixture(scope="module")
def base_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("console") / "base"
    res = runner.invoke(app, [*BENCH, "--out", str(out)])
    assert res.exit_code == 0, res.output
    return out


def test_bench_ends_with_where_it_wrote_and_a_verdict_per_gate(base_run: Path, tmp_path) -> None:
    gates = ["ekf.ate_se2_rmse_m < 50", "dr.ate_se2_rmse_m < 1e-9"]
    args = [*BENCH, "--out", str(tmp_path), "--baseline", str(base_run / "metrics.json")]
    res = runner.invoke(app, [*args, "--assert", gates[0], "--assert", gates[1]])
    assert res.exit_code == 1
    out = res.stdout.splitlines()
    assert max(map(len, out[:-2])) <= WIDTH
    assert out[-2] == f"full table: {(tmp_path / 'metrics.md').resolve()}"
    assert out[-1].startswith(f"wrote {tmp_path.resolve()}: metrics.json")
    words = ("ok", "FAILED", "improved")  # the verdict lines, among the logs and progress
    verdicts = [line for line in res.stderr.splitlines() if line.split(" ")[0] in words]
    # the same seed, the same figures: no baseline line but the closing verdict
    assert verdicts[0].startswith("ok --assert 'ekf-jcbb.ate_se2_rmse_m < 50'")
    assert verdicts[1].startswith("FAILED --assert 'dr.ate_se2_rmse_m < 1e-9'")
    assert verdicts[2].startswith("ok baseline: ") and verdicts[2].endswith(" 0 failed")
    assert len(verdicts) == 3 and "%)" not in res.stderr
    assert "| variant |" in (tmp_path / "metrics.md").read_text()  # the full table stays
