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


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_the_bag_reads_back_with_rosbags(
    tmp_path: Path, tiny_dataset: InMemoryDataset, storage: str
) -> None:
    out = tmp_path / "bag"
    odom = _odometry(len(tiny_dataset.odometry))
    summary = export(tiny_dataset, out, "rosbag2", storage=storage, odometry=odom)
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
    for k, ((_, imu), (_, msg), step) in enumerate(
        zip(bag["/imu"], bag["/odom"], tiny_dataset.odometry, strict=True)
    ):
        q = imu.orientation
        assert math.isclose(
            2 * math.atan2(q.z, q.w), math.remainder(step.yaw, 2 * math.pi), abs_tol=1e-12
        )
        # /odom is the dead reckoning handed in, pose and (x, y, yaw) covariance
        M = _pose(msg.pose.pose)
        assert_allclose(M[:2, 3], odom.poses[k, :2], atol=1e-12)
        assert math.isclose(
            math.atan2(M[1, 0], M[0, 0]),
            math.remainder(odom.poses[k, 2], 2 * math.pi),
            abs_tol=1e-12,
        )
        cov = msg.pose.covariance.reshape(6, 6)
        assert_allclose(cov[np.ix_([0, 1, 5], [0, 1, 5])], odom.covariances[k])
        assert imu.orientation_covariance[8] == odom.covariances[k, 2, 2]
        assert imu.linear_acceleration_covariance[0] == -1
    ts = [t for t, _ in bag["/odom"]]
    assert ts == sorted(ts)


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
    with pytest.raises(rd.DatasetError, match="not an export of ours"):
        export(tiny_dataset, mine, "ply", force=True)
    assert (mine / "thesis.tex").exists()
    with pytest.raises(rd.DatasetError, match="unknown export format"):
        export(tiny_dataset, tmp_path / "x", "las")
