"""The render and landmarks commands in process, on the small scenario."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from roverslam.datasets.config import Scenario
from roverslam.datasets.dataset import Frame, InMemoryDataset
from roverslam.datasets.errors import ConfigError
from roverslam.datasets.format import write_dataset
from roverslam.datasets.ply import read_points_ply
from roverslam.datasets.records import FrameTruth, Trajectory
from roverslam.perception.lidar import lidar_model, mount_from_config
from roverslam.perception.pcd import read_scan_pcd
from roverslam.perception.renderer import LidarRenderer
from roverslam.perception.scene import LidarScene
from roverslam.sim.terrain import build_site, terrain_height, terrain_normal
from typer.testing import CliRunner

from roverslam.cli import app

runner = CliRunner()


def _yaml(tmp_path: Path, sc: Scenario) -> Path:
    path = tmp_path / "small.yaml"
    path.write_text(sc.to_yaml())
    return path


@pytest.mark.slow
def test_render_writes_ply_pcd_and_a_range_image(tmp_path: Path, small_scenario) -> None:
    out = tmp_path / "scan"
    res = runner.invoke(
        app,
        [
            "render",
            str(_yaml(tmp_path, small_scenario)),
            "--at",
            "600",
            "--preset",
            "VLP-16",
            "--out",
            str(out),
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["preset"] == "VLP-16" and summary["n_points"] > 5000
    ply = read_points_ply(out / "scan.ply")
    assert len(ply["x"]) == summary["n_points"]
    assert ply["label"].dtype == np.uint32 and ply["ring"].max() < 16
    pcd = read_scan_pcd(out / "scan.pcd")
    np.testing.assert_array_equal(pcd["positions"][:, 0], ply["x"])
    np.testing.assert_array_equal(pcd["label"], ply["label"])
    assert (out / "range_image.png").stat().st_size > 1000
    # 600 s at 38 m/h on the straight line from the origin towards (30, 40): 6.33 m along it
    T = np.array(summary["T_world_base"])
    np.testing.assert_allclose(T[:2, 3], 38 / 3600 * 600 * np.array([0.6, 0.8]), atol=1e-9)
    # standing on the terrain: on its surface, z axis along the ground normal, heading kept
    hf = build_site(small_scenario).heightfield
    assert T[2, 3] == pytest.approx(float(terrain_height(hf, T[0, 3], T[1, 3])), abs=1e-9)
    np.testing.assert_allclose(T[:3, 2], terrain_normal(hf, T[0, 3], T[1, 3]), atol=1e-9)
    assert np.arctan2(T[1, 0], T[0, 0]) == pytest.approx(np.arctan2(0.8, 0.6), abs=0.05)


def test_render_with_an_unknown_preset_exits_2_naming_the_field(tmp_path: Path) -> None:
    res = runner.invoke(app, ["render", "--preset", "VLP-99", "--out", str(tmp_path / "x")])
    assert res.exit_code == 2
    assert "sensors.lidar.preset" in res.stderr and "Traceback" not in res.output


def test_landmarks_on_a_scenario_reports_recall_precision_and_error(
    tmp_path: Path, small_scenario
) -> None:
    out = tmp_path / "lm"
    res = runner.invoke(
        app,
        [
            "landmarks",
            str(_yaml(tmp_path, small_scenario)),
            "--out",
            str(out),
            "--spacing",
            "25",
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    s = json.loads(res.stdout)
    assert s["scans"] == 3  # 50 m line, a scan every 25 m
    for key in ("recall", "precision", "centre_error_median_m", "centre_error_p95_m"):
        assert key in s
    assert s["population"]["rocks"] > 0 and s["recall"] >= 0.9 and s["precision"] >= 0.9
    assert s["ideal_observations_per_scan"] > 0
    assert (out / "landmarks.png").stat().st_size > 1000
    assert json.loads((out / "landmarks.json").read_text())["recall"] == s["recall"]


@pytest.mark.slow
def test_landmarks_on_a_dataset_folder(tmp_path: Path, small_scenario) -> None:
    site = build_site(small_scenario)
    model = lidar_model(small_scenario.sensors.lidar)
    renderer = LidarRenderer(LidarScene.from_site(site), model)
    mount = mount_from_config(small_scenario)
    times = np.array([0.0, 60.0])
    poses = np.stack([np.eye(4), np.eye(4)])
    poses[:, :3, 3] = [[5.0, 5.0, 0.0], [10.0, 12.0, 0.0]]
    renders = [
        renderer.render_full(poses[k] @ mount, t, np.random.default_rng(k), truth=False)
        for k, t in enumerate(times)
    ]
    frames = tuple(
        Frame(k, t, (), (), (), r.scan) for k, (t, r) in enumerate(zip(times, renders, strict=True))
    )
    truths = tuple(FrameTruth(k, poses[k], point_labels=r.labels) for k, r in enumerate(renders))
    ds = InMemoryDataset(
        frames, (), Trajectory(times, poses), site.rocks, mount, small_scenario, truths=truths
    )
    write_dataset(ds, tmp_path / "ds", small_scenario)
    res = runner.invoke(
        app, ["landmarks", str(tmp_path / "ds"), "--out", str(tmp_path / "lm"), "--json"]
    )
    assert res.exit_code == 0, res.output
    s = json.loads(res.stdout)
    assert s["source"] == "dataset" and s["scans"] == 2
    assert s["population"]["detections"] > 0 and s["precision"] >= 0.9


@pytest.mark.parametrize("at", ["-5", "1e9", "nan", "inf"])
def test_render_outside_the_traverse_exits_2_naming_at(tmp_path: Path, at: str) -> None:
    """The paper's straight line reaches (100, 350) m at 38 m/h after 34,484 s: a scan time
    before 0 or after that is refused before anything is built."""
    res = runner.invoke(app, ["render", "--at", at, "--out", str(tmp_path / "x")])
    assert res.exit_code == 2, res.output
    assert res.stderr.startswith("error: --at: ") and "outside the traverse" in res.stderr
    assert "Traceback" not in res.output and not (tmp_path / "x").exists()


def test_render_at_the_end_of_the_straight_line_is_accepted(small_scenario) -> None:
    from roverslam.scan_pipeline import check_at, straight_line_end_s

    end = straight_line_end_s(small_scenario)  # 50 m at 38 m/h
    assert end == pytest.approx(50.0 / (38.0 / 3600.0))
    check_at(0.0, end, "the straight line")
    check_at(end, end, "the straight line")
    with pytest.raises(ConfigError, match=r"--at: .* \[0, 4736.84\] s \(the simulated traverse\)"):
        check_at(end + 1.0, end, "the simulated traverse")


def test_render_with_a_lowercase_preset_reports_the_canonical_name(
    tmp_path: Path, small_scenario
) -> None:
    out = tmp_path / "scan"
    yaml_path = _yaml(tmp_path, small_scenario)
    res = runner.invoke(
        app, ["render", str(yaml_path), "--preset", "vlp-16", "--out", str(out), "--json"]
    )
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["preset"] == "VLP-16"


def test_render_takes_a_dataset_folder_as_its_help_says(tmp_path: Path, small_scenario) -> None:
    # a dataset folder's scenario.yaml is the scenario that made it: the same scan
    (tmp_path / "ds").mkdir()
    _yaml(tmp_path / "ds", small_scenario).rename(tmp_path / "ds" / "scenario.yaml")
    args = ["--at", "600", "--preset", "VLP-16", "--json"]
    a = runner.invoke(app, ["render", str(tmp_path / "ds"), *args, "--out", str(tmp_path / "a")])
    b = runner.invoke(
        app, ["render", str(tmp_path / "ds" / "scenario.yaml"), *args, "--out", str(tmp_path / "b")]
    )
    assert a.exit_code == 0 and b.exit_code == 0, a.stderr
    assert (tmp_path / "a" / "scan.ply").read_bytes() == (tmp_path / "b" / "scan.ply").read_bytes()
    (tmp_path / "empty").mkdir()
    res = runner.invoke(app, ["render", str(tmp_path / "empty"), *args, "--out", str(tmp_path)])
    assert res.exit_code == 2 and "without scenario.yaml" in res.stderr
