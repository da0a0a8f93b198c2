"""``roverslam bench`` in process: metrics.json schema, files, figures and the gates' exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from roverslam.slam.metric_names import BENCH_METRICS, MARKDOWN_COLUMNS, NOT_METRICS
from typer.testing import CliRunner

from roverslam.bench import run_bench
from roverslam.cli import app
from roverslam.synthetic import synthetic_dataset

runner = CliRunner()
BASE = ["bench", "--synthetic", "--epochs", "40", "--variants", "dr,ekf,lm,kiss-icp"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("bench")
    gate = "ekf-jcbb.final_error_origin_m < 5"
    res = runner.invoke(app, [*BASE, "--out", str(out), "--assert", gate])
    assert res.exit_code == 0, res.output
    assert "kiss-icp skipped" in res.stderr and "no scans" in res.stderr
    return out


@pytest.mark.slow
def test_bench_writes_metrics_table_poses_and_figures(run_dir: Path) -> None:
    m = json.loads((run_dir / "metrics.json").read_text())
    assert set(m["variants"]) == {"dr", "ekf-jcbb", "lm-jcbb"} and "kiss-icp" in m["skipped"]
    assert m["options"]["setting"].startswith("full chain (extracted observations, JCBB")
    assert m["options"]["noise"]["slip_mean"] == pytest.approx(0.024)
    for name in ("ekf-jcbb", "lm-jcbb"):  # what was actually used, as the estimator reports it
        assert m["variants"][name]["association"] == "jcbb"
        assert m["variants"][name]["observations"] == "extracted"
        assert m["variants"][name]["association_precision"] >= 0.99
        assert m["variants"][name]["map_spurious"] == 0
    no_assoc = {"association_precision", "association_recall", "map_spurious"}  # dr: no map
    for name in ("dr", "ekf-jcbb", "lm-jcbb"):
        skip = no_assoc if name == "dr" else set()
        assert set(MARKDOWN_COLUMNS) - skip <= set(m["variants"][name])
        for fmt, cols in (("tum", 8), ("kitti", 12)):
            rows = np.loadtxt(run_dir / "poses" / f"{name}_{fmt}.txt", ndmin=2)
            assert rows.shape == (41, cols)
    assert m["variants"]["ekf-jcbb"]["nis_mean"] is not None
    assert m["variants"]["dr"]["nis_mean"] is None
    md = (run_dir / "metrics.md").read_text()
    assert "| ekf-jcbb |" in md and "Setting: full chain" in md
    for fig in (
        "fig5_dead_reckoning.png",
        "fig6_slam.png",
        "fig7a_error.png",
        "fig7b_sqrt_det_P.png",
    ):
        assert (run_dir / fig).stat().st_size > 10_000


def test_bench_writes_exactly_the_registry_metrics(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every figure bench writes for a variant is in the metric registry, and every registry
    metric said to be bench's is written by some variant (dr, the EKF with its slip state, a
    graph), so a metric added on one side only fails here. The synthetic dataset has no
    simulator slip; the truth stream gets one, as a generated dataset carries it."""
    import roverslam.bench.run as bench_run

    def with_slip(dataset, observations):
        ids, slip = truth_stream(dataset, observations)
        return ids, np.full(len(slip), 0.02)

    truth_stream = bench_run.truth_stream
    monkeypatch.setattr(bench_run, "truth_stream", with_slip)
    ds = synthetic_dataset(seed=1, n_epochs=25)
    m = run_bench(ds, ["dr", "ekf", "ekf-slip", "lm"], None, figures=False)
    assert not m.get("failed") and len(m["variants"]) == 4
    written: set[str] = set()
    for name, figures in m["variants"].items():
        unknown = set(figures) - set(BENCH_METRICS) - set(NOT_METRICS)
        assert not unknown, f"{name} writes metrics the registry lacks: {sorted(unknown)}"
        written |= set(figures) - set(NOT_METRICS)
    assert written == set(BENCH_METRICS), sorted(set(BENCH_METRICS) ^ written)


def test_the_tables_and_gates_read_the_registry() -> None:
    from roverslam.slam import gates, metric_names

    from roverslam.bench.output import markdown_table
    from roverslam.cli import console
    from roverslam.report import DRIFT, RANKING

    head = markdown_table({"variants": {}}).splitlines()[0]
    assert head == "| variant | " + " | ".join(MARKDOWN_COLUMNS) + " |"
    assert console.COLUMNS == tuple(
        (k, metric_names.label(k)) for k in metric_names.CONSOLE_COLUMNS
    )
    assert gates.BASELINE_METRICS == metric_names.BASELINE_METRICS
    assert (RANKING, DRIFT) == (metric_names.RANKING, metric_names.DRIFT)


def test_a_failed_gate_exits_1_naming_it_and_its_figures(tmp_path: Path) -> None:
    res = runner.invoke(
        app,
        [
            *BASE[:-1],
            "dr,ekf",
            "--out",
            str(tmp_path),
            "--no-figures",
            "--assert",
            "ekf-jcbb.final_error_m < 1e-6",
            "--assert",
            "ekf-jcbb.ate_se2_rmse_m <= dr.ate_se2_rmse_m",
        ],
    )
    assert res.exit_code == 1, res.output
    assert "FAILED --assert 'ekf-jcbb.final_error_m < 1e-6'" in res.stderr
    assert "ekf-jcbb.final_error_m = " in res.stderr
    # the gate that held: one line that says so, not a failure
    assert "ok --assert 'ekf-jcbb.ate_se2_rmse_m <= dr.ate_se2_rmse_m'" in res.stderr
    assert "FAILED --assert 'ekf-jcbb.ate_se2" not in res.stderr


@pytest.mark.parametrize(
    "gate", ["ekf-jcbb.final_error_m <<< 1", "nonsense", "lm-jcbb.ate_rmse_m < 1"]
)
def test_a_malformed_gate_exits_2(tmp_path: Path, gate: str) -> None:
    res = runner.invoke(
        app, [*BASE[:-1], "dr,ekf", "--out", str(tmp_path), "--no-figures", "--assert", gate]
    )
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output and gate.split()[0] in res.stderr


@pytest.mark.slow
def test_baseline_gate(run_dir: Path, tmp_path: Path) -> None:
    args = [
        *BASE,
        "--out",
        str(tmp_path / "out"),
        "--no-figures",
        "--baseline",
        str(run_dir / "metrics.json"),
    ]
    assert runner.invoke(app, [*args, "--tolerance", "10%"]).exit_code == 0  # same run
    worse = json.loads((run_dir / "metrics.json").read_text())
    worse["variants"]["ekf-jcbb"]["ate_rmse_m"] /= 2.0
    (tmp_path / "old.json").write_text(json.dumps(worse))
    res = runner.invoke(app, [*args[:-1], str(tmp_path / "old.json")])
    assert res.exit_code == 2 and "--force" in res.stderr  # an earlier output: not replaced
    res = runner.invoke(app, [*args[:-1], str(tmp_path / "old.json"), "--force"])
    assert res.exit_code == 1 and "FAILED baseline ekf-jcbb.ate_rmse_m" in res.stderr


def test_bad_inputs_exit_2(tmp_path: Path) -> None:
    for extra, word in (
        (["--variants", "ekf,slam9"], "slam9"),
        (["--association", "magic"], "magic"),
    ):
        res = runner.invoke(app, ["bench", "--synthetic", "--out", str(tmp_path), *extra])
        assert res.exit_code == 2 and word in res.stderr
    res = runner.invoke(app, ["bench", str(tmp_path / "missing"), "--out", str(tmp_path)])
    assert res.exit_code == 2 and "missing" in res.stderr


def test_paper_flag_runs_ideal_observations_with_the_oracle(tmp_path: Path) -> None:
    res = runner.invoke(
        app, [*BASE[:-1], "dr,ekf,isam2", "--paper", "--out", str(tmp_path), "--no-figures"]
    )
    assert res.exit_code == 0, res.output
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert set(m["variants"]) == {"dr", "ekf-oracle", "isam2-oracle"}
    assert m["options"]["setting"].startswith("paper (ideal observations, oracle association")
    assert m["options"]["noise"]["slip_mean"] == 0.0  # the paper models no slip
    assert m["variants"]["ekf-oracle"]["association"] == "oracle"
    assert "Setting: paper" in (tmp_path / "metrics.md").read_text()


def test_variant_names_resolve_to_their_association() -> None:
    from roverslam.bench import parse_variants

    assert parse_variants("dr,ekf,ekf-all-oracle,isam2,kiss-icp", "nn") == [
        "dr",
        "ekf-nn",
        "ekf-all-oracle",
        "isam2-nn",
        "kiss-icp",
    ]


def test_run_bench_is_seeded_and_the_truth_start_option() -> None:
    ds = synthetic_dataset(seed=3, n_epochs=30)
    a, b = (run_bench(ds, ["ekf"], None, seed=7) for _ in range(2))
    assert a["variants"]["ekf-jcbb"]["final_error_m"] == b["variants"]["ekf-jcbb"]["final_error_m"]
    c = run_bench(ds, ["dr"], None, start="truth")
    assert c["options"]["initial_pose"] == pytest.approx(ds.groundtruth.planar[0].tolist())


def test_bench_on_a_gtsam_name_refuses_an_unknown_file(tmp_path: Path) -> None:
    res = runner.invoke(app, ["bench", "gtsam:nosuch", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "nosuch" in res.stderr and "Traceback" not in res.output


def test_landmark_walk_option_replaces_the_scenarios_and_is_recorded(tmp_path: Path) -> None:
    """``--landmark-walk`` reaches the EKF and the graph (their estimates move with it) and
    metrics.json records the walk used; without it the scenario's (or none on the ideal
    sensor) is taken."""
    from roverslam.datasets.config import Scenario

    ds = synthetic_dataset(seed=3, n_epochs=40)
    names = ["ekf-all", "isam2"]
    default = run_bench(ds, names, None, figures=False)
    assert default["options"]["landmark_walk_m"] == Scenario().estimation.landmark_walk_m
    fixed = run_bench(ds, names, None, figures=False, landmark_walk_m=0.01)
    assert fixed["options"]["landmark_walk_m"] == 0.01
    v = fixed["variants"]
    assert v["ekf-all-jcbb"]["notes"]["options"]["landmark_walk_m"] == 0.01
    assert v["isam2-jcbb"]["notes"]["landmark_walk_m"] == 0.01
    for n in ("ekf-all-jcbb", "isam2-jcbb"):
        assert fixed["variants"][n]["ate_se2_rmse_m"] != default["variants"][n]["ate_se2_rmse_m"]
    ideal = run_bench(ds, ["ekf"], None, figures=False, observations="ideal")
    assert ideal["options"]["landmark_walk_m"] == 0.0


@pytest.mark.parametrize("walk", ["-0.01", "1.5", "nan"])
def test_a_landmark_walk_out_of_range_exits_2_naming_the_option(tmp_path: Path, walk: str) -> None:
    res = runner.invoke(app, [*BASE, "--out", str(tmp_path), "--landmark-walk", walk])
    assert res.exit_code == 2 and "--landmark-walk" in res.stderr
    assert not any(tmp_path.iterdir())  # refused before any work
