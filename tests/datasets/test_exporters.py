"""Exporters: the ROS 2 bag read back with rosbags (both storages), the PLY folder reloaded."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import roverslam.datasets as rd
from numpy.testing import assert_allclose, assert_array_equal
from roverslam.datasets.dataset import InMemoryDataset
from roverslam.datasets.exporters import CLOUD_DTYPE, dead_reckoning, export
from roverslam.datasets.ply import read_points_ply
from roverslam.datasets.records import OdometryStep
from roverslam.datasets.tables import matrix_from_quat_xyzw


def _read_bag(path: Path) -> dict[str, list]:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list] = {}
    with Reader(path) as reader:
        for conn, t_ns, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t_ns, ts.deserialize_cdr(raw, conn.msgtype)))
    return out


def _pose(p) -> np.ndarray:
    M = np.eye(4)
    o = p.orientation
    M[:3, :3] = matrix_from_quat_xyzw(np.array([o.x, o.y, o.z, o.w]))
    M[:3, 3] = (p.position.x, p.position.y, p.position.z)
    return M


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_the_bag_reads_back_with_rosbags(
    tmp_path: Path, tiny_dataset: InMemoryDataset, storage: str
) -> None:
    out = tmp_path / "bag"
    summary = export(tiny_dataset, out, "rosbag2", storage=storage)
    suffix = ".mcap" if storage == "mcap" else ".db3"
    assert (out / "metadata.yaml").is_file() and any(out.glob(f"*{suffix}"))
    bag = _read_bag(out)
    n, m = len(tiny_dataset), len(tiny_dataset.odometry)
    assert (
        {k: len(v) for k, v in bag.items()}
        == summary["messages"]
        == {"/lidar/points": n, "/odom": m, "/imu": m, "/groundtruth": n, "/tf": n, "/tf_static": 1}
    )
    for i, ((t_ns, msg), frame) in enumerate(zip(bag["/lidar/points"], tiny_dataset, strict=True)):
        assert t_ns == round(frame.t * 1e9) and msg.header.frame_id == "lidar"
        assert msg.point_step == CLOUD_DTYPE.itemsize and msg.width == len(frame.scan)
        rec = np.frombuffer(msg.data.tobytes(), dtype=CLOUD_DTYPE)
        assert_array_equal(np.stack([rec["x"], rec["y"], rec["z"]], 1), frame.scan.points)
        for ours, theirs in (
            ("intensity", "intensity"),
            ("time_offset", "time"),
            ("ring", "ring"),
        ):
            assert_array_equal(rec[theirs], getattr(frame.scan, ours))
        # the label field comes from the truth stream, not the scan
        assert_array_equal(rec["label"], tiny_dataset.frame_truth(i).point_labels)
        assert [f.name for f in msg.fields] == list(CLOUD_DTYPE.names)
    for (_, msg), T in zip(bag["/groundtruth"], tiny_dataset.groundtruth.poses, strict=True):
        assert_allclose(_pose(msg.pose.pose), T, atol=1e-12)
    tf = bag["/tf_static"][0][1].transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ("base_link", "lidar")
    assert_allclose(
        [tf.transform.translation.x, tf.transform.translation.z],
        tiny_dataset.T_base_lidar[[0, 2], 3],
    )
    for (_, imu), (_, odom), step in zip(
        bag["/imu"], bag["/odom"], tiny_dataset.odometry, strict=True
    ):
        q = imu.orientation
        assert math.isclose(
            2 * math.atan2(q.z, q.w), math.remainder(step.yaw, 2 * math.pi), abs_tol=1e-12
        )
        cov = odom.pose.covariance.reshape(6, 6)
        assert cov[0, 0] > 0 and cov[5, 5] > 0 and imu.linear_acceleration_covariance[0] == -1
    ts = [t for t, _ in bag["/odom"]]
    assert ts == sorted(ts)


def test_dead_reckoning_follows_eq_6_and_grows_its_covariance() -> None:
    steps = tuple(
        OdometryStep(t=float(k), dt=1.0, distance=1.0, yaw=math.pi / 2) for k in range(1, 5)
    )
    poses, covs = dead_reckoning(steps, (2.0, 3.0), sigma_d_m=0.1, sigma_yaw_rad=0.01)
    assert_allclose(poses[-1], [2.0, 7.0, math.pi / 2], atol=1e-12)  # 4 m due north
    # heading north: along-track (y) variance is k sigma_d^2 exactly
    assert_allclose(covs[:, 1, 1], 0.01 * np.arange(1, 5), rtol=1e-12)
    assert np.all(np.diff(covs[:, 0, 0]) > 0)  # cross-track grows with the heading noise
    _, cov_abs = dead_reckoning(steps, (0, 0), 0.1, 0.01, yaw_mode="absolute")
    assert_allclose(cov_abs[:, 2, 2], 1e-4)


def test_ply_folder_reloads_through_the_scan_loader(
    tmp_path: Path, tiny_dataset: InMemoryDataset
) -> None:
    out = tmp_path / "ply"
    assert export(tiny_dataset, out, "ply")["scans"] == len(tiny_dataset)
    ds = rd.open(out)
    assert len(ds) == len(tiny_dataset)
    assert_array_equal(ds.times, tiny_dataset.times)
    for got, want in zip(ds, tiny_dataset, strict=True):
        for field in ("points", "intensity", "ring", "time_offset"):
            assert_array_equal(getattr(got.scan, field), getattr(want.scan, field))
        # the truth's labels are in the file, for other tools; the scan loader does not read them
        ply = read_points_ply(out / f"{want.index:06d}.ply")
        assert_array_equal(ply["label"], tiny_dataset.frame_truth(want.index).point_labels)


def test_exports_of_data_without_truth_write_ground_labels(
    tmp_path: Path, tiny_dataset: InMemoryDataset
) -> None:
    from dataclasses import replace

    blind = replace(tiny_dataset, truths=())
    export(blind, tmp_path / "ply", "ply")
    ply = read_points_ply(tmp_path / "ply" / "000000.ply")
    assert len(ply["label"]) == len(tiny_dataset[0].scan)
    assert not ply["label"].any()


def test_exports_are_not_overwritten_without_force(
    tmp_path: Path, tiny_dataset: InMemoryDataset
) -> None:
    out = tmp_path / "bag"
    export(tiny_dataset, out)
    with pytest.raises(rd.DatasetError, match="exists already"):
        export(tiny_dataset, out)
    export(tiny_dataset, out, force=True)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("x")
    with pytest.raises(rd.DatasetError, match="not an export of ours"):
        export(tiny_dataset, mine, "ply", force=True)
    assert (mine / "thesis.tex").exists()
    with pytest.raises(rd.DatasetError, match="unknown export format"):
        export(tiny_dataset, tmp_path / "x", "las")
