"""The loader registry: our folder, the KITTI odometry layout, folders of BIN/PCD/PLY scans."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import roverslam.datasets as rd
from numpy.testing import assert_allclose, assert_array_equal
from roverslam.datasets.dataset import Dataset, InMemoryDataset
from roverslam.datasets.exporters import export
from roverslam.datasets.format import write_dataset
from roverslam.datasets.geometry import invert, rpy_to_matrix, se3
from roverslam.datasets.ply import write_points_ply
from roverslam.datasets.scan_io import read_pcd, read_scan_file
from roverslam.datasets.tables import calib_text, kitti_poses_text, times_text


def _kitti_tree(root: Path, scans, cam_poses, Tr) -> Path:
    """The devkit layout: sequences/07/{velodyne,calib.txt,times.txt}, poses/07.txt."""
    seq = root / "sequences" / "07"
    (seq / "velodyne").mkdir(parents=True)
    for i, s in enumerate(scans):
        rec = np.column_stack([s.points, s.intensity]).astype("<f4")
        (seq / "velodyne" / f"{i:06d}.bin").write_bytes(rec.tobytes())
    P = np.zeros((3, 4))
    (seq / "calib.txt").write_text(calib_text({"P0": P, "Tr": Tr}))
    (seq / "times.txt").write_text(times_text(0.1 * np.arange(len(scans))))
    (root / "poses").mkdir()
    (root / "poses" / "07.txt").write_text(kitti_poses_text(cam_poses))
    return seq


def _dataset_for(kind: str, root: Path, tiny: InMemoryDataset) -> Path:
    """One folder per registry entry, for the contract test."""
    if kind == "roverslam":
        write_dataset(tiny, root / "ours", rd.Scenario(name="tiny"))
        return root / "ours"
    if kind == "kitti":
        lidar = tiny.groundtruth.poses
        return _kitti_tree(root / "kitti", [f.scan for f in tiny], lidar, np.eye(4))
    export(tiny, root / "ply", "ply")
    return root / "ply"


@pytest.mark.parametrize("kind", sorted(rd.LOADERS))
def test_every_loader_keeps_the_dataset_contract(
    tmp_path: Path, tiny_dataset: InMemoryDataset, kind: str
) -> None:
    path = _dataset_for(kind, tmp_path, tiny_dataset)
    for ds in (rd.open(path), rd.open(path, format=kind)):
        assert isinstance(ds, Dataset) and type(ds) is type(rd.open(path, format=kind))
        assert len(ds) == len(tiny_dataset)
        times = ds.times
        assert times.shape == (len(ds),) and np.all(np.diff(times) > 0)
        assert ds.T_base_lidar.shape == (4, 4)
        for i, frame in enumerate(ds):
            assert frame.index == i and frame.t == times[i]
            assert frame.scan is not None and frame.scan.t == frame.t
            assert_array_equal(frame.scan.points, tiny_dataset[i].scan.points)
        truth = ds.groundtruth
        if truth is not None:
            assert truth.poses.shape == (len(ds), 4, 4)


def test_kitti_camera_poses_become_lidar_poses_through_tr(
    tmp_path: Path, tiny_dataset: InMemoryDataset
) -> None:
    # KITTI devkit: poses are camera-0 poses; T_velo = Tr^-1 P Tr, Tr = T_cam_velo
    Tr = se3(rpy_to_matrix(-np.pi / 2, 0.0, -np.pi / 2), [0.27, -0.08, -0.01])
    lidar = invert(tiny_dataset.groundtruth.poses[0]) @ tiny_dataset.groundtruth.poses
    cam = Tr @ lidar @ invert(Tr)
    seq = _kitti_tree(tmp_path, [f.scan for f in tiny_dataset], cam, Tr)
    ds = rd.open(seq)
    assert_allclose(ds.groundtruth.poses, lidar, atol=1e-12)
    assert_allclose(ds.times, 0.1 * np.arange(len(ds)))
    assert ds.odometry == () and ds[0].observations == ()


def test_our_folder_read_as_kitti_gives_base_truth_through_the_mount(
    tmp_path: Path, tiny_dataset: InMemoryDataset
) -> None:
    """poses.txt holds the LIDAR poses; calib.txt's Tr_base_lidar turns them into base poses,
    in the frame of the first LIDAR pose."""
    write_dataset(tiny_dataset, tmp_path / "ds", rd.Scenario(name="tiny"))
    ds = rd.open(tmp_path / "ds", format="kitti")
    mount = tiny_dataset.T_base_lidar
    T_wl = tiny_dataset.groundtruth.poses @ mount
    assert_array_equal(ds.T_base_lidar, mount)
    assert_allclose(ds.groundtruth.poses, invert(T_wl[0]) @ T_wl @ invert(mount), atol=1e-12)
    assert_array_equal(ds.times, tiny_dataset.times)


def test_pcd_ascii_and_binary_read_the_same_points(tmp_path: Path) -> None:
    pts = np.array([[1.0, 2.0, 3.0], [-4.5, 0.25, 8.0], [np.nan, np.nan, np.nan]], np.float32)
    inten = np.array([0.1, 0.9, 0.0], np.float32)
    head = (
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\n"
        "COUNT 1 1 1 1\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\n"
    )
    (tmp_path / "a.pcd").write_text(
        head
        + "DATA ascii\n"
        + "".join(f"{p[0]} {p[1]} {p[2]} {i}\n" for p, i in zip(pts, inten, strict=False))
    )
    rec = np.column_stack([pts, inten]).astype("<f4")
    (tmp_path / "b.pcd").write_bytes((head + "DATA binary\n").encode() + rec.tobytes())
    a, b = read_scan_file(tmp_path / "a.pcd"), read_scan_file(tmp_path / "b.pcd")
    assert len(a) == 2  # the NaN (no-return) point of an organised cloud is dropped
    assert_array_equal(a.points, pts[:2])
    assert_array_equal(b.points, pts[:2])
    assert_allclose(a.intensity, inten[:2])
    (tmp_path / "c.pcd").write_bytes((head + "DATA binary\n").encode() + rec.tobytes()[:-20])
    with pytest.raises(rd.DatasetError, match="c.pcd: truncated"):
        read_pcd(tmp_path / "c.pcd")
    (tmp_path / "d.pcd").write_text(head + "DATA binary_compressed\n")
    with pytest.raises(rd.DatasetError, match="not supported"):
        read_pcd(tmp_path / "d.pcd")


def test_scan_folder_sorts_numerically_and_mixes_types(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    clouds = [rng.normal(size=(5 + k, 3)).astype(np.float32) for k in range(3)]
    write_points_ply(tmp_path / "scan_2.ply", clouds[0])
    rec = np.column_stack([clouds[1], np.zeros(6)]).astype("<f4")
    (tmp_path / "scan_10.bin").write_bytes(rec.tobytes())
    write_points_ply(tmp_path / "scan_11.ply", clouds[2])
    (tmp_path / "notes.txt").write_text("ignored")
    ds = rd.open(tmp_path, period_s=0.5)
    assert [len(f.scan) for f in ds] == [5, 6, 7]
    assert_array_equal(ds.times, [0.0, 0.5, 1.0]) and ds.groundtruth is None


def test_open_names_what_it_cannot_read(tmp_path: Path) -> None:
    with pytest.raises(rd.DatasetError, match="no such dataset folder"):
        rd.open(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(rd.DatasetError, match="not a dataset this roverslam reads"):
        rd.open(tmp_path / "empty")
    with pytest.raises(rd.DatasetError, match="unknown dataset format"):
        rd.open(tmp_path / "empty", format="lasfile")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "000000.bin").write_bytes(b"\0" * 17)
    with pytest.raises(rd.DatasetError, match="000000.bin: truncated"):
        rd.open(tmp_path / "bad")[0]


def test_register_refuses_a_taken_name() -> None:
    with pytest.raises(ValueError, match="registered already"):
        rd.register("kitti", "x:y", lambda p: False, "again")


def test_scenario_of_another_version_drops_unknown_fields(tmp_path: Path, caplog) -> None:
    from roverslam.datasets.loaders import _read_scenario

    p = tmp_path / "scenario.yaml"
    p.write_text("name: old\ndynamics:\n  retired_gain: 1.0\nrover:\n  mass_kg: 300\n")
    sc = _read_scenario(p)
    assert sc.name == "old" and sc.rover.mass_kg == 300
    assert "dynamics.retired_gain" in caplog.text
    p.write_text("rover:\n  mass_kg: -3\n")  # a bad value is still an error naming the field
    with pytest.raises(rd.DatasetError, match="rover.mass_kg"):
        _read_scenario(p)
