"""``roverslam view``: a recording of a tiny generated dataset and its bench, read back entity by
entity (what was logged where, how many, at which mission times); the refusals; the kernels."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import roverslam.datasets as rd
from numpy.testing import assert_allclose, assert_array_equal
from roverslam.datasets.config import Scenario
from roverslam.datasets.estimate_io import read_covariance_csv
from roverslam.datasets.trajectory_io import read_landmark_map
from scipy.stats import chi2
from typer.testing import CliRunner

from roverslam.bench import FULL_CHAIN, run_bench
from roverslam.cli import app
from roverslam.generate import generate
from roverslam.rrd import read_recording
from roverslam.view import DEFAULT_MAX_POINTS, ENTITIES, resolve_inputs
from roverslam.view_kernels import (
    ELLIPSE_SCALE,
    decimate,
    ellipse_axes,
    height_colours,
    label_colours,
)
from tests.roverslam.conftest import tiny_scenario

runner = CliRunner()
VARIANTS = ("dr", "ekf")


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The demo's layout on the tiny scenario: dataset/ and bench/ (dr and ekf-jcbb)."""
    root = tmp_path_factory.mktemp("view")
    generate(Scenario.model_validate(tiny_scenario("tiny-view", seed=4)), root / "dataset")
    ds = rd.open(root / "dataset")
    run_bench(ds, list(VARIANTS), root / "bench", seed=0, figures=False, **FULL_CHAIN)
    return root


def _view(*args: str) -> tuple[int, str, str]:
    res = runner.invoke(app, ["view", *args])
    return res.exit_code, res.stdout, res.stderr


@pytest.fixture(scope="module")
def recording(run_folder: Path) -> tuple[Path, dict]:
    out = run_folder / "rec.rrd"
    code, stdout, stderr = _view(str(run_folder), "--out", str(out), "--json")
    assert code == 0, stderr
    return out, json.loads(stdout)


def _xyz_world(points: np.ndarray, T_world_lidar: np.ndarray) -> np.ndarray:
    return points.astype(np.float64) @ T_world_lidar[:3, :3].T + T_world_lidar[:3, 3]


@pytest.mark.slow
def test_the_recording_holds_the_site_scans_truth_and_rays(run_folder: Path, recording) -> None:
    out, summary = recording
    rec = read_recording(out)
    ds = rd.open(run_folder / "dataset")
    n = len(ds)
    assert summary["frames"] == n and summary["bytes"] == out.stat().st_size
    # the site: the terrain grid of the scenario (40 m at 0.5 m: 81 x 81 vertices) and rocks
    terrain = rec[ENTITIES["terrain"]]
    assert terrain.static
    assert terrain.components["Mesh3D:vertex_positions"][0].shape == (81 * 81, 3)
    assert terrain.components["Mesh3D:triangle_indices"][0].shape == (2 * 80 * 80, 3)
    rocks = rec[ENTITIES["rocks"]].components["Mesh3D:triangle_indices"][0]
    assert len(rocks) > 0
    # the true trajectory, one vertex per frame
    strip = rec[ENTITIES["truth"]].components["LineStrips3D:strips"][0][0]
    assert_allclose(strip, ds.groundtruth.positions_xyz, atol=1e-4)
    # one scan per frame at the frame's mission time, decimated, placed with the true pose
    scan = rec[ENTITIES["scan"]]
    assert_allclose(scan.times_s, ds.times, atol=1e-9)
    positions = scan.components["Points3D:positions"]
    for i in (0, n - 1):
        s = ds.scan(i)
        idx = decimate(len(s), DEFAULT_MAX_POINTS)
        T = ds.frame_truth(i).T_world_base @ ds.T_base_lidar
        assert_allclose(positions[i], _xyz_world(s.points[idx], T), atol=1e-3)
    assert summary["points"] == sum(len(p) for p in positions)
    # the rays: one per extracted observation, each as long as its range
    strips = rec[ENTITIES["rays"]].components["LineStrips3D:strips"]
    assert [len(s) for s in strips] == [len(ds[i].observations) for i in range(n)]
    assert summary["rays"] == sum(len(s) for s in strips) > 0
    i = next(k for k in range(n) if ds[k].observations)
    lengths = [float(np.linalg.norm(seg[1] - seg[0])) for seg in strips[i]]
    ranges = [z.range for z in ds[i].observations]
    # the ray lies in the base frame's horizontal plane: its length is the range (atol_m 1 mm)
    assert_allclose(lengths, ranges, atol=1e-3)
    assert len(rec[ENTITIES["rover"]].components["Transform3D:translation"]) == n


@pytest.mark.slow
def test_each_variant_brings_its_trajectory_ellipses_and_map(run_folder: Path, recording) -> None:
    out, summary = recording
    rec = read_recording(out)
    assert summary["variants"] == ["dr", "ekf-jcbb"]
    poses = run_folder / "bench" / "poses"
    for name in summary["variants"]:
        base = f"{ENTITIES['variants']}/{name}"
        t, P = read_covariance_csv(poses / f"{name}_cov.csv")
        pose = rec[f"{base}/pose"]
        assert_allclose(pose.times_s, t, atol=1e-9)
        traj = rec[f"{base}/trajectory"].components["LineStrips3D:strips"][0][0]
        xy = np.loadtxt(poses / f"{name}_tum.txt")[:, 1:3]
        assert_allclose(traj[:, :2], xy, atol=1e-3)
        cov = rec[f"{base}/covariance"]
        half = np.concatenate(cov.components["Ellipsoids3D:half_sizes"])[:, :2]
        expect, _ = ellipse_axes(P[:, :2, :2])
        assert_allclose(half, expect, rtol=1e-5)
    m = read_landmark_map(poses / "ekf-jcbb_map.csv")
    got = rec[f"{ENTITIES['variants']}/ekf-jcbb/map"].components["Ellipsoids3D:centers"][0]
    assert len(got) == len(m.xy) == summary["variants_logged"]["ekf-jcbb"]["landmarks"] > 0
    assert_allclose(got[:, :2], m.xy, atol=1e-3)
    assert f"{ENTITIES['variants']}/dr/map" not in rec  # dead reckoning maps nothing


@pytest.mark.slow
def test_labels_colour_the_points_by_truth_and_every_thins_the_frames(run_folder: Path) -> None:
    out = run_folder / "labels.rrd"
    code, _, err = _view(
        str(run_folder / "dataset"), "--out", str(out), "--labels", "--every", "3",
        "--max-points", "500",
    )  # fmt: skip
    assert code == 0, err
    rec = read_recording(out)
    ds = rd.open(run_folder / "dataset")
    scan = rec[ENTITIES["scan"]]
    frames = list(range(0, len(ds), 3))
    assert_allclose(scan.times_s, ds.times[frames], atol=1e-9)
    for row, i in enumerate(frames):
        labels = ds.frame_truth(i).point_labels
        idx = decimate(len(labels), 500)
        rgb = label_colours(labels[idx]).astype(np.uint32)
        packed = (rgb[:, 0] << 24) | (rgb[:, 1] << 16) | (rgb[:, 2] << 8) | 0xFF
        assert_array_equal(scan.components["Points3D:colors"][row], packed)
        assert len(idx) <= 500
    assert not any(k.startswith(ENTITIES["variants"]) for k in rec)  # no run given


@pytest.mark.slow
def test_it_replaces_its_own_recording_and_nothing_else(run_folder: Path, recording) -> None:
    out, _ = recording
    code, _, err = _view(str(run_folder), "--out", str(out), "--max-points", "0")
    assert code == 0, err
    assert ENTITIES["scan"] not in read_recording(out)  # replaced: no scans this time
    foreign = run_folder / "notes.rrd"
    foreign.write_text("mine\n")
    code, _, err = _view(str(run_folder), "--out", str(foreign))
    assert code == 2 and str(foreign) in err and "not a recording roverslam wrote" in err
    assert foreign.read_text() == "mine\n"
    link = run_folder / "link.rrd"
    link.symlink_to(out)
    code, _, err = _view(str(run_folder), "--out", str(link))
    assert code == 2 and "symbolic link" in err
    assert not list(run_folder.glob(".*.tmp"))  # no temporary file left


@pytest.mark.slow
def test_the_demo_writes_its_recording_of_the_full_chain_bench(run_folder: Path) -> None:
    from roverslam.pipeline import _demo_recording

    summary = _demo_recording(run_folder / "dataset", run_folder, site=None)
    out = run_folder / "recording.rrd"
    assert summary["out"] == str(out) and summary["variants"] == ["dr", "ekf-jcbb"]
    assert f"{ENTITIES['variants']}/ekf-jcbb/map" in read_recording(out)


def test_a_bad_path_or_option_exits_2_naming_it(tmp_path: Path) -> None:
    missing = tmp_path / "nowhere"
    code, _, err = _view(str(missing), "--out", str(tmp_path / "r.rrd"))
    assert code == 2 and str(missing) in err
    code, _, err = _view(str(tmp_path), "--out", str(tmp_path / "r.txt"))
    assert code == 2 and "--out" in err and ".rrd" in err
    run = tmp_path / "run"
    run.mkdir()
    code, _, err = _view(str(tmp_path), "--run", str(run), "--out", str(tmp_path / "r.rrd"))
    assert code == 2 and str(run) in err and "metrics.json" in err
    (run / "metrics.json").write_text("{}")
    code, _, err = _view(str(run), "--out", str(tmp_path / "r.rrd"))
    assert code == 2 and "roverslam view DATASET --run" in err


def test_without_rerun_it_exits_2_with_the_install_hint(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun raises ImportError
    (tmp_path / "dataset").mkdir()
    code, _, err = _view(str(tmp_path), "--out", str(tmp_path / "r.rrd"))
    assert code == 2 and "rerun-sdk" in err and "roverslam[viz]" in err


def test_the_inputs_resolve_from_a_demo_folder_or_a_run_folder(tmp_path: Path) -> None:
    (tmp_path / "dataset").mkdir()
    (tmp_path / "bench").mkdir()
    (tmp_path / "bench" / "metrics.json").write_text("{}")
    bench = tmp_path / "bench"
    assert resolve_inputs(tmp_path) == (tmp_path / "dataset", bench)
    assert resolve_inputs(bench) == (tmp_path / "dataset", bench)
    assert resolve_inputs(tmp_path / "dataset") == (tmp_path / "dataset", None)
    assert resolve_inputs(tmp_path / "dataset", bench) == (tmp_path / "dataset", bench)


def test_spawn_opens_the_viewer_only_where_there_is_a_display(monkeypatch) -> None:
    import subprocess

    from roverslam import rrd

    calls = []
    monkeypatch.setattr(subprocess, "Popen", lambda args, **kw: calls.append(args))
    monkeypatch.setattr(rrd.sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert rrd.spawn_viewer(Path("r.rrd")) is False and calls == []
    monkeypatch.setenv("DISPLAY", ":0")
    assert rrd.spawn_viewer(Path("r.rrd")) is True
    assert calls == [[sys.executable, "-m", "rerun", "r.rrd"]]


# --- kernels ---------------------------------------------------------------------------------


@pytest.mark.parametrize(("n", "cap"), [(0, 10), (5, 10), (10, 10), (11, 10), (52_593, 10_000)])
def test_decimation_keeps_every_kth_point_and_at_most_the_cap(n: int, cap: int) -> None:
    idx = decimate(n, cap)
    k = -(-n // cap) if n else 1
    assert len(idx) <= cap and len(idx) == len(range(0, n, k))
    assert_array_equal(idx, np.arange(0, n, k))
    assert len(decimate(n, 0)) == 0


def test_the_ellipse_of_a_rotated_covariance() -> None:
    # sigma 2 m along 30 deg, 1 m across it: half axes 2 and 1 times the 95 % scale
    a = np.deg2rad(30.0)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    half, angle = ellipse_axes(R @ np.diag([4.0, 1.0]) @ R.T)
    assert_allclose(half, [2.0 * ELLIPSE_SCALE, ELLIPSE_SCALE], rtol=1e-12)
    assert_allclose(np.mod(angle, np.pi), a, atol=1e-12)
    # the chi^2 (2 dof) 95 % quantile, 5.991 (NIST/SEMATECH e-Handbook of Statistical
    # Methods, 1.3.6.7.4, critical values of the chi-square distribution)
    assert_allclose(ELLIPSE_SCALE**2, 5.991, atol=1e-3)
    assert_allclose(ELLIPSE_SCALE**2, chi2.ppf(0.95, 2), rtol=1e-12)


def test_height_colours_run_the_viridis_map_and_clamp() -> None:
    # viridis' ends: #440154 and #fde725 (matplotlib's _cm_listed table)
    rgb = height_colours(np.array([-5.0, 0.0, 10.0, 20.0]), 0.0, 10.0)
    assert_array_equal(rgb, [[68, 1, 84], [68, 1, 84], [253, 231, 37], [253, 231, 37]])


def test_label_colours_tell_rocks_apart_from_the_ground() -> None:
    rgb = label_colours(np.array([0, 1, 2, 1, 11]))
    assert (rgb[0] != rgb[1]).any() and (rgb[1] != rgb[2]).any()
    assert_array_equal(rgb[1], rgb[3])
    assert_array_equal(rgb[1], rgb[4])  # the palette's ten colours, in turn
