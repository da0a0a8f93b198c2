"""The dataset folder: write-read round trip of every file, manifest, resume, clear errors."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import roverslam.datasets as rd
from numpy.testing import assert_allclose, assert_array_equal
from roverslam.datasets import tables
from roverslam.datasets.config import Scenario
from roverslam.datasets.dataset import InMemoryDataset
from roverslam.datasets.format import TEXT_FILES, frame_files, write_dataset
from roverslam.datasets.geometry import rpy_to_matrix
from roverslam.datasets.scan_io import labels_bytes

from tests.datasets.conftest import make_tiny_dataset


def _files(root: Path) -> dict[str, bytes]:
    return {
        p.relative_to(root).as_posix(): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def test_every_stream_round_trips(
    tmp_path: Path, tiny_dataset: InMemoryDataset, tiny_scenario: Scenario
) -> None:
    write_dataset(tiny_dataset, tmp_path / "ds", tiny_scenario, card="# card\n")
    ds = rd.open(tmp_path / "ds")
    assert len(ds) == len(tiny_dataset)
    assert_array_equal(ds.times, tiny_dataset.times)
    assert ds.odometry == tiny_dataset.odometry
    assert_array_equal(ds.T_base_lidar, tiny_dataset.T_base_lidar)
    assert ds.scenario == tiny_scenario
    assert_allclose(ds.groundtruth.poses, tiny_dataset.groundtruth.poses, atol=1e-12)
    assert_array_equal(ds.groundtruth.times, tiny_dataset.groundtruth.times)
    for a, b in zip(ds.landmarks, tiny_dataset.landmarks, strict=True):
        assert a.id == b.id and abs(a.radius - b.radius) < 1e-6
        assert_allclose(a.centre, b.centre, atol=1e-6)  # landmarks.csv keeps micrometres
    for got, want in zip(ds, tiny_dataset, strict=True):
        assert (got.index, got.t, got.odometry) == (want.index, want.t, want.odometry)
        for field in ("points", "intensity", "ring", "time_offset"):
            assert_array_equal(getattr(got.scan, field), getattr(want.scan, field))
            assert getattr(got.scan, field).dtype == getattr(want.scan, field).dtype
        for zs_got, zs_want in (
            (got.observations, want.observations),
            (got.ideal_observations, want.ideal_observations),
        ):
            assert len(zs_got) == len(zs_want)
            for zg, zw in zip(zs_got, zs_want, strict=True):
                assert (zg.t, zg.range, zg.bearing) == (zw.t, zw.range, zw.bearing)
                assert_array_equal(zg.covariance, zw.covariance)
        # the truth stream: ids aligned with the observations, labels with the points
        tg, tw = ds.frame_truth(got.index), tiny_dataset.frame_truth(want.index)
        assert tg.index == tw.index == got.index
        assert tg.observation_ids == tw.observation_ids
        assert tg.ideal_observation_ids == tw.ideal_observation_ids
        assert len(tg.observation_ids) == len(got.observations)
        assert len(tg.ideal_observation_ids) == len(got.ideal_observations)
        assert_array_equal(tg.point_labels, tw.point_labels)
        assert tg.point_labels.dtype == np.uint32
        assert_allclose(tg.T_world_base, tw.T_world_base, atol=1e-12)
    assert None in tiny_dataset.frame_truth(1).observation_ids  # clutter survives as None
    assert ds.odometry[0].t == 0.0 and ds.odometry[0].dt == 0.0  # the IMU's reference sample
    assert rd.open(tmp_path / "ds", scans=False).frame_truth(2).point_labels is None
    assert ds[-1].index == len(ds) - 1
    with pytest.raises(IndexError):
        ds[len(ds)]


def test_manifest_lists_every_file_with_its_checksum(
    tmp_path: Path, tiny_dataset: InMemoryDataset, tiny_scenario: Scenario
) -> None:
    out = tmp_path / "ds"
    write_dataset(tiny_dataset, out, tiny_scenario, seed=5)
    m = json.loads((out / "manifest.json").read_text())
    assert m["complete"] and m["format"] == "roverslam-dataset" and m["seed"] == 5
    assert m["config_hash"] == tiny_scenario.digest() and m["n_frames"] == 4
    assert "numpy" in m["versions"] and "roverslam" in m["versions"]
    expected = set(TEXT_FILES) | {f for i in range(4) for f in frame_files(i)}
    assert set(m["files"]) == expected
    for name, entry in m["files"].items():
        data = (out / name).read_bytes()
        assert entry == {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    assert not (out / ".partial").exists()


def test_files_are_readable_without_roverslam(
    tmp_path: Path, tiny_dataset: InMemoryDataset, tiny_scenario: Scenario
) -> None:
    out = tmp_path / "ds"
    write_dataset(tiny_dataset, out, tiny_scenario)
    scan = tiny_dataset[1].scan
    pts = np.fromfile(out / "velodyne/000001.bin", "<f4").reshape(-1, 4)
    assert_array_equal(pts[:, :3], scan.points)
    assert_array_equal(pts[:, 3], scan.intensity)
    lab = np.fromfile(out / "labels/000001.label", "<u4")
    # instance id = rock id (0 on the ground), the truth's labels
    assert_array_equal(lab >> 16, tiny_dataset.frame_truth(1).point_labels)
    assert set(np.unique(lab & 0xFFFF)) <= {72, 99}
    # poses.txt: LIDAR poses relative to the first scan, KITTI 3x4
    T_wl = tiny_dataset.groundtruth.poses @ tiny_dataset.T_base_lidar
    P = np.loadtxt(out / "poses.txt").reshape(-1, 3, 4)
    assert_allclose(P, (np.linalg.inv(T_wl[0]) @ T_wl)[:, :3, :4], atol=1e-12)
    assert_allclose(P[0], np.eye(4)[:3], atol=1e-15)
    tum = np.loadtxt(out / "groundtruth.tum")
    assert tum.shape == (4, 8)
    assert_allclose(tum[:, 1:4], tiny_dataset.groundtruth.positions_xyz, atol=1e-15)


def test_semantickitti_label_values() -> None:
    # SemanticKITTI semantic-kitti.yaml: 72 "terrain", 99 "other-object"; instance << 16
    got = np.frombuffer(labels_bytes(np.array([0, 5, 65535], np.uint32)), "<u4")
    assert got.tolist() == [72, (5 << 16) | 99, (65535 << 16) | 99]
    with pytest.raises(rd.DatasetError, match="exceeds"):
        labels_bytes(np.array([70000], np.uint32))


def test_interrupted_write_resumes_to_identical_bytes(
    tmp_path: Path, tiny_dataset: InMemoryDataset, tiny_scenario: Scenario
) -> None:
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    write_dataset(tiny_dataset, whole, tiny_scenario, card="card\n")
    assert write_dataset(tiny_dataset, cut, tiny_scenario, card="card\n", stop_after=2) is None
    with pytest.raises(rd.DatasetError, match="incomplete") as err:
        rd.open(cut)
    assert "manifest.json" in str(err.value)
    # a kill in the middle of frame 2: its scan landed, a temporary file and no marker
    (cut / "velodyne/000002.bin").write_bytes(b"half a scan")
    (cut / "labels/.000002.label.tmp").write_bytes(b"torn")
    write_dataset(tiny_dataset, cut, tiny_scenario, card="card\n")
    assert _files(cut).keys() - {"labels/.000002.label.tmp"} == _files(whole).keys()
    for name, data in _files(whole).items():
        assert _files(cut)[name] == data, name


def test_an_existing_dataset_is_never_overwritten_without_force(
    tmp_path: Path, tiny_dataset: InMemoryDataset, tiny_scenario: Scenario
) -> None:
    out = tmp_path / "ds"
    write_dataset(tiny_dataset, out, tiny_scenario)
    before = _files(out)
    with pytest.raises(rd.DatasetError, match="exists already"):
        write_dataset(make_tiny_dataset(seed=8), out, tiny_scenario)
    assert _files(out) == before
    (out / "mine.txt").write_text("user file")
    # --force replaces a dataset folder of ours only while it holds nothing else
    with pytest.raises(rd.DatasetError, match="did not write") as err:
        write_dataset(make_tiny_dataset(seed=8), out, tiny_scenario, force=True)
    assert "mine.txt" in str(err.value) and _files(out) == before | {"mine.txt": b"user file"}
    (out / "mine.txt").unlink()
    write_dataset(make_tiny_dataset(seed=8), out, tiny_scenario, force=True)
    assert _files(out)["velodyne/000000.bin"] != before["velodyne/000000.bin"]
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("x")
    with pytest.raises(rd.DatasetError, match=r"did not write \(notes.txt\)"):
        write_dataset(tiny_dataset, other, tiny_scenario)
    # an unfinished run of another seed is not resumed silently
    part = tmp_path / "part"
    write_dataset(tiny_dataset, part, tiny_scenario, seed=1, stop_after=1)
    with pytest.raises(rd.DatasetError, match="another scenario or seed"):
        write_dataset(tiny_dataset, part, tiny_scenario, seed=2)


def _truncate(p: Path) -> None:
    p.write_bytes(p.read_bytes()[:-5])


def _flip(p: Path) -> None:
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0x01
    p.write_bytes(bytes(data))


@pytest.mark.parametrize(
    ("name", "damage", "reason"),
    [
        ("velodyne/000002.bin", Path.unlink, "missing"),
        ("labels/000001.label", _truncate, "truncated"),
        ("rings/000003.bin", _flip, "SHA-256"),
        ("poses.txt", _flip, "SHA-256"),
        ("observations.csv", _truncate, "truncated"),
        ("observation_ids.csv", _truncate, "truncated"),
        ("observation_ids.csv", _flip, "SHA-256"),
        ("groundtruth.tum", Path.unlink, "missing"),
        ("manifest.json", Path.unlink, "missing"),
        ("manifest.json", _truncate, "not valid JSON"),
    ],
)
def test_each_damaged_file_is_named(
    tmp_path: Path, tiny_dataset: InMemoryDataset, tiny_scenario: Scenario, name, damage, reason
) -> None:
    out = tmp_path / "ds"
    write_dataset(tiny_dataset, out, tiny_scenario)
    damage(out / name)
    with pytest.raises(rd.DatasetError, match=reason) as err:
        rd.open(out)
    assert str(out / name) in str(err.value)


def _rewrite(root: Path, name: str, text: str) -> None:
    """Replace a file and its manifest entry, so that only its content is wrong (the checks
    behind the checksum are the ones under test)."""
    data = text.encode()
    (root / name).write_bytes(data)
    m = json.loads((root / "manifest.json").read_text())
    m["files"][name] = {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    (root / "manifest.json").write_text(json.dumps(m))


def test_observation_ids_csv_is_aligned_row_by_row_with_observations_csv(
    tmp_path: Path, tiny_dataset: InMemoryDataset, tiny_scenario: Scenario
) -> None:
    out = tmp_path / "ds"
    write_dataset(tiny_dataset, out, tiny_scenario)
    obs = (out / "observations.csv").read_text().splitlines()
    ids = (out / "observation_ids.csv").read_text().splitlines()
    assert ids[0] == "frame,source,landmark_id"
    assert "landmark_id" not in obs[0]  # the sensor stream carries no truth
    assert len(ids) == len(obs) > 1
    want = [
        (i, src, lid)
        for i in range(len(tiny_dataset))
        for src, zs in (
            ("extracted", tiny_dataset.frame_truth(i).observation_ids),
            ("ideal", tiny_dataset.frame_truth(i).ideal_observation_ids),
        )
        for lid in zs
    ]
    got = []
    for o, d in zip(obs[1:], ids[1:], strict=True):
        frame, source, lid = d.split(",")
        assert o.split(",")[:2] == [frame, source]
        got.append((int(frame), source, int(lid) if lid else None))
    assert got == want
    assert any(lid is None for _, _, lid in got)  # clutter: an empty id, not a dropped row


@pytest.mark.parametrize(
    ("edit", "reason"),
    [
        (lambda lines: lines[:-1] + [lines[-1][:2]], "line"),  # cut in the middle of a row
        (lambda lines: lines[:2] + ["1,ideal,three"] + lines[3:], "malformed"),
        (lambda lines: lines[:1] + ["0,lidar,1"] + lines[2:], "source"),
        (lambda lines: lines[:1] + lines[2:], "ids for"),  # one id fewer than observations
        (lambda lines: lines + ["3,ideal,2"], "ids for"),  # one id more
        (lambda lines: ["frame,source"] + lines[1:], "header"),
    ],
    ids=["torn-row", "not-an-id", "bad-source", "missing-id", "extra-id", "bad-header"],
)
def test_a_malformed_or_misaligned_observation_ids_csv_is_named(
    tmp_path: Path, tiny_dataset: InMemoryDataset, tiny_scenario: Scenario, edit, reason
) -> None:
    out = tmp_path / "ds"
    write_dataset(tiny_dataset, out, tiny_scenario)
    lines = (out / "observation_ids.csv").read_text().splitlines()
    _rewrite(out, "observation_ids.csv", "\n".join(edit(lines)) + "\n")
    with pytest.raises(rd.DatasetError, match=reason) as err:
        rd.open(out)
    assert str(out / "observation_ids.csv") in str(err.value)


def test_the_writer_refuses_ids_that_do_not_align_with_the_observations(
    tmp_path: Path, tiny_dataset: InMemoryDataset, tiny_scenario: Scenario
) -> None:
    from dataclasses import replace

    truths = list(tiny_dataset.truths)
    truths[2] = replace(truths[2], ideal_observation_ids=(1,))  # two ideal observations
    bad = replace(tiny_dataset, truths=tuple(truths))
    with pytest.raises(rd.DatasetError, match="frame 2") as err:
        write_dataset(bad, tmp_path / "ds", tiny_scenario)
    assert str(tmp_path / "ds") in str(err.value)
    no_labels = list(tiny_dataset.truths)
    no_labels[0] = replace(no_labels[0], point_labels=None)
    with pytest.raises(rd.DatasetError, match="frame 0"):
        write_dataset(replace(tiny_dataset, truths=tuple(no_labels)), tmp_path / "b", tiny_scenario)


def test_imu_roll_and_pitch_round_trip_and_nan_means_not_measured(tmp_path: Path) -> None:
    steps = (
        rd.OdometryStep(t=0.0, dt=0.0, distance=0.0, yaw=0.1, roll=0.01, pitch=-0.02),
        rd.OdometryStep(t=1.0, dt=1.0, distance=0.5, yaw=0.2),  # no attitude: NaN
    )
    (tmp_path / "odometry.csv").write_text(tables.odometry_csv(steps))
    (tmp_path / "imu.csv").write_text(tables.imu_csv(steps))
    assert (tmp_path / "imu.csv").read_text().splitlines()[0] == "t_s,yaw_rad,roll_rad,pitch_rad"
    back = tables.read_odometry(tmp_path / "odometry.csv", tmp_path / "imu.csv")
    assert back[0] == steps[0]
    assert (back[1].t, back[1].dt, back[1].distance, back[1].yaw) == (1.0, 1.0, 0.5, 0.2)
    assert np.isnan(back[1].roll) and np.isnan(back[1].pitch)
    (tmp_path / "imu.csv").write_text("t_s,yaw_rad,roll_rad,pitch_rad\n0.0,0.1,x,0.0\n")
    (tmp_path / "odometry.csv").write_text("t_s,dt_s,distance_m\n0.0,0.0,0.0\n")
    with pytest.raises(rd.DatasetError, match="imu.csv: line 2"):
        tables.read_odometry(tmp_path / "odometry.csv", tmp_path / "imu.csv")


def test_size_only_check_defers_hashing_to_the_scan(
    tmp_path: Path, tiny_dataset: InMemoryDataset, tiny_scenario: Scenario
) -> None:
    out = tmp_path / "ds"
    write_dataset(tiny_dataset, out, tiny_scenario)
    _flip(out / "velodyne/000003.bin")
    ds = rd.open(out, verify="sizes")
    assert ds[0].scan is not None
    with pytest.raises(rd.DatasetError, match="SHA-256") as err:
        ds[3]
    assert "000003.bin" in str(err.value)
    assert rd.open(out, verify="sizes", scans=False)[3].scan is None


def test_unwritable_folder_is_reported(
    tmp_path: Path, tiny_dataset: InMemoryDataset, tiny_scenario: Scenario
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(rd.DatasetError, match="cannot create") as err:
        write_dataset(tiny_dataset, blocker / "ds", tiny_scenario)
    assert str(blocker / "ds") in str(err.value)


@pytest.mark.parametrize(
    "rpy", [(0.0, 0.0, 0.0), (0.3, -0.2, 3.1), (np.pi, 0.0, 0.0), (0.0, np.pi / 2 - 1e-9, 1.0)]
)
def test_quaternions_round_trip(rpy) -> None:
    R = rpy_to_matrix(*rpy)
    q = tables.quat_xyzw_from_matrix(R)
    assert abs(np.linalg.norm(q) - 1.0) < 1e-15 and q[3] >= 0.0
    assert_allclose(tables.matrix_from_quat_xyzw(q), R, atol=1e-12)


def test_partition_gives_each_frame_the_samples_since_the_last() -> None:
    steps = tuple(rd.OdometryStep(t=float(t), dt=1.0, distance=0.1, yaw=0.0) for t in range(1, 8))
    parts = tables.partition_odometry(steps, np.array([2.0, 2.5, 6.0]))
    assert [[s.t for s in p] for p in parts] == [[1.0, 2.0], [], [3.0, 4.0, 5.0, 6.0]]


def test_bad_table_lines_name_file_and_line(tmp_path: Path) -> None:
    p = tmp_path / "poses.txt"
    p.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n1 2 3\n")
    with pytest.raises(rd.DatasetError, match=r"poses.txt: line 2: expected 12"):
        tables.read_kitti_poses(p)
