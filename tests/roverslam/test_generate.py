"""``generate`` end to end on a tiny scenario: the dataset, resume to identical bytes, the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import roverslam.datasets as rd
from numpy.testing import assert_allclose, assert_array_equal
from roverslam.datasets.config import Scenario
from roverslam.datasets.format import TEXT_FILES
from typer.testing import CliRunner

from roverslam.bench import run_bench
from roverslam.cli import app
from roverslam.generate import frame_rng, frame_times, generate
from tests.roverslam.conftest import tiny_scenario

runner = CliRunner()
TINY = tiny_scenario("tiny", seed=3)


@pytest.fixture(scope="module")
def tiny() -> Scenario:
    return Scenario.model_validate(TINY)


@pytest.fixture(scope="module")
def whole(tmp_path_factory: pytest.TempPathFactory, tiny: Scenario) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("gen") / "whole"
    return out, generate(tiny, out, workers=1)


def _files(root: Path) -> dict[str, bytes]:
    return {
        p.relative_to(root).as_posix(): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def test_generate_writes_a_complete_dataset(whole, tiny: Scenario) -> None:
    out, summary = whole
    assert summary["complete"] and summary["frames_rendered"] == summary["frames"] >= 5
    ds = rd.open(out)
    assert len(ds) == summary["frames"] and ds.scenario == tiny
    assert_allclose(np.diff(ds.times), tiny.sensors.lidar.period_s)
    assert_array_equal(ds.groundtruth.times, ds.times)
    # the LIDAR sits on the mast: the mount is rover.lidar_height_m straight up (mount_from_config)
    assert_allclose(ds.T_base_lidar[:3, 3], [0.0, 0.0, tiny.rover.lidar_height_m])
    assert sum(len(f.odometry) for f in ds) == len([s for s in ds.odometry if s.t <= ds.times[-1]])
    frame = ds[len(ds) // 2]
    assert len(frame.scan) > 1000 and frame.scan.ring.max() < 16  # VLP-16: rings 0..15
    truth = ds.frame_truth(len(ds) // 2)
    assert len(truth.point_labels) == len(frame.scan)
    assert set(np.unique(truth.point_labels)) - {0} <= {r.id for r in ds.landmarks}
    assert sum(len(f.ideal_observations) for f in ds) > 0
    ids = {i for k in range(len(ds)) for i in ds.frame_truth(k).ideal_observation_ids}
    assert ids <= {r.id for r in ds.landmarks}
    ext = [i for k in range(len(ds)) for i in ds.frame_truth(k).observation_ids]
    assert len(ext) == sum(len(f.observations) for f in ds) > 0
    # the IMU's reference reading opens the stream; roll and pitch are measured
    first = ds.odometry[0]
    assert first.t == 0.0 and first.dt == 0.0 and first.distance == 0.0
    assert all(np.isfinite([s.roll, s.pitch]).all() for s in ds.odometry)
    assert summary["figures"]["frames"] == len(ds)
    card = (out / "README.md").read_text()
    assert "kiss_icp_pipeline" in card and f"| frames (LIDAR scans) | {len(ds)} |" in card


@pytest.mark.slow
def test_sigma_beta_of_the_scenario_reaches_the_stored_covariance(
    tmp_path: Path, tiny: Scenario
) -> None:
    wide = tiny.model_copy(
        update={
            "sensors": tiny.sensors.model_copy(
                update={"lidar": tiny.sensors.lidar.model_copy(update={"sigma_beta_deg": 2.0})}
            )
        }
    )
    generate(wide, tmp_path / "wide", workers=1, stop_after=None)
    ds = rd.open(tmp_path / "wide", scans=False)
    cov = np.array([z.covariance for f in ds for z in f.ideal_observations])
    assert_allclose(cov[:, 1, 1], np.deg2rad(2.0) ** 2)  # 0.3 deg in the default scenario


def test_frame_streams_are_independent_and_reproducible() -> None:
    a, b = frame_rng(5, 3).random(4), frame_rng(5, 3).random(4)
    assert_array_equal(a, b)
    assert not np.array_equal(a, frame_rng(5, 4).random(4))
    assert not np.array_equal(a, frame_rng(6, 3).random(4))
    assert_allclose(frame_times(np.array([0.0, 1.0, 650.0]), 300.0), [0.0, 300.0, 600.0])


@pytest.mark.slow
def test_interrupted_generation_resumes_to_identical_bytes(
    tmp_path: Path, whole, tiny: Scenario
) -> None:
    ref, _ = whole
    out = tmp_path / "cut"
    part = generate(tiny, out, workers=1, stop_after=3)
    assert not part["complete"] and part["frames_rendered"] == 3
    with pytest.raises(rd.DatasetError, match="incomplete"):
        rd.open(out)
    # the rest in two worker processes: frames finish in any order, bytes do not change
    rest = generate(tiny, out, workers=2)
    assert rest["complete"] and rest["frames_resumed"] == 3
    got, want = _files(out), _files(ref)
    assert got.keys() == want.keys()
    assert [k for k in want if got[k] != want[k]] == []


@pytest.mark.slow
def test_cli_generate_refuses_to_overwrite_and_exports(
    tmp_path: Path, whole, tiny: Scenario
) -> None:
    ref, _ = whole
    sc = tmp_path / "tiny.yaml"
    sc.write_text(tiny.to_yaml())
    res = runner.invoke(app, ["generate", str(sc), "--out", str(ref)])
    assert res.exit_code == 2 and "--force" in res.stderr and "Traceback" not in res.output
    res = runner.invoke(
        app, ["generate", str(sc), "--out", str(tmp_path / "cli"), "-j", "1", "--json"]
    )
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["frames"] == len(rd.open(ref))
    assert (tmp_path / "cli" / "velodyne" / "000000.bin").read_bytes() == (
        ref / "velodyne" / "000000.bin"
    ).read_bytes()
    # --force replaces its own dataset: the same bytes again
    res = runner.invoke(
        app, ["generate", str(sc), "--out", str(tmp_path / "cli"), "-j", "1", "--force"]
    )
    assert res.exit_code == 0, res.output
    assert _files(tmp_path / "cli") == _files(ref)
    res = runner.invoke(app, ["export", str(ref), "--out", str(tmp_path / "bag"), "--json"])
    assert res.exit_code == 0, res.output
    msgs = json.loads(res.stdout)["messages"]
    assert msgs["/lidar/points"] == len(rd.open(ref))
    res = runner.invoke(app, ["export", str(ref), "-f", "ply", "--out", str(tmp_path / "ply")])
    assert (
        res.exit_code == 0 and len(list((tmp_path / "ply").glob("*.ply"))) == msgs["/lidar/points"]
    )
    res = runner.invoke(app, ["export", str(tmp_path / "nothing"), "--out", str(tmp_path / "x")])
    assert res.exit_code == 2 and "no such dataset folder" in res.stderr


@pytest.mark.slow
def test_without_point_files_the_same_observations_and_truth(
    tmp_path: Path, whole, tiny: Scenario
) -> None:
    ref, full = whole
    out = tmp_path / "light"
    part = generate(tiny, out, workers=1, stop_after=2, point_files=False)
    assert not part["complete"]
    with pytest.raises(rd.DatasetError, match="started without point files"):
        generate(tiny, out, workers=1)  # a resumed run keeps the mode it was started in
    rest = generate(tiny, out, workers=2, point_files=False)
    assert rest["complete"] and rest["frames_resumed"] == 2 and not rest["point_files"]
    assert rest["figures"] == full["figures"]  # points per scan: of the scans rendered
    got, want = _files(out), _files(ref)
    assert not [k for k in got if k.split("/")[0] in ("velodyne", "labels", "rings")]
    differ = [k for k in TEXT_FILES if got[k] != want[k]]
    assert differ == ["README.md"] and "No point files" in got["README.md"].decode()
    manifest = json.loads(got["manifest.json"])
    assert manifest["point_files"] is False and json.loads(want["manifest.json"])["point_files"]
    ds = rd.open(out)  # opens, scans asked for or not: frames without scans
    assert not ds.has_scans and ds[0].scan is None and ds.frame_truth(0).point_labels is None
    with pytest.raises(rd.DatasetError, match="without point files"):
        ds.scan(0)
    metrics = run_bench(ds, ["dr", "kiss-icp"])
    assert "dr" in metrics["variants"] and "scans" in metrics["skipped"]["kiss-icp"]
    sc = tmp_path / "tiny.yaml"
    sc.write_text(tiny.to_yaml())
    res = runner.invoke(
        app, ["generate", str(sc), "--out", str(tmp_path / "cli"), "-j", "1", "--no-point-files"]
    )
    assert res.exit_code == 0, res.output
    assert (tmp_path / "cli" / "observations.csv").read_bytes() == want["observations.csv"]
    assert not (tmp_path / "cli" / "velodyne").exists()
    # nothing to export: refused, naming the folder, instead of a bag without scans
    res = runner.invoke(app, ["export", str(out), "--out", str(tmp_path / "bag")])
    assert res.exit_code == 2 and "without point files" in res.stderr and str(out) in res.stderr
    assert not (tmp_path / "bag").exists()
