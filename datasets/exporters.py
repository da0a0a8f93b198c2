"""Exporters of a Dataset: a ROS 2 bag (``rosbags``) and a folder of PLY scans.

The bag (rosbag2 format version 9, ROS 2 Jazzy message definitions, MCAP storage by default,
sqlite3 on request) holds, stamped with mission time:

    /lidar/points      sensor_msgs/PointCloud2, one per frame, frame ``lidar``: x, y, z,
                       intensity, time (float32 [s] after the stamp), ring (uint16), label (uint32)
    /odom              nav_msgs/Odometry, the dead reckoning handed in (``BagOdometry``; the
                       CLI passes slam's ``dr``, roverslam/export.py), pose and covariance
    /groundtruth       nav_msgs/Odometry, true base pose at each frame (zero covariance)
    /imu               sensor_msgs/Imu, the IMU yaw as orientation, with the dead reckoning's
                       heading variance (all zeros, "unknown", without one)
    /tf, /tf_static    world -> base_link (truth), base_link -> lidar (the mount)

``ros2 bag info DIR`` and Foxglove (open ``DIR/*.mcap``) read it.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .dataset import Dataset
from .errors import DatasetError
from .geometry import rot_z
from .io import atomic_write_bytes
from .ply import write_points_ply
from .tables import quat_xyzw_from_matrix, times_text

STORAGES = ("mcap", "sqlite3")
CLOUD_DTYPE = np.dtype(
    {
        "names": ["x", "y", "z", "intensity", "time", "ring", "label"],
        "formats": ["<f4", "<f4", "<f4", "<f4", "<f4", "<u2", "<u4"],
        "offsets": [0, 4, 8, 12, 16, 20, 24],
        "itemsize": 28,
    }
)
TOPICS = {
    "points": "/lidar/points",
    "odom": "/odom",
    "groundtruth": "/groundtruth",
    "imu": "/imu",
    "tf": "/tf",
    "tf_static": "/tf_static",
}


def _prepare(out: Path, force: bool, looks_ours) -> Path:
    out = Path(out)
    if out.exists():
        if not force:
            raise DatasetError(f"{out}: exists already (use --force to overwrite)")
        if not looks_ours(out):
            raise DatasetError(f"{out}: exists and is not an export of ours; not removing it")
        shutil.rmtree(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DatasetError(f"{out.parent}: cannot create folder: {err.strerror}") from None
    return out


@dataclass(frozen=True, slots=True)
class BagOdometry:
    """What the bag's /odom carries: a dead reckoning at each sample of ``Dataset.odometry``."""

    poses: np.ndarray  # (N, 3) (x [m], y [m], psi [rad]), world frame, one per odometry sample
    covariances: np.ndarray  # (N, 3, 3) [m^2, m rad, rad^2] of (x, y, psi)


class _Messages:
    """ROS 2 Jazzy messages of a dataset, stamped with mission time, collected in order."""

    def __init__(self, ts: Any) -> None:
        self.T = ts.types
        self.counts = dict.fromkeys(TOPICS.values(), 0)
        self.items: list[tuple[int, str, Any]] = []

    def add(self, t: float, topic: str, msg: Any) -> None:
        self.items.append((int(round(t * 1e9)), topic, msg))
        self.counts[topic] += 1

    def header(self, t: float, frame: str) -> Any:
        ns = int(round(t * 1e9))
        stamp = self.T["builtin_interfaces/msg/Time"](
            sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000
        )
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def quat(self, R: np.ndarray) -> Any:
        q = quat_xyzw_from_matrix(R)
        return self.T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])

    def vec(self, v) -> Any:
        return self.T["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def tf(self, t: float, parent: str, child: str, M: np.ndarray) -> Any:
        tf = self.T["geometry_msgs/msg/Transform"](
            translation=self.vec(M[:3, 3]), rotation=self.quat(M[:3, :3])
        )
        stamped = self.T["geometry_msgs/msg/TransformStamped"](
            header=self.header(t, parent), child_frame_id=child, transform=tf
        )
        return self.T["tf2_msgs/msg/TFMessage"](transforms=[stamped])

    def odometry(self, t: float, M: np.ndarray, cov6: np.ndarray, v: float = 0.0) -> Any:
        T = self.T
        p = M[:3, 3]
        position = T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2]))
        pose = T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](position=position, orientation=self.quat(M[:3, :3])),
            covariance=cov6.ravel().astype(np.float64),
        )
        twist = T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](
                linear=self.vec((v, 0, 0)), angular=self.vec((0, 0, 0))
            ),
            covariance=np.zeros(36),
        )
        return T["nav_msgs/msg/Odometry"](
            header=self.header(t, "world"), child_frame_id="base_link", pose=pose, twist=twist
        )

    def imu(self, t: float, yaw: float, yaw_var: float) -> Any:
        ori_cov = np.zeros(9)
        ori_cov[8] = yaw_var
        not_measured = np.array([-1.0, *[0.0] * 8])  # REP 145
        return self.T["sensor_msgs/msg/Imu"](
            header=self.header(t, "base_link"),
            orientation=self.quat(rot_z(yaw)),
            orientation_covariance=ori_cov,
            angular_velocity=self.vec((0, 0, 0)),
            angular_velocity_covariance=not_measured,
            linear_acceleration=self.vec((0, 0, 0)),
            linear_acceleration_covariance=not_measured.copy(),
        )

    def cloud(self, t: float, scan: Any, labels: np.ndarray) -> Any:
        PF = self.T["sensor_msgs/msg/PointField"]
        fields = [
            PF(name=n, offset=CLOUD_DTYPE.fields[n][1], datatype=dt, count=1)
            for n, dt in zip(CLOUD_DTYPE.names, (7, 7, 7, 7, 7, 4, 6), strict=True)
        ]
        rec = np.zeros(len(scan), dtype=CLOUD_DTYPE)
        rec["x"], rec["y"], rec["z"] = scan.points[:, 0], scan.points[:, 1], scan.points[:, 2]
        rec["intensity"], rec["time"] = scan.intensity, scan.time_offset
        rec["ring"], rec["label"] = scan.ring, labels
        return self.T["sensor_msgs/msg/PointCloud2"](
            header=self.header(t, "lidar"),
            height=1,
            width=len(scan),
            fields=fields,
            is_bigendian=False,
            point_step=CLOUD_DTYPE.itemsize,
            row_step=CLOUD_DTYPE.itemsize * len(scan),
            data=np.frombuffer(rec.tobytes(), dtype=np.uint8),
            is_dense=True,
        )


def _proprioception(msgs: _Messages, dataset: Dataset, odom: BagOdometry | None) -> None:
    """/odom (the dead reckoning handed in) and /imu at each odometry sample."""
    steps = dataset.odometry
    if odom is not None and len(odom.poses) != len(steps):
        raise DatasetError(
            f"bag odometry: {len(odom.poses)} poses for {len(steps)} odometry samples"
        )
    for k, s in enumerate(steps):
        yaw_var = 0.0
        if odom is not None:
            M = np.eye(4)
            M[:3, :3] = rot_z(float(odom.poses[k, 2]))
            M[:2, 3] = odom.poses[k, :2]
            cov6 = np.zeros((6, 6))
            idx = [0, 1, 5]  # x, y, yaw in ROS's (x, y, z, roll, pitch, yaw) order
            cov6[np.ix_(idx, idx)] = odom.covariances[k]
            v = s.distance / s.dt if s.dt else 0.0
            msgs.add(s.t, TOPICS["odom"], msgs.odometry(s.t, M, cov6, v))
            yaw_var = float(odom.covariances[k, 2, 2])
        msgs.add(s.t, TOPICS["imu"], msgs.imu(s.t, s.yaw, yaw_var))


def _write_bag(tmp: Path, out: Path, msgs: _Messages, ts: Any, storage: str) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    types = {
        TOPICS["points"]: "sensor_msgs/msg/PointCloud2",
        TOPICS["odom"]: "nav_msgs/msg/Odometry",
        TOPICS["groundtruth"]: "nav_msgs/msg/Odometry",
        TOPICS["imu"]: "sensor_msgs/msg/Imu",
        TOPICS["tf"]: "tf2_msgs/msg/TFMessage",
        TOPICS["tf_static"]: "tf2_msgs/msg/TFMessage",
    }
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    msgs.items.sort(key=lambda m: m[0])  # stable: equal stamps keep their insertion order
    try:
        with Writer(tmp, version=9, storage_plugin=plugin) as writer:
            conns = {
                topic: writer.add_connection(topic, types[topic], typestore=ts)
                for topic in TOPICS.values()
                if msgs.counts[topic]
            }
            for t_ns, topic, msg in msgs.items:
                writer.write(conns[topic], t_ns, ts.serialize_cdr(msg, types[topic]))
        tmp.rename(out)
    except OSError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        raise DatasetError(f"{out}: cannot write the bag: {err.strerror or err}") from None


def export_rosbag2(
    dataset: Dataset,
    out: Path,
    *,
    storage: str = "mcap",
    force: bool = False,
    odometry: BagOdometry | None = None,
) -> dict[str, Any]:
    """Write ``dataset`` as a rosbag2 folder at ``out``; returns message counts per topic.

    ``odometry``: the dead reckoning /odom carries, one pose per odometry sample (None: no
    /odom). The exporter computes none of its own: estimation is slam's."""
    from rosbags.typesys import Stores, get_typestore

    if storage not in STORAGES:
        raise DatasetError(f"unknown bag storage {storage!r} (known: {', '.join(STORAGES)})")
    out = _prepare(out, force, lambda p: (p / "metadata.yaml").is_file())
    tmp = out.with_name(f".{out.name}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    ts = get_typestore(Stores.ROS2_JAZZY)
    msgs = _Messages(ts)
    steps = dataset.odometry
    t0 = min([*(s.t - s.dt for s in steps[:1]), *(dataset.times[:1])], default=0.0)
    msgs.add(t0, TOPICS["tf_static"], msgs.tf(t0, "base_link", "lidar", dataset.T_base_lidar))
    _proprioception(msgs, dataset, odometry)
    truth = dataset.groundtruth
    if truth is not None:
        for t, M in zip(truth.times, truth.poses, strict=True):
            msgs.add(t, TOPICS["groundtruth"], msgs.odometry(float(t), M, np.zeros((6, 6))))
            msgs.add(t, TOPICS["tf"], msgs.tf(float(t), "world", "base_link", M))
    for i in range(len(dataset)):
        frame = dataset[i]
        if frame.scan is not None:
            labels = _labels(dataset, i, len(frame.scan))
            msgs.add(frame.t, TOPICS["points"], msgs.cloud(frame.t, frame.scan, labels))
    _write_bag(tmp, out, msgs, ts, storage)
    return {
        "format": "rosbag2",
        "storage": storage,
        "path": str(out),
        "messages": {k: v for k, v in msgs.counts.items() if v},
    }


def _labels(dataset: Dataset, i: int, n: int) -> np.ndarray:
    """The truth's point labels of frame ``i`` for an export (zeros when the data has none)."""
    labels = dataset.frame_truth(i).point_labels
    return np.zeros(n, np.uint32) if labels is None else np.asarray(labels, np.uint32)


def export_ply(dataset: Dataset, out: Path, *, force: bool = False) -> dict[str, Any]:
    """One binary PLY per frame (x, y, z, intensity, ring, time_offset, label) and times.txt."""

    def ours(p: Path) -> bool:
        return all(f.suffix == ".ply" or f.name == "times.txt" for f in p.iterdir())

    out = _prepare(out, force, ours)
    try:
        out.mkdir()
    except OSError as err:
        raise DatasetError(f"{out}: cannot create folder: {err.strerror}") from None
    n = 0
    for i in range(len(dataset)):
        s = dataset[i].scan
        if s is None:
            continue
        write_points_ply(
            out / f"{i:06d}.ply",
            s.points,
            intensity=s.intensity,
            ring=s.ring,
            time_offset=s.time_offset,
            label=_labels(dataset, i, len(s)),
        )
        n += 1
    atomic_write_bytes(out / "times.txt", times_text(dataset.times).encode())
    return {"format": "ply", "path": str(out), "scans": n}


EXPORTERS = {"rosbag2": export_rosbag2, "ply": export_ply}


def export(dataset: Dataset, out: Path, format: str = "rosbag2", **options: Any) -> dict[str, Any]:
    """Export with the named exporter (``rosbag2`` or ``ply``)."""
    if format not in EXPORTERS:
        raise DatasetError(f"unknown export format {format!r} (known: {', '.join(EXPORTERS)})")
    return EXPORTERS[format](dataset, Path(out), **options)
