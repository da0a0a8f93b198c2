"""``roverslam perceive`` on a tiny dataset with scans, and the perception-method registry:
every entry through one contract, plug-ins, refusals."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from roverslam.datasets import open as open_dataset
from roverslam.datasets.errors import ConfigError
from roverslam.datasets.format import DatasetWriter
from roverslam.perception.lidar import preset
from typer.testing import CliRunner

import roverslam.perception_methods as PM
from roverslam.cli import app
from roverslam.perceive import ScoredScan, run_methods
from roverslam.synthetic import synthetic_dataset

runner = CliRunner()


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """A small synthetic dataset with its scans and point labels, as ``generate`` writes one
    (13 frames of ~2,000 returns)."""
    ds = synthetic_dataset(seed=6, n_epochs=12, scans=True, scan_kwargs={"n_azimuth": 180})
    out = tmp_path_factory.mktemp("perceive") / "ds"
    w = DatasetWriter(out, ds.scenario, seed=6, mount=ds.T_base_lidar)
    w.begin()
    for f in ds:
        w.write_frame(f, ds.frame_truth(f.index))
    w.finish(ds.times, ds.odometry, ds.groundtruth, ds.landmarks, "")
    return out


@pytest.fixture
def isolated_registry(monkeypatch):
    monkeypatch.setattr(PM, "_REGISTRY", dict(PM._REGISTRY))


def _all_ground(options):
    return lambda inputs: np.ones(len(inputs.points_level), bool)


@dataclass(frozen=True)
class _Thresh:
    below_m: float = -1.0  # [m] level-frame height under which a return is ground


def _below(options: _Thresh):
    return lambda inputs: inputs.points_level[:, 2] < options.below_m


ALL_GROUND = PM.PerceptionMethodSpec(
    "all-ground", "every return is ground", "ground", f"{__name__}:_all_ground"
)
PLUGINS = [
    ALL_GROUND,
    PM.PerceptionMethodSpec(
        "below", "a height threshold", "ground", f"{__name__}:_below", _Thresh(-1.5)
    ),
]
ABSENT = PM.PerceptionMethodSpec(
    "needs-absent",
    "needs a module that is not installed",
    "ground",
    f"{__name__}:_all_ground",
    requires=("roverslam_no_such_module",),
)


def test_perceive_writes_its_files_and_counts_every_ground_point(dataset: Path, tmp_path) -> None:
    out = tmp_path / "p"
    res = runner.invoke(
        app, ["perceive", str(dataset), "--methods", "ours-ground,euclidean", "--out", str(out)]
    )
    assert res.exit_code == 0, res.stderr
    for name in ("metrics.json", "metrics.md", "perception.png", "report.html"):
        assert (out / name).is_file(), name
    m = json.loads((out / "metrics.json").read_text())
    assert set(m["methods"]) == {"ours-ground", "euclidean"}
    ds = open_dataset(dataset)
    n_ground = sum(int((ds.frame_truth(i).point_labels == 0).sum()) for i in range(len(ds)))
    g = m["methods"]["ours-ground"]["ground"]
    assert g["tp"] + g["fn"] == n_ground  # every ground-labelled point of every scan scored
    assert m["scans"] == len(ds) == len(m["methods"]["ours-ground"]["per_scan"])
    assert g["f1"] > 0.9  # measured 0.977 on this dataset
    d = m["methods"]["euclidean"]["detection"]
    assert [r["lo"] for r in d["by_returns"]] == [1, 5, 10, 20]
    md = (out / "metrics.md").read_text()
    assert "| ours-ground |" in md
    assert [r["lo"] for r in d["nees_by_range"]] == [0, 10, 20, 30, 40, 60]
    assert "NEES of the matched detections by range" in md


def test_every_n_and_json(dataset: Path, tmp_path) -> None:
    res = runner.invoke(
        app,
        [
            "perceive",
            str(dataset),
            "--methods",
            "ours-ground",
            "--every",
            "5",
            "--out",
            str(tmp_path / "p"),
            "--json",
        ],
    )
    assert res.exit_code == 0, res.stderr
    m = json.loads(res.stdout)
    assert (m["scans"], m["every"], m["frames"]) == (3, 5, 13)  # frames 0, 5, 10
    assert m["variants"]["ours-ground"]["ground_f1"] > 0.9


def test_a_bad_method_name_exits_2_naming_it(dataset: Path, tmp_path) -> None:
    res = runner.invoke(
        app, ["perceive", str(dataset), "--methods", "ours-ground,nope", "--out", str(tmp_path)]
    )
    assert res.exit_code == 2
    assert "unknown nope" in res.stderr and "ours-ground" in res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_a_foreign_output_folder_is_refused(dataset: Path, tmp_path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    res = runner.invoke(
        app,
        ["perceive", str(dataset), "--methods", "ours-ground", "--out", str(tmp_path), "--force"],
    )
    assert res.exit_code == 2
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_plugins_run_beside_the_built_ins_and_absent_extras_are_skipped(
    dataset: Path, tmp_path, isolated_registry
) -> None:
    res = runner.invoke(
        app,
        [
            "perceive",
            str(dataset),
            "--methods",
            "ours-ground,all-ground,below,needs-absent",
            "--plugin",
            f"{__name__}:PLUGINS",
            "--plugin",
            f"{__name__}:ABSENT",
            "--out",
            str(tmp_path / "p"),
            "--json",
        ],
    )
    assert res.exit_code == 0, res.stderr
    m = json.loads(res.stdout)
    every = m["variants"]["all-ground"]
    assert every["ground_recall"] == 1.0  # everything called ground: nothing missed
    assert every["ground_precision"] < 1.0  # and every rock return taken for ground
    assert "roverslam_no_such_module" in m["skipped"]["needs-absent"]
    full = json.loads((tmp_path / "p" / "metrics.json").read_text())
    assert full["methods"]["below"]["options"] == {"below_m": -1.5}
    assert full["methods"]["below"]["source"] == f"--plugin {__name__}:PLUGINS"


def test_a_plugin_name_taken_by_a_built_in_is_refused(isolated_registry) -> None:
    from dataclasses import replace

    with pytest.raises(ConfigError, match="taken"):
        PM.register(replace(ALL_GROUND, name="ours-ground"))
    with pytest.raises(ConfigError, match="kind"):
        PM.register(replace(ALL_GROUND, kind="sky"))


def _scene_scan() -> ScoredScan:
    """A VLP-16 scan 1.8 m above a level plane with a 0.5 m rock at (8, 3) m, buried by a
    quarter of its diameter (as build_site seats rocks)."""
    from roverslam.datasets.geometry import se3
    from roverslam.datasets.records import Landmark
    from roverslam.perception.renderer import LidarRenderer
    from roverslam.perception.scene import LidarScene

    from tests.perception.conftest import plane_mesh, sphere_mesh

    model = preset("VLP-16")
    centre = np.array([8.0, 3.0, 0.25])
    scene = LidarScene([plane_mesh(0.0), sphere_mesh(centre, 0.5, 1, subdivisions=3)])
    T_wl = se3(t=[0.0, 0.0, 1.8])
    res = LidarRenderer(scene, model).render_full(T_wl, rng=np.random.default_rng(0), truth=False)
    rocks = (Landmark(1, centre, 0.5),)
    return ScoredScan(0, res.scan, model, np.eye(4), 1.8, res.labels, rocks, T_wl)


@pytest.mark.parametrize("name", [s.name for s in PM.BUILTINS])
def test_every_built_in_keeps_the_method_contract(name: str) -> None:
    spec = PM.registry()[name]
    if spec.missing():
        pytest.skip(spec.missing())
    scores, skipped = run_methods([_scene_scan()], [spec])
    assert not skipped
    s = scores[name].summary()
    assert s["kind"] == spec.kind and s["scans"] == 1 and s["time_ms_median"] >= 0.0
    if spec.kind == "ground":  # a level plane and one rock: what is called ground is ground
        assert s["ground"]["precision"] > 0.95 and s["ground"]["recall"] > 0.5
    else:
        d = s["detection"]
        assert d["by_returns"][-1]["rocks"] == 1  # the rock's returns: the >= 20 row
        assert d["recall"] == 1.0


def test_our_ground_segmentation_finds_a_level_plane_and_leaves_the_rock() -> None:
    scores, _ = run_methods([_scene_scan()], [PM.registry()["ours-ground"]])
    g = scores["ours-ground"].summary()["ground"]
    assert g["f1"] > 0.99 and g["fp"] <= 5  # of the rock's returns, at most its foot
