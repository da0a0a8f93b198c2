"""Exporters of a Dataset: a ROS 2 bag (``rosbags``) and a folder of PLY scans.

The bag (rosbag2 format version 9, ROS 2 Jazzy message definitions, MCAP storage by default,
sqlite3 on request) holds, stamped with mission time:

    /lidar/points      sensor_msgs/PointCloud2, one per frame, frame ``lidar``: x, y, z,
                       intensity, time (float32 [s] after the stamp), ring (uint16), label (uint32)
    /odom              nav_msgs/Odometry, wheel odometry + IMU yaw dead-reckoned, with the
                       pose covariance propagated as in the paper's Eq. (7)
    /groundtruth       nav_msgs/Odometry, true base pose at each frame (zero covariance)
    /imu               sensor_msgs/Imu, the IMU yaw as orientation, with its variance
    /tf, /tf_static    world -> base_link (truth), base_link -> lidar (the mount)

``ros2 bag info DIR`` and Foxglove (open ``DIR/*.mcap``) read it.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from .dataset import Dataset
from .errors import DatasetError
from .ply import atomic_write_bytes, write_points_ply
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


def dead_reckoning(
    steps,
    start_xy: tuple[float, float],
    sigma_d_m: float,
    sigma_yaw_rad: float,
    yaw_mode: str = "increment",
) -> tuple[np.ndarray, np.ndarray]:
    """Planar poses (N, 3) and covariances (N, 3, 3) from wheel distance and IMU yaw.

    Paper Eq. (6) with the heading measured: x += d cos(psi), y += d sin(psi), psi = IMU yaw;
    Eq. (7): P <- F_q P F_q^T + F_v V F_v^T with V = diag(sigma_d^2, sigma_psi^2). With
    ``yaw_mode="absolute"`` the yaw variance stays sigma_psi^2 instead of growing."""
    x, y = float(start_xy[0]), float(start_xy[1])
    P = np.zeros((3, 3))
    V = np.diag([sigma_d_m**2, sigma_yaw_rad**2])
    poses, covs = [], []
    for s in steps:
        c, sn = math.cos(s.yaw), math.sin(s.yaw)
        F_q = np.array([[1.0, 0.0, -s.distance * sn], [0.0, 1.0, s.distance * c], [0, 0, 1.0]])
        F_v = np.array([[c, -s.distance * sn], [sn, s.distance * c], [0.0, 1.0]])
        P = F_q @ P @ F_q.T + F_v @ V @ F_v.T
        if yaw_mode == "absolute":
            P[2, :] = P[:, 2] = 0.0
            P[2, 2] = sigma_yaw_rad**2
        x, y = x + s.distance * c, y + s.distance * sn
        poses.append((x, y, s.yaw))
        covs.append(P.copy())
    return np.array(poses).reshape(-1, 3), np.array(covs).reshape(-1, 3, 3)


def export_rosbag2(
    dataset: Dataset, out: Path, *, storage: str = "mcap", force: bool = False
) -> dict[str, Any]:
    """Write ``dataset`` as a rosbag2 folder at ``out``; returns message counts per topic."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    if storage not in STORAGES:
        raise DatasetError(f"unknown bag storage {storage!r} (known: {', '.join(STORAGES)})")
    out = _prepare(out, force, lambda p: (p / "metadata.yaml").is_file())
    tmp = out.with_name(f".{out.name}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3

    def stamp(t: float):
        ns = int(round(t * 1e9))
        return T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def header(t: float, frame: str):
        return T["std_msgs/msg/Header"](stamp=stamp(t), frame_id=frame)

    def quat(R: np.ndarray):
        q = quat_xyzw_from_matrix(R)
        return T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])

    def vec(v) -> Any:
        return T["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def point(v) -> Any:
        return T["geometry_msgs/msg/Point"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def transform(t: float, parent: str, child: str, M: np.ndarray):
        tf = T["geometry_msgs/msg/Transform"](translation=vec(M[:3, 3]), rotation=quat(M[:3, :3]))
        return T["geometry_msgs/msg/TransformStamped"](
            header=header(t, parent), child_frame_id=child, transform=tf
        )

    def odometry(t: float, M: np.ndarray, cov6: np.ndarray, v: float = 0.0):
        pose = T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](position=point(M[:3, 3]), orientation=quat(M[:3, :3])),
            covariance=cov6.ravel().astype(np.float64),
        )
        twist = T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=vec((v, 0, 0)), angular=vec((0, 0, 0))),
            covariance=np.zeros(36),
        )
        return T["nav_msgs/msg/Odometry"](
            header=header(t, "world"), child_frame_id="base_link", pose=pose, twist=twist
        )

    PF = T["sensor_msgs/msg/PointField"]
    fields = [
        PF(name=n, offset=CLOUD_DTYPE.fields[n][1], datatype=dt, count=1)
        for n, dt in zip(CLOUD_DTYPE.names, (7, 7, 7, 7, 7, 4, 6), strict=True)
    ]
    sc = dataset.scenario
    sigma_d = sc.sensors.odometry.sigma_d_m if sc else 0.03
    sigma_yaw = math.radians(sc.sensors.imu.sigma_yaw_deg if sc else 0.8)
    mode = sc.sensors.imu.yaw_mode if sc else "increment"
    start = tuple(sc.mission.start_m) if sc else (0.0, 0.0)
    steps = dataset.odometry
    dr, dr_cov = dead_reckoning(steps, start, sigma_d, sigma_yaw, mode)
    counts = dict.fromkeys(TOPICS.values(), 0)
    messages: list[tuple[int, str, Any]] = []

    def add(t: float, topic: str, msg: Any) -> None:
        messages.append((int(round(t * 1e9)), topic, msg))
        counts[topic] += 1

    t0 = min([*(s.t - s.dt for s in steps[:1]), *(dataset.times[:1])], default=0.0)
    TF = T["tf2_msgs/msg/TFMessage"]
    add(
        t0,
        TOPICS["tf_static"],
        TF(transforms=[transform(t0, "base_link", "lidar", dataset.T_base_lidar)]),
    )
    for k, s in enumerate(steps):
        M = np.eye(4)
        c, sn = math.cos(dr[k, 2]), math.sin(dr[k, 2])
        M[:2, :2] = [[c, -sn], [sn, c]]
        M[:2, 3] = dr[k, :2]
        cov6 = np.zeros((6, 6))
        idx = [0, 1, 5]  # x, y, yaw in ROS's (x, y, z, roll, pitch, yaw) order
        cov6[np.ix_(idx, idx)] = dr_cov[k]
        add(s.t, TOPICS["odom"], odometry(s.t, M, cov6, s.distance / s.dt if s.dt else 0.0))
        ori_cov = np.zeros(9)
        ori_cov[8] = dr_cov[k, 2, 2]
        add(
            s.t,
            TOPICS["imu"],
            T["sensor_msgs/msg/Imu"](
                header=header(s.t, "base_link"),
                orientation=quat(M[:3, :3]),
                orientation_covariance=ori_cov,
                angular_velocity=vec((0, 0, 0)),
                angular_velocity_covariance=np.array(
                    [-1.0, *[0.0] * 8]
                ),  # -1: not measured (REP 145)
                linear_acceleration=vec((0, 0, 0)),
                linear_acceleration_covariance=np.array([-1.0, *[0.0] * 8]),
            ),
        )
    truth = dataset.groundtruth
    if truth is not None:
        for t, M in zip(truth.times, truth.poses, strict=True):
            add(t, TOPICS["groundtruth"], odometry(float(t), M, np.zeros((6, 6))))
            add(t, TOPICS["tf"], TF(transforms=[transform(float(t), "world", "base_link", M)]))
    for i in range(len(dataset)):
        frame = dataset[i]
        if frame.scan is None:
            continue
        s = frame.scan
        labels = _labels(dataset, i, len(s))
        rec = np.zeros(len(s), dtype=CLOUD_DTYPE)
        rec["x"], rec["y"], rec["z"] = s.points[:, 0], s.points[:, 1], s.points[:, 2]
        rec["intensity"], rec["time"], rec["ring"], rec["label"] = (
            s.intensity,
            s.time_offset,
            s.ring,
            labels,
        )
        add(
            frame.t,
            TOPICS["points"],
            T["sensor_msgs/msg/PointCloud2"](
                header=header(frame.t, "lidar"),
                height=1,
                width=len(s),
                fields=fields,
                is_bigendian=False,
                point_step=CLOUD_DTYPE.itemsize,
                row_step=CLOUD_DTYPE.itemsize * len(s),
                data=np.frombuffer(rec.tobytes(), dtype=np.uint8),
                is_dense=True,
            ),
        )
    types = {
        TOPICS["points"]: "sensor_msgs/msg/PointCloud2",
        TOPICS["odom"]: "nav_msgs/msg/Odometry",
        TOPICS["groundtruth"]: "nav_msgs/msg/Odometry",
        TOPICS["imu"]: "sensor_msgs/msg/Imu",
        TOPICS["tf"]: "tf2_msgs/msg/TFMessage",
        TOPICS["tf_static"]: "tf2_msgs/msg/TFMessage",
    }
    messages.sort(key=lambda m: m[0])  # stable: equal stamps keep their insertion order
    try:
        with Writer(tmp, version=9, storage_plugin=plugin) as writer:
            conns = {
                topic: writer.add_connection(topic, types[topic], typestore=ts)
                for topic in TOPICS.values()
                if counts[topic]
            }
            for t_ns, topic, msg in messages:
                writer.write(conns[topic], t_ns, ts.serialize_cdr(msg, types[topic]))
        tmp.rename(out)
    except OSError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        raise DatasetError(f"{out}: cannot write the bag: {err.strerror or err}") from None
    return {
        "format": "rosbag2",
        "storage": storage,
        "path": str(out),
        "messages": {k: v for k, v in counts.items() if v},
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
