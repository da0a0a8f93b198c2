"""The CLI in process: help, config dump/check, scene, and the bad-input exit code 2."""

from __future__ import annotations

import json
from pathlib import Path

import yaml
from roverslam.datasets.config import Scenario, scenario_from_dict
from typer.testing import CliRunner

from roverslam.cli import app

runner = CliRunner()


def test_help_lists_the_commands() -> None:
    res = runner.invoke(app, ["--help"])
    assert res.exit_code == 0
    for cmd in ("config", "scene", "demo"):
        assert cmd in res.output


def test_config_dump_is_the_papers_scenario_and_checks(tmp_path: Path) -> None:
    res = runner.invoke(app, ["config", "dump"])
    assert res.exit_code == 0
    assert scenario_from_dict(yaml.safe_load(res.stdout)) == Scenario()
    path = tmp_path / "paper.yaml"
    path.write_text(res.stdout)
    res = runner.invoke(app, ["config", "check", str(path), "--json"])
    assert res.exit_code == 0 and json.loads(res.stdout)["valid"] is True


def test_bad_config_exits_2_naming_the_field_without_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    for text, field in [
        ("rover:\n  mas_kg: 1\n", "rover.mas_kg"),
        ("rover:\n  mass_kg: -1\n", "rover.mass_kg"),
        ("site:\n  slope_deg: 95\n", "site.slope_deg"),
        ("site:\n  soil: sand\n", "site.soil"),
    ]:
        bad.write_text(text)
        res = runner.invoke(app, ["config", "check", str(bad)])
        assert res.exit_code == 2, res.output
        assert field in res.stderr and "Traceback" not in res.output


def test_scene_writes_the_site(tmp_path: Path, small_scenario: Scenario) -> None:
    sc = tmp_path / "small.yaml"
    sc.write_text(small_scenario.to_yaml())
    out = tmp_path / "scene"
    res = runner.invoke(app, ["scene", str(sc), "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["n_rocks"] == 22
    for name in ("terrain.ply", "rocks.ply", "landmarks.csv", "site.png", "scenario.yaml"):
        assert (out / name).stat().st_size > 0
    assert len((out / "landmarks.csv").read_text().splitlines()) == 23


def test_unwritable_output_is_reported(tmp_path: Path, small_scenario: Scenario) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    sc = tmp_path / "small.yaml"
    sc.write_text(small_scenario.to_yaml())
    res = runner.invoke(app, ["scene", str(sc), "--out", str(blocker / "sub")])
    assert res.exit_code == 2 and "cannot create" in res.stderr


def test_bench_help_names_the_registrys_variants_without_importing_it_at_start() -> None:
    import subprocess
    import sys

    from roverslam.variants import BUILTINS, DEFAULT_VARIANTS

    res = runner.invoke(app, ["bench", "--help"], env={"COLUMNS": "2000"})
    assert res.exit_code == 0
    text = " ".join(res.output.replace("│", " ").split())
    assert ", ".join(s.name for s in BUILTINS) in text and ",".join(DEFAULT_VARIANTS) in text
    # the names are read when the help is shown: starting the CLI imports no estimator
    probe = "import sys, roverslam.cli; print('roverslam.bench' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_python_dash_m_runs_the_command() -> None:
    """``python -m roverslam.cli`` (what the benchmarks run) is the ``roverslam`` command."""
    import subprocess
    import sys

    res = subprocess.run(
        [sys.executable, "-m", "roverslam.cli", "--help"], capture_output=True, text=True
    )
    assert res.returncode == 0 and "benchmark SLAM" in res.stdout
