"""Exporters: the ROS 2 bag read back with rosbags (both storages), the PLY folder reloaded."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import roverslam.datasets as rd
from numpy.testing import assert_allclose, assert_array_equal
from roverslam.datasets.dataset import InMemoryDataset
from roverslam.datasets.exporters import CLOUD_DTYPE, BagOdometry, export
from roverslam.datasets.ply import read_points_ply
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


def _odometry(n: int) -> BagOdometry:
    """A made-up dead reckoning of ``n`` samples (what the composition root hands in)."""
    k = np.arange(n, dtype=np.float64)
    poses = np.stack([0.5 * k, -0.25 * k, 0.3 * k - 1.0], axis=1)
    covs = np.einsum("k,ij->kij", 1.0 + k, np.diag([0.04, 0.09, 1e-4]))
    return BagOdometry(poses=poses, covariances=covs)


def _pose(p) -> np.ndarray:
    M = np.eye(4)
    o = p.orientation
    M[:3, :3] = matrix_from_quat_xyzw(np.array([o.x, o.y, o.z, o.w]))
    M[:3, 3] = (p.position.x, p.position.y, p.position.z)
    return M


def _yaw(M: np.ndarray) -> float:
    return math.atan2(M[1, 0], M[0, 0])


def _tf(tf) -> np.ndarray:
    M = np.eye(4)
    r, p = tf.transform.rotation, tf.transform.translation
    M[:3, :3] = matrix_from_quat_xyzw(np.array([r.x, r.y, r.z, r.w]))
    M[:3, 3] = (p.x, p.y, p.z)
    return M


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_the_bag_reads_back_with_rosbags(
    tmp_path: Path, tiny_dataset: InMemoryDataset, storage: str
) -> None:
    out = tmp_path / "bag"
    odom = _odometry(len(tiny_dataset.odometry))
    summary = export(tiny_dataset, out, "rosbag2", storage=storage, odometry=odom)
    suffix = ".mcap" if storage == "mcap" else ".db3"
    # the data file keeps the folder's name, not a hidden temporary one
    assert sorted(p.name for p in out.iterdir()) == sorted(["metadata.yaml", f"bag{suffix}"])
    bag = _read_bag(out)
    n, m = len(tiny_dataset), len(tiny_dataset.odometry)
    assert (
        {k: len(v) for k, v in bag.items()}
        == summary["messages"]
        == {"/lidar/points": n, "/odom": m, "/imu": m, "/groundtruth": n, "/tf": m, "/tf_static": 1}
    )
    for (t_ns, msg), frame in zip(bag["/lidar/points"], tiny_dataset, strict=True):
        assert t_ns == round(frame.t * 1e9) and msg.header.frame_id == "lidar"
        assert msg.point_step == CLOUD_DTYPE.itemsize and msg.width == len(frame.scan)
        # the sensor's fields only: no per-point truth on the scan topic
        assert [f.name for f in msg.fields] == ["x", "y", "z", "intensity", "time", "ring"]
        rec = np.frombuffer(msg.data.tobytes(), dtype=CLOUD_DTYPE)
        assert_array_equal(np.stack([rec["x"], rec["y"], rec["z"]], 1), frame.scan.points)
        for ours, theirs in (
            ("intensity", "intensity"),
            ("time_offset", "time"),
            ("ring", "ring"),
        ):
            assert_array_equal(rec[theirs], getattr(frame.scan, ours))
    for (_, msg), T in zip(bag["/groundtruth"], tiny_dataset.groundtruth.poses, strict=True):
        assert (msg.header.frame_id, msg.child_frame_id) == ("world", "base_link")
        assert_allclose(_pose(msg.pose.pose), T, atol=1e-12)
    tf = bag["/tf_static"][0][1].transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ("base_link", "lidar")
    assert_allclose(_tf(tf), tiny_dataset.T_base_lidar, atol=1e-12)
    for k, ((_, imu), (t_odom, msg), (t_tf, tfm), step) in enumerate(
        zip(bag["/imu"], bag["/odom"], bag["/tf"], tiny_dataset.odometry, strict=True)
    ):
        q = imu.orientation
        assert math.isclose(
            2 * math.atan2(q.z, q.w), math.remainder(step.yaw, 2 * math.pi), abs_tol=1e-12
        )
        # /odom is the dead reckoning handed in, pose and (x, y, yaw) covariance (REP 105)
        assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_link")
        M = _pose(msg.pose.pose)
        assert_allclose(M[:2, 3], odom.poses[k, :2], atol=1e-12)
        assert math.isclose(_yaw(M), math.remainder(odom.poses[k, 2], 2 * math.pi), abs_tol=1e-12)
        cov = msg.pose.covariance.reshape(6, 6)
        assert_allclose(cov[np.ix_([0, 1, 5], [0, 1, 5])], odom.covariances[k])
        assert imu.orientation_covariance[8] == odom.covariances[k, 2, 2]
        assert imu.linear_acceleration_covariance[0] == -1
        # /tf: odom -> base_link, the same dead reckoning at the same stamp, never the truth
        (tr,) = tfm.transforms
        assert (tr.header.frame_id, tr.child_frame_id) == ("odom", "base_link")
        assert t_tf == t_odom == round(step.t * 1e9)
        assert_allclose(_tf(tr), M, atol=1e-12)
    frames = {tr.header.frame_id for _, m in bag["/tf"] for tr in m.transforms}
    assert frames == {"odom"}  # no world frame on /tf
    ts = [t for t, _ in bag["/odom"]]
    assert ts == sorted(ts)


def test_the_bag_reads_back_with_any_reader(tmp_path: Path, tiny_dataset: InMemoryDataset) -> None:
    from rosbags.highlevel import AnyReader

    out = tmp_path / "run"
    export(tiny_dataset, out, "rosbag2", odometry=_odometry(len(tiny_dataset.odometry)))
    with AnyReader([out]) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        n = sum(1 for _ in reader.messages())
    assert topics["/lidar/points"] == "sensor_msgs/msg/PointCloud2"
    assert topics["/groundtruth"] == "nav_msgs/msg/Odometry"
    assert "/groundtruth/labels" not in topics  # labels only when asked for
    assert n == 4 + 9 + 9 + 4 + 9 + 1  # points, odom, imu, groundtruth, tf, tf_static
    meta = (out / "metadata.yaml").read_text()
    assert "run.mcap" in meta and "roverslam" in meta  # its data file; custom_data: roverslam


def test_point_labels_go_on_their_own_topic_only_when_asked(
    tmp_path: Path, tiny_dataset: InMemoryDataset
) -> None:
    summary = export(tiny_dataset, tmp_path / "bag", "rosbag2", labels=True)
    assert summary["messages"]["/groundtruth/labels"] == len(tiny_dataset)
    bag = _read_bag(tmp_path / "bag")
    for i, ((t_lab, lab), (t_pts, pts)) in enumerate(
        zip(bag["/groundtruth/labels"], bag["/lidar/points"], strict=True)
    ):
        assert t_lab == t_pts and lab.header.frame_id == pts.header.frame_id == "lidar"
        assert [f.name for f in lab.fields] == ["label"] and lab.fields[0].datatype == 6  # UINT32
        assert lab.width == pts.width and lab.point_step == 4
        got = np.frombuffer(lab.data.tobytes(), dtype="<u4")
        assert_array_equal(got, tiny_dataset.frame_truth(i).point_labels)


def test_without_odometry_the_bag_has_no_odom_and_an_unknown_imu_covariance(
    tmp_path: Path, tiny_dataset: InMemoryDataset
) -> None:
    bag = _read_bag(Path(export(tiny_dataset, tmp_path / "bag", "rosbag2")["path"]))
    assert "/odom" not in bag and len(bag["/imu"]) == len(tiny_dataset.odometry)
    assert all(not np.any(m.orientation_covariance) for _, m in bag["/imu"])  # all zeros: unknown


def test_odometry_of_the_wrong_length_is_refused(
    tmp_path: Path, tiny_dataset: InMemoryDataset
) -> None:
    with pytest.raises(rd.DatasetError, match="odometry samples"):
        export(tiny_dataset, tmp_path / "bag", "rosbag2", odometry=_odometry(2))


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
    with pytest.raises(rd.DatasetError, match=r"did not write \(thesis.tex\)"):
        export(tiny_dataset, mine, "ply", force=True)
    assert (mine / "thesis.tex").exists()
    with pytest.raises(rd.DatasetError, match="unknown export format"):
        export(tiny_dataset, tmp_path / "x", "las")
