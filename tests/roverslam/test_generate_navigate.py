"""``generate --navigate``: the dataset of the closed loop holds what its estimator and map took
(observations, odometry and IMU to the bit), its manifest and card say how it was driven, a
killed run resumes only as the same drive, and a bad mode exits 2 naming it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import roverslam.datasets as rd
import yaml
from numpy.testing import assert_array_equal
from roverslam.datasets.config import Scenario
from roverslam.datasets.errors import ConfigError
from roverslam.slam.ekf import EkfSlam
from roverslam.slam.estimate import epoch_from_frame
from typer.testing import CliRunner

from roverslam.cli import app
from roverslam.generate import generate, same_observations
from tests.roverslam.conftest import tiny_scenario

runner = CliRunner()
TINY = tiny_scenario("tiny", seed=3)
DRIVE = {"closed_loop": True, "map": "known", "pose": "ekf-all-fej-jcbb"}


@pytest.fixture(scope="module")
def tiny() -> Scenario:
    return Scenario.model_validate(TINY)


@pytest.fixture(scope="module")
def driven(tmp_path_factory: pytest.TempPathFactory, tiny: Scenario):
    """The dataset of the loop (known map, ekf-all-fej), and the epochs its EKF stepped on."""
    fed = []
    step = EkfSlam.step

    def recording(self, epoch, *args, **kwargs):
        fed.append(epoch)
        return step(self, epoch, *args, **kwargs)

    mp = pytest.MonkeyPatch()
    mp.setattr(EkfSlam, "step", recording)
    try:
        out = tmp_path_factory.mktemp("gennav") / "loop"
        summary = generate(tiny, out, workers=1, navigate=True, pose="ekf-all-fej")
    finally:
        mp.undo()
    return out, summary, fed


def _files(root: Path) -> dict[str, bytes]:
    return {
        p.relative_to(root).as_posix(): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.mark.slow
def test_the_dataset_holds_what_the_loops_estimator_took(driven) -> None:
    out, summary, fed = driven
    ds = rd.open(out)
    assert summary["complete"] and len(ds) == len(fed) == summary["frames"] >= 5
    got = [epoch_from_frame(f, "extracted") for f in ds]
    assert [e.t for e in got] == [e.t for e in fed]
    assert [e.odometry for e in got] == [e.odometry for e in fed]  # odometry and IMU, exact
    pairs = zip(got, fed, strict=True)
    assert all(same_observations(a.observations, b.observations) for a, b in pairs)
    assert sum(len(e.observations) for e in fed) > 0
    # the truth is the closed-loop drive: its poses at the epochs, its final error the loop's
    assert_array_equal(ds.groundtruth.times, ds.times)
    nav = summary["navigate"]
    assert nav["mode"] == {"map": "known", "pose": "ekf-all-fej-jcbb"}
    assert summary["traverse"]["final_position_m"] == nav["final_position_m"]
    assert np.hypot(*(ds.groundtruth.planar[-1, :2] - nav["final_position_m"])) < 2.0
    truth = ds.frame_truth(len(ds) // 2)
    assert len(truth.point_labels) == len(ds[len(ds) // 2].scan)


@pytest.mark.slow
def test_manifest_card_and_bench_say_it_was_driven_in_the_loop(driven, tmp_path: Path) -> None:
    from roverslam.bench import run_bench

    out, summary, _ = driven
    assert summary["drive"] == DRIVE
    assert json.loads((out / "manifest.json").read_text())["drive"] == DRIVE
    card = (out / "README.md").read_text()
    assert "## Driven in the closed loop" in card and "--pose ekf-all-fej-jcbb" in card
    m = run_bench(rd.open(out), ["ekf-all-fej"], tmp_path / "bench", start="truth", figures=False)
    assert m["dataset"]["drive"] == DRIVE
    written = json.loads((tmp_path / "bench" / "metrics.json").read_text())
    assert written["dataset"]["drive"] == DRIVE


@pytest.mark.slow
def test_a_killed_run_resumes_to_the_same_bytes_and_only_as_the_same_drive(
    driven, tiny: Scenario, tmp_path: Path
) -> None:
    ref, _, _ = driven
    out = tmp_path / "cut"
    part = generate(tiny, out, workers=1, stop_after=2, navigate=True, pose="ekf-all-fej")
    assert not part["complete"] and part["frames_rendered"] == 2
    with pytest.raises(rd.DatasetError, match="driven or extracted otherwise"):
        generate(tiny, out, workers=1)  # the open-loop traverse does not resume it
    with pytest.raises(rd.DatasetError, match="driven or extracted otherwise"):
        generate(tiny, out, workers=1, navigate=True, pose="dr")
    rest = generate(tiny, out, workers=2, navigate=True, pose="ekf-all-fej")
    assert rest["complete"] and rest["frames_resumed"] == 2
    got, want = _files(out), _files(ref)
    assert got.keys() == want.keys()
    assert [k for k in want if got[k] != want[k]] == []
    with pytest.raises(rd.DatasetError, match="exists already"):
        generate(tiny, out, workers=1, navigate=True, pose="ekf-all-fej")


def test_a_bad_mode_is_refused_before_the_folder_is_touched(tiny: Scenario, tmp_path) -> None:
    with pytest.raises(ConfigError, match="--pose lm: LM is a batch smoother"):
        generate(tiny, tmp_path / "x", navigate=True, pose="lm")
    with pytest.raises(ConfigError, match="pass no traverse"):
        generate(tiny, tmp_path / "x", navigate=True, traverse=object())
    assert not (tmp_path / "x").exists()


@pytest.fixture(scope="module")
def tiny_yaml(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("gennav-cli") / "tiny.yaml"
    path.write_text(yaml.safe_dump(json.loads(json.dumps(TINY))))
    return path


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["--navigate", "--pose", "lm"], "--pose lm: LM is a batch smoother"),
        (["--navigate", "--map", "hazard"], "--map hazard: unknown"),
        (["--navigate", "--pose", "ekf-oracle"], "--pose ekf-oracle: the oracle association"),
        (["--map", "perceived"], "--map/--pose: only with --navigate"),
    ],
)
def test_the_command_exits_2_naming_a_bad_mode(
    tiny_yaml: Path, tmp_path: Path, args: list[str], named: str
) -> None:
    out = tmp_path / "ds"
    res = runner.invoke(app, ["generate", str(tiny_yaml), "--out", str(out), *args])
    assert res.exit_code == 2, res.output
    assert named in res.output and "Traceback" not in res.output
    assert not out.exists()
