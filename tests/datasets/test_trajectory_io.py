"""Trajectory readers: TUM, KITTI and ROS 2 bag topics round trip; every bad input names the
file and the line (or message)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from roverslam.datasets import trajectory_io as tio
from roverslam.datasets.errors import DatasetError
from roverslam.datasets.geometry import se3_from_planar
from roverslam.datasets.tables import kitti_poses_text, quat_xyzw_from_matrix, tum_text

ATOL_M = 1e-12  # [m] a repr-written file reads back to the same doubles


def poses_3d(n: int) -> np.ndarray:
    """n poses with roll, pitch and yaw (a rotation the readers must keep whole)."""
    k = np.arange(n, dtype=np.float64)
    T = se3_from_planar(0.5 * k, -0.2 * k, 0.1 * k - 3.0, 0.01 * k)
    tilt = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(0.05), -np.sin(0.05)], [0.0, np.sin(0.05), 0.0]])
    tilt[2, 2] = np.cos(0.05)
    T[:, :3, :3] = T[:, :3, :3] @ tilt
    return T


def _stamp(T, t: float):
    ns = int(round(t * 1e9))
    return T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _pose_msg(T, M: np.ndarray, q: np.ndarray | None = None):
    q = quat_xyzw_from_matrix(M[:3, :3]) if q is None else q
    p = M[:3, 3]
    return T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
    )


def write_bag(
    path: Path,
    topic: str,
    msgtype: str,
    times: np.ndarray,
    poses: np.ndarray,
    covs: np.ndarray | None = None,
    quats: np.ndarray | None = None,
    extra_topic: tuple[str, str] | None = None,
) -> Path:
    """A rosbag2 folder (rosbags' Writer, as datasets/exporters.py writes) with one pose topic
    of ``msgtype``; ``covs`` (N, 6, 6) for the covariance types; ``quats`` override the
    orientations; ``extra_topic`` (topic, text) adds a std_msgs/msg/String message. A Path
    topic gets two messages: the poses shifted by 100 m, then the poses (the last counts)."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types

    def header(t: float):
        return T["std_msgs/msg/Header"](stamp=_stamp(T, t), frame_id="world")

    def pose(k: int, shift: float = 0.0):
        M = poses[k].copy()
        M[0, 3] += shift
        return _pose_msg(T, M, None if quats is None else quats[k])

    def cov(k: int) -> np.ndarray:
        return (np.zeros((6, 6)) if covs is None else covs[k]).ravel().astype(np.float64)

    msgs = []
    if msgtype == "nav_msgs/msg/Path":
        for shift in (100.0, 0.0):
            stamped = [
                T["geometry_msgs/msg/PoseStamped"](header=header(t), pose=pose(k, shift))
                for k, t in enumerate(times)
            ]
            msgs.append(T[msgtype](header=header(float(times[-1])), poses=stamped))
    for k, t in enumerate(times if msgtype != "nav_msgs/msg/Path" else []):
        if msgtype == "geometry_msgs/msg/PoseStamped":
            msgs.append(T[msgtype](header=header(t), pose=pose(k)))
        elif msgtype == "geometry_msgs/msg/PoseWithCovarianceStamped":
            pc = T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(k), covariance=cov(k))
            msgs.append(T[msgtype](header=header(t), pose=pc))
        else:
            pc = T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(k), covariance=cov(k))
            v = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
            tw = T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=v, angular=v), covariance=np.zeros(36)
            )
            msgs.append(T[msgtype](header=header(t), child_frame_id="base_link", pose=pc, twist=tw))
    with Writer(path, version=9) as w:
        conn = w.add_connection(topic, msgtype, typestore=ts)
        for i, m in enumerate(msgs):
            w.write(conn, i + 1, ts.serialize_cdr(m, msgtype))
        if extra_topic is not None:
            c2 = w.add_connection(extra_topic[0], "std_msgs/msg/String", typestore=ts)
            s = T["std_msgs/msg/String"](data=extra_topic[1])
            w.write(c2, len(msgs) + 1, ts.serialize_cdr(s, "std_msgs/msg/String"))
    return path


def test_tum_round_trip_keeps_times_and_poses(tmp_path: Path) -> None:
    T, t = poses_3d(6), 60.0 * np.arange(6)
    p = tmp_path / "a.txt"
    p.write_text(tum_text(t, T))
    tr = tio.read_trajectory(p)
    assert tr.format == "tum" and tr.times_source == "stamps" and tr.covariances is None
    assert_allclose(tr.times, t, rtol=0, atol=0)
    assert_allclose(tr.poses, T, atol=ATOL_M)
    assert tr.where[0] == "line 2"  # line 1 is the header comment


def test_kitti_takes_times_txt_beside_it_else_the_frame_times(tmp_path: Path) -> None:
    T = poses_3d(5)
    p = tmp_path / "poses.txt"
    p.write_text(kitti_poses_text(T))
    frames = 10.0 * np.arange(5)
    tr = tio.read_trajectory(p, frame_times=frames)
    assert tr.format == "kitti" and tr.times_source == "frame times"
    assert_allclose(tr.times, frames, atol=0)
    assert_allclose(tr.poses, T, atol=ATOL_M)
    (tmp_path / "times.txt").write_text("".join(f"{float(v)!r}\n" for v in frames + 0.5))
    tr = tio.read_trajectory(p, frame_times=frames)
    assert tr.times_source == "times.txt"
    assert_allclose(tr.times, frames + 0.5, atol=0)


@pytest.mark.parametrize(
    "msgtype",
    [
        "nav_msgs/msg/Odometry",
        "geometry_msgs/msg/PoseStamped",
        "geometry_msgs/msg/PoseWithCovarianceStamped",
        "nav_msgs/msg/Path",
    ],
)
def test_bag_round_trip_of_every_supported_type(tmp_path: Path, msgtype: str) -> None:
    T, t = poses_3d(4), 60.0 * np.arange(4) + 0.25
    covs = np.einsum("k,ij->kij", 1.0 + np.arange(4), np.eye(6) * 0.01)
    bag = write_bag(tmp_path / "bag", "/est", msgtype, t, T, covs=covs)
    tr = tio.read_trajectory(bag, topic="/est")
    assert tr.format == "bag" and tr.topic == "/est"
    assert_allclose(tr.times, t, atol=1e-9)
    assert_allclose(tr.poses, T, atol=ATOL_M)  # the Path's last message, not the shifted one
    if "Covariance" in msgtype or "Odometry" in msgtype:
        assert_allclose(tr.covariances, covs, atol=0)
    else:
        assert tr.covariances is None


def test_map_csv_with_and_without_covariances(tmp_path: Path) -> None:
    p = tmp_path / "map.csv"
    p.write_text("x,y,z\n1.0,2.0,0.1\n3.0,-4.0,0.2\n")
    m = tio.read_landmark_map(p)
    assert_allclose(m.xy, [[1.0, 2.0], [3.0, -4.0]]) and m.covariances is None
    p.write_text("x,y,cxx,cxy,cyy\n1.0,2.0,0.04,0.01,0.09\n")
    m = tio.read_landmark_map(p)
    assert_allclose(m.covariances, [[[0.04, 0.01], [0.01, 0.09]]])


GOOD_TUM = "# t x y z qx qy qz qw\n0.0 0 0 0 0 0 0 1\n60.0 1 0 0 0 0 0 1\n120.0 2 0 0 0 0 0 1\n"


@pytest.mark.parametrize(
    ("text", "where", "what"),
    [
        (GOOD_TUM.replace("60.0 1 0", "60.0 nan 0"), "line 3", "not finite"),
        (GOOD_TUM.replace("60.0 1 0", "60.0 inf 0"), "line 3", "not finite"),
        (GOOD_TUM.replace("60.0 1 0 0 0 0 0 1", "60.0 1 0 0 0 0 1"), "line 3", "expected 8"),
        (GOOD_TUM.replace("120.0 2 0 0 0 0 0 1", "120.0 2 0 0 0 0 0 0.9"), "line 4", "norm"),
        (GOOD_TUM.replace("120.0", "60.0"), "line 4", "repeats"),
        (GOOD_TUM.replace("120.0", "30.0"), "line 4", "is before"),
        (GOOD_TUM.replace("60.0 1 0", "60.0 x 0"), "line 3", "not numbers"),
    ],
)
def test_bad_tum_lines_are_named(tmp_path: Path, text: str, where: str, what: str) -> None:
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(DatasetError, match=f"{p}: {where}: .*{what}"):
        tio.read_tum_trajectory(p)


def test_the_quaternion_tolerance_is_the_stated_one(tmp_path: Path) -> None:
    p = tmp_path / "q.txt"
    p.write_text(GOOD_TUM.replace("0 0 0 1\n120", f"0 0 0 {1 + 0.5 * tio.QUAT_NORM_TOL!r}\n120"))
    assert len(tio.read_tum_trajectory(p).times) == 3  # inside: normalised
    p.write_text(GOOD_TUM.replace("0 0 0 1\n120", f"0 0 0 {1 + 2 * tio.QUAT_NORM_TOL!r}\n120"))
    with pytest.raises(DatasetError, match="line 3: quaternion norm"):
        tio.read_tum_trajectory(p)


def test_bad_kitti_rotation_and_counts_are_named(tmp_path: Path) -> None:
    p = tmp_path / "k.txt"
    rows = kitti_poses_text(poses_3d(3)).splitlines()
    sheared = rows[1].split()
    sheared[1] = repr(float(sheared[1]) + 0.1)
    p.write_text("\n".join([rows[0], " ".join(sheared), rows[2]]) + "\n")
    with pytest.raises(DatasetError, match=f"{p}: line 2: rotation not orthonormal"):
        tio.read_kitti_trajectory(p, np.arange(3.0))
    p.write_text("\n".join(rows) + "\n")
    with pytest.raises(DatasetError, match="3 poses for 4 dataset frames.*times.txt"):
        tio.read_kitti_trajectory(p, np.arange(4.0))
    (tmp_path / "times.txt").write_text("0.0\n1.0\n")
    with pytest.raises(DatasetError, match="times.txt: 2 times for the 3 poses"):
        tio.read_kitti_trajectory(p, np.arange(3.0))


def test_bad_maps_are_named(tmp_path: Path) -> None:
    p = tmp_path / "m.csv"
    p.write_text("x,y,q\n1,2,3\n")
    with pytest.raises(DatasetError, match=f"{p}: line 1: header x,y,q"):
        tio.read_landmark_map(p)
    p.write_text("x,y\n1,2\n3,nan\n")
    with pytest.raises(DatasetError, match=f"{p}: line 3: not finite"):
        tio.read_landmark_map(p)
    p.write_text("x,y,cxx,cxy,cyy\n1,2,0.01,0.5,0.01\n")
    with pytest.raises(DatasetError, match="line 2: covariance .* not positive"):
        tio.read_landmark_map(p)


def test_a_file_over_the_cap_is_refused_before_parsing(tmp_path, monkeypatch) -> None:
    p = tmp_path / "big.txt"
    p.write_text(GOOD_TUM)
    monkeypatch.setattr(tio, "MAX_TEXT_BYTES", 2**20 // 2**10)  # 1 KiB, as a smaller cap
    p.write_text(GOOD_TUM * 20)
    with pytest.raises(DatasetError, match=f"{p}: .* bytes, over the"):
        tio.read_tum_trajectory(p)


def test_bad_bags_name_the_topic_and_message(tmp_path: Path) -> None:
    T, t = poses_3d(3), np.array([0.0, 60.0, 120.0])
    bag = write_bag(
        tmp_path / "b1", "/odom", "nav_msgs/msg/Odometry", t, T, extra_topic=("/s", "x")
    )
    with pytest.raises(DatasetError, match=r"b1: no topic '/nope' \(topics: /odom, /s\)"):
        tio.read_trajectory(bag, topic="/nope")
    with pytest.raises(DatasetError, match="topic /s: type std_msgs/msg/String is not supported"):
        tio.read_trajectory(bag, topic="/s")
    q = quat_xyzw_from_matrix(T[:, :3, :3])
    q[1] *= 1.5
    bag = write_bag(tmp_path / "b2", "/p", "geometry_msgs/msg/PoseStamped", t, T, quats=q)
    with pytest.raises(DatasetError, match="b2: topic /p: message 2: quaternion norm"):
        tio.read_trajectory(bag, topic="/p")
    bag = write_bag(tmp_path / "b3", "/p", "geometry_msgs/msg/PoseStamped", t[[0, 2, 1]], T)
    with pytest.raises(DatasetError, match="b3: topic /p: message 3: time .* is before"):
        tio.read_trajectory(bag, topic="/p")
    covs = np.stack([np.eye(6), np.zeros((6, 6)), np.eye(6)])
    bag = write_bag(tmp_path / "b4", "/o", "nav_msgs/msg/Odometry", t, T, covs=covs)
    with pytest.raises(DatasetError, match="b4: topic /o: message 2: no pose covariance"):
        tio.read_trajectory(bag, topic="/o")
    with pytest.raises(DatasetError, match="not a ROS 2 bag folder"):
        tio.read_trajectory(tmp_path, topic="/o")
