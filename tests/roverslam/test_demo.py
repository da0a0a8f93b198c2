"""The demo end to end on a tiny scenario, in process: the folder layout, Figs. 2-7, the table,
and the dataset reused on a second run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import roverslam.datasets as rd
from roverslam.datasets.config import Scenario
from typer.testing import CliRunner

from roverslam.cli import app
from tests.roverslam.conftest import tiny_scenario

runner = CliRunner()
TINY = tiny_scenario("tiny-demo", seed=5)
FIGURES = (
    "fig2_trajectory_21deg.png",
    "fig2_slip_21deg.png",
    "fig2_trajectory_26deg.png",
    "fig2_slip_26deg.png",
    "fig3_path.png",
    "fig4_speed.png",
    "fig5_dead_reckoning.png",
    "fig6_slam.png",
    "fig7a_error.png",
    "fig7b_sqrt_det_P.png",
)


@pytest.mark.slow
def test_demo_runs_end_to_end_and_names_its_folder(tmp_path: Path) -> None:
    sc = tmp_path / "tiny.yaml"
    sc.write_text(Scenario.model_validate(TINY).to_yaml())
    out = tmp_path / "demo"
    args = [
        "demo",
        str(sc),
        "--out",
        str(out),
        "--variants",
        "dr,ekf,kiss-icp",
        "--slope-duration",
        "120",
        "--workers",
        "1",
    ]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    for word in ("variant", "dr", "ekf-jcbb", "ekf-oracle", "kiss-icp", "ate-se2"):
        assert word in res.stdout
    assert "full chain" in res.stdout and "paper (ideal" in res.stdout
    assert str(out.resolve()) in res.stdout
    for sub in ("site", "dataset", "figures", "bench"):
        assert str(out / sub) in res.stdout and (out / sub).is_dir()
    for fig in FIGURES:
        assert (out / "figures" / fig).stat().st_size > 1000, fig
    metrics = json.loads((out / "bench" / "metrics.json").read_text())
    assert set(metrics["variants"]) == {"dr", "ekf-jcbb", "kiss-icp"}
    paper = json.loads((out / "bench_paper" / "metrics.json").read_text())
    assert set(paper["variants"]) == {"dr", "ekf-oracle"}
    assert paper["options"]["setting"].startswith("paper")
    summary = json.loads((out / "demo.json").read_text())
    assert summary["dataset"]["complete"] and summary["wall_s"]["total"] > 0
    assert len(rd.open(out / "dataset")) == summary["dataset"]["frames"]
    # a second run reuses the complete dataset of the same scenario
    before = (out / "dataset" / "manifest.json").stat().st_mtime_ns
    res = runner.invoke(app, [*args, "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["dataset"]["reused"] is True
    assert (out / "dataset" / "manifest.json").stat().st_mtime_ns == before


def test_the_slope_duration_reaches_the_slope_runs(tmp_path: Path, monkeypatch) -> None:
    # the option the test above passes to keep its Fig. 2 runs short: run_demo must receive it
    import roverslam.pipeline as P

    seen = {}

    def fake_run_demo(scenario, out, **kwargs):
        seen.update(kwargs)
        return {"fake": True}

    monkeypatch.setattr(P, "run_demo", fake_run_demo)
    res = runner.invoke(
        app, ["demo", "--out", str(tmp_path / "d"), "--slope-duration", "120", "--json"]
    )
    assert res.exit_code == 0, res.output
    assert seen["slope_duration_s"] == 120.0
    res = runner.invoke(app, ["demo", "--out", str(tmp_path / "e"), "--json"])
    assert res.exit_code == 0, res.output
    assert seen["slope_duration_s"] == 20000.0  # the paper's, by default


def test_the_demo_reuses_only_an_open_loop_dataset_of_its_scenario(tmp_path: Path) -> None:
    from roverslam.datasets.layout import FORMAT_NAME, FORMAT_VERSION, TEXT_FILES

    from roverslam.pipeline import _dataset_reusable

    sc = Scenario.model_validate(TINY)
    files = {name: {"bytes": 0, "sha256": "0" * 64} for name in TEXT_FILES}
    head = {"format": FORMAT_NAME, "format_version": FORMAT_VERSION, "complete": True,
            "files": files, "config_hash": sc.digest(), "seed": sc.seed}  # fmt: skip
    cases = {
        "open": (head, True),
        "closed": (head | {"drive": {"map": "known", "pose": "ekf-all-fej-jcbb"}}, False),
        "seed": (head | {"seed": sc.seed + 1}, False),
        "other": (head | {"config_hash": "0" * 64}, False),
    }
    for name, (manifest, reusable) in cases.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "manifest.json").write_text(json.dumps(manifest))
        assert _dataset_reusable(tmp_path / name, sc) is reusable, name
