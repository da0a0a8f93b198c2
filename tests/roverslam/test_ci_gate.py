"""The CI scenario gate, as docs/your-slam.md tells users to run it: ``scenarios/ci.yaml``
generated, benched, and its metrics.json held to the committed ``scenarios/ci_baseline.json``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import roverslam.datasets as rd
from roverslam.slam.metrics import distance_travelled
from typer.testing import CliRunner

from roverslam.cli import app

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "ci.yaml"
BASELINE = ROOT / "scenarios" / "ci_baseline.json"
VARIANTS = "dr,ekf,ekf-all-fej,isam2,lm"  # the gate command of docs/your-slam.md
TOLERANCE = "10%"
runner = CliRunner()
pytestmark = pytest.mark.slow  # the module's fixture generates the whole CI scenario


@pytest.fixture(scope="module")
def ci_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ci") / "data"
    res = runner.invoke(app, ["generate", str(SCENARIO), "--out", str(out), "--workers", "1"])
    assert res.exit_code == 0, res.output
    return out


def _bench(data: Path, out: Path, baseline: Path):
    return runner.invoke(
        app,
        [
            "bench", str(data), "--variants", VARIANTS, "--no-figures", "--out", str(out),
            "--baseline", str(baseline), "--tolerance", TOLERANCE,
        ],
    )  # fmt: skip


def test_the_ci_scenario_is_a_60_m_traverse(ci_data: Path) -> None:
    ds = rd.open(ci_data, scans=False)
    travelled = distance_travelled(ds.groundtruth.planar)[-1]
    assert 55.0 < travelled < 65.0 and len(ds) > 40


def test_the_ci_scenario_holds_its_baseline(ci_data: Path, tmp_path: Path) -> None:
    res = _bench(ci_data, tmp_path, BASELINE)
    assert res.exit_code == 0, res.stderr
    # the gate compares the variants both runs have: every baseline variant must have run
    ran = json.loads((tmp_path / "metrics.json").read_text())["variants"]
    assert set(ran) == set(json.loads(BASELINE.read_text())["variants"])


def test_a_regression_against_the_baseline_fails_the_gate(ci_data: Path, tmp_path: Path) -> None:
    base = json.loads(BASELINE.read_text())
    good = base["variants"]["ekf-all-fej-jcbb"]
    good["final_error_origin_m"] *= 0.5  # a baseline twice as good: this run has regressed
    (tmp_path / "better.json").write_text(json.dumps(base))
    res = _bench(ci_data, tmp_path / "bench", tmp_path / "better.json")
    assert res.exit_code == 1
    assert "FAILED baseline ekf-all-fej-jcbb.final_error_origin_m" in res.stderr
