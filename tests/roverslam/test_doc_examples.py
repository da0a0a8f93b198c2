"""The "Benchmark your own SLAM" commands of docs/your-slam.md, run as written (``runs/``
a temporary folder): a plug-in beside the built-ins, a trajectory file scored, a bag exported
and the topic that a user's ROS system recorded from it scored."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest
from roverslam.datasets.format import DatasetWriter
from roverslam.datasets.geometry import se3_from_planar
from typer.testing import CliRunner

import roverslam.variants as V
from roverslam.cli import app
from roverslam.synthetic import synthetic_dataset
from tests.datasets.test_trajectory_io import write_bag

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "your-slam.md"
runner = CliRunner()


def page_commands(tag: str) -> list[str]:
    """The ``roverslam`` commands of the page's ``<!-- example: TAG -->`` block, with their
    continuation lines joined and comments dropped."""
    text = PAGE.read_text()
    block = re.search(rf"<!-- example: {tag} -->\s*```sh\n(.*?)```", text, re.S)
    assert block, f"{PAGE.name} has no example block {tag!r}"
    lines = block.group(1).replace("\\\n", " ").splitlines()
    return [ln.strip() for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]


@pytest.fixture
def runs(tmp_path: Path) -> Path:
    """``runs/ds``: a small synthetic dataset with its scans, as ``generate`` writes one."""
    ds = synthetic_dataset(seed=6, n_epochs=12, scans=True, scan_kwargs={"n_azimuth": 180})
    out = tmp_path / "runs" / "ds"
    w = DatasetWriter(out, ds.scenario, seed=6, mount=ds.T_base_lidar)
    w.begin()
    for f in ds:
        w.write_frame(f, ds.frame_truth(f.index))
    w.finish(ds.times, ds.odometry, ds.groundtruth, ds.landmarks, "")
    return tmp_path / "runs"


def _run(cmd: str, runs: Path, monkeypatch) -> dict:
    words = shlex.split(cmd.replace("runs/", f"{runs}/"))
    while "=" in words[0]:  # VAR=value prefixes: the environment the shell would give
        var, value = words.pop(0).split("=", 1)
        assert var == "PYTHONPATH"
        monkeypatch.syspath_prepend(str(ROOT / value))
    assert words[0] == "roverslam", cmd
    figures = words[1] in ("bench", "score")  # their figures, as JSON on stdout
    res = runner.invoke(app, [*words[1:], "--json"] if figures else words[1:])
    assert res.exit_code == 0, (cmd, res.stderr)
    return json.loads(res.stdout) if figures else {}


def _record_odometry(runs: Path) -> None:
    """What the user's ROS system did with the bag: its odometry, recorded on /my_slam/odom
    (here: the plug-in's poses, as nav_msgs/Odometry)."""
    rows = np.loadtxt(runs / "mine" / "poses" / "ekf-indep_tum.txt")
    T = se3_from_planar(rows[:, 1], rows[:, 2], 2 * np.arctan2(rows[:, 6], rows[:, 7]))
    write_bag(runs / "recorded", "/my_slam/odom", "nav_msgs/msg/Odometry", rows[:, 0], T)


@pytest.mark.slow
def test_the_three_ways_in_run_as_written(runs: Path, monkeypatch) -> None:
    saved = dict(V._REGISTRY)
    monkeypatch.setattr(V, "_REGISTRY", saved)
    cmds = page_commands("byo")
    assert [c.split()[1] if c.startswith("roverslam") else "bench" for c in cmds] == [
        "bench",
        "score",
        "export",
        "score",
    ]
    bench = _run(cmds[0], runs, monkeypatch)
    assert set(bench["variants"]) == {"ekf-jcbb", "isam2-jcbb", "ekf-indep"}
    assert (runs / "mine" / "report.html").exists()
    scored = _run(cmds[1], runs, monkeypatch)
    for key in ("ate_se2_rmse_m", "final_error_origin_m", "ate_rmse_m", "ate_origin_rmse_m"):
        want = bench["variants"]["ekf-indep"][key]
        assert scored["variants"]["mine"][key] == pytest.approx(want, rel=1e-9, abs=1e-12), key
    _run(cmds[2], runs, monkeypatch)
    assert (runs / "bag" / "metadata.yaml").exists()
    _record_odometry(runs)
    from_bag = _run(cmds[3], runs, monkeypatch)
    got = from_bag["variants"]["mine"]["ate_se2_rmse_m"]
    assert got == pytest.approx(bench["variants"]["ekf-indep"]["ate_se2_rmse_m"], abs=1e-6)
