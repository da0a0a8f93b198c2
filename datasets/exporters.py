"""Exporters of a Dataset: a ROS 2 bag (``rosbags``) and a folder of PLY scans.

The bag (rosbag2 format version 9, ROS 2 Jazzy message definitions, MCAP storage by default,
sqlite3 on request) holds, stamped with mission time, the sensor stream on the topics a ROS
system under test subscribes to, and the truth apart on ``/groundtruth*`` (REP 105 frames):

    /lidar/points        sensor_msgs/PointCloud2, one per frame, frame ``lidar``: x, y, z,
                         intensity (float32), time (float32 [s] after the stamp), ring (uint16)
    /odom                nav_msgs/Odometry, frame ``odom``, child ``base_link``: the dead
                         reckoning handed in (``BagOdometry``; the CLI passes slam's ``dr``,
                         roverslam/export.py), pose and (x, y, yaw) covariance
    /imu                 sensor_msgs/Imu, frame ``base_link``: the IMU yaw as orientation, with
                         the dead reckoning's heading variance (all zeros, "unknown", without one)
    /tf                  odom -> base_link, the same dead reckoning, at each /odom message
    /tf_static           base_link -> lidar (the mount)
    /groundtruth         truth: nav_msgs/Odometry, frame ``world``, child ``base_link``, the true
                         base pose at each frame (zero covariance); ``world`` is on no /tf
    /groundtruth/labels  truth, only with ``labels=True``: sensor_msgs/PointCloud2 of one field,
                         label (uint32: 0 ground, k rock k), point for point the /lidar/points
                         message of the same stamp (same frame, width and order)

The labels travel as a PointCloud2 so that a scorer reads them with the same decoder as the
scan and joins them by index; they carry no coordinates (those are on /lidar/points). A bag
written without ``labels`` holds no per-point truth. A SLAM system played this bag sees the
odometry, the IMU, the scans and the mount only.

The bag folder holds ``metadata.yaml`` and its data file named after the folder
(``NAME/NAME.mcap``, ``NAME/NAME.db3``), written in a unique temporary folder beside it and
renamed into place; ``ros2 bag info NAME``, ``rosbags.highlevel.AnyReader`` and Foxglove (open
``NAME/*.mcap``) read it. ``metadata.yaml`` records ``custom_data: {roverslam: VERSION}``, which
is what lets ``force`` replace the folder later (``io.prepare_output``).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass
from fnmatch import fnmatchcase
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .dataset import Dataset
from .errors import DatasetError
from .geometry import rot_z
from .io import Marker, atomic_write_bytes, prepare_output
from .ply import write_points_ply
from .tables import quat_xyzw_from_matrix, times_text

STORAGES = ("mcap", "sqlite3")
SUFFIXES = {"mcap": ".mcap", "sqlite3": ".db3"}  # rosbags names the data file NAME + suffix
CLOUD_DTYPE = np.dtype(
    {
        "names": ["x", "y", "z", "intensity", "time", "ring"],
        "formats": ["<f4", "<f4", "<f4", "<f4", "<f4", "<u2"],
        "offsets": [0, 4, 8, 12, 16, 20],
        "itemsize": 24,  # padded to 4 bytes, as PointCloud2 drivers lay points out
    }
)
LABEL_DTYPE = np.dtype({"names": ["label"], "formats": ["<u4"], "offsets": [0], "itemsize": 4})
_DATATYPES = {"<f4": 7, "<u2": 4, "<u4": 6}  # sensor_msgs/PointField FLOAT32, UINT16, UINT32
TOPICS = {
    "points": "/lidar/points",
    "odom": "/odom",
    "imu": "/imu",
    "tf": "/tf",
    "tf_static": "/tf_static",
    "groundtruth": "/groundtruth",
    "labels": "/groundtruth/labels",
}
TRUTH_TOPICS = (TOPICS["groundtruth"], TOPICS["labels"])  # what a system under test never reads
MSGTYPES = {
    TOPICS["points"]: "sensor_msgs/msg/PointCloud2",
    TOPICS["odom"]: "nav_msgs/msg/Odometry",
    TOPICS["imu"]: "sensor_msgs/msg/Imu",
    TOPICS["tf"]: "tf2_msgs/msg/TFMessage",
    TOPICS["tf_static"]: "tf2_msgs/msg/TFMessage",
    TOPICS["groundtruth"]: "nav_msgs/msg/Odometry",
    TOPICS["labels"]: "sensor_msgs/msg/PointCloud2",
}
MARKER_KEY = "roverslam"  # metadata.yaml custom_data key: the roverslam version that wrote it


def _version() -> str:
    try:
        return metadata.version("roverslam")
    except metadata.PackageNotFoundError:
        return "unknown"


def _bag_marker(name: str) -> Marker:
    """metadata.yaml of a bag roverslam wrote: ``custom_data`` names roverslam, or (exports
    made before it did) the data file is the hidden ``.NAME.tmp.mcap`` / ``.db3`` they had."""
    legacy = {f".{name}.tmp{suffix}" for suffix in SUFFIXES.values()}

    def test(data: bytes) -> bool:
        info = yaml.safe_load(data)["rosbag2_bagfile_information"]
        custom = info.get("custom_data") or {}
        return MARKER_KEY in custom or set(info.get("relative_file_paths", ())) <= legacy

    return Marker("metadata.yaml", test)


def _bag_entries(name: str) -> list[str]:
    """What a bag folder of ours holds (old exports' hidden data file included)."""
    return [
        "metadata.yaml",
        *(f"{name}{suffix}" for suffix in SUFFIXES.values()),
        *(f".{name}.tmp{suffix}" for suffix in SUFFIXES.values()),
    ]


@dataclass(frozen=True, slots=True)
class BagOdometry:
    """What the bag's /odom and /tf carry: a dead reckoning at each of ``Dataset.odometry``."""

    poses: np.ndarray  # (N, 3) (x [m], y [m], psi [rad]), odom frame, one per odometry sample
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

    def odometry(
        self, t: float, frame: str, M: np.ndarray, cov6: np.ndarray, v: float = 0.0
    ) -> Any:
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
            header=self.header(t, frame), child_frame_id="base_link", pose=pose, twist=twist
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

    def cloud(self, t: float, rec: np.ndarray) -> Any:
        """A PointCloud2 of the structured array ``rec`` (its dtype's fields), frame lidar."""
        PF = self.T["sensor_msgs/msg/PointField"]
        dt = rec.dtype
        fields = [
            PF(name=n, offset=dt.fields[n][1], datatype=_DATATYPES[dt.fields[n][0].str], count=1)
            for n in dt.names
        ]
        return self.T["sensor_msgs/msg/PointCloud2"](
            header=self.header(t, "lidar"),
            height=1,
            width=len(rec),
            fields=fields,
            is_bigendian=False,
            point_step=dt.itemsize,
            row_step=dt.itemsize * len(rec),
            data=np.frombuffer(rec.tobytes(), dtype=np.uint8),
            is_dense=True,
        )


def _points(scan: Any) -> np.ndarray:
    rec = np.zeros(len(scan), dtype=CLOUD_DTYPE)  # zeros: the padding's bytes are fixed
    rec["x"], rec["y"], rec["z"] = scan.points[:, 0], scan.points[:, 1], scan.points[:, 2]
    rec["intensity"], rec["time"], rec["ring"] = scan.intensity, scan.time_offset, scan.ring
    return rec


def _planar(pose: np.ndarray) -> np.ndarray:
    """(4, 4) of a planar pose (x [m], y [m], psi [rad])."""
    M = np.eye(4)
    M[:3, :3] = rot_z(float(pose[2]))
    M[:2, 3] = pose[:2]
    return M


def _proprioception(msgs: _Messages, dataset: Dataset, odom: BagOdometry | None) -> None:
    """/odom and /tf (the dead reckoning handed in) and /imu at each odometry sample."""
    steps = dataset.odometry
    if odom is not None and len(odom.poses) != len(steps):
        raise DatasetError(
            f"bag odometry: {len(odom.poses)} poses for {len(steps)} odometry samples"
        )
    for k, s in enumerate(steps):
        yaw_var = 0.0
        if odom is not None:
            M = _planar(odom.poses[k])
            cov6 = np.zeros((6, 6))
            idx = [0, 1, 5]  # x, y, yaw in ROS's (x, y, z, roll, pitch, yaw) order
            cov6[np.ix_(idx, idx)] = odom.covariances[k]
            v = s.distance / s.dt if s.dt else 0.0
            msgs.add(s.t, TOPICS["odom"], msgs.odometry(s.t, "odom", M, cov6, v))
            msgs.add(s.t, TOPICS["tf"], msgs.tf(s.t, "odom", "base_link", M))
            yaw_var = float(odom.covariances[k, 2, 2])
        msgs.add(s.t, TOPICS["imu"], msgs.imu(s.t, s.yaw, yaw_var))


def _write_bag(out: Path, msgs: _Messages, ts: Any, storage: str) -> None:
    """The bag at ``out`` (absent or an empty folder): written as ``out.name`` inside a unique
    temporary folder beside ``out`` (so the data file takes its final name), then renamed."""
    from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    msgs.items.sort(key=lambda m: m[0])  # stable: equal stamps keep their insertion order
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    except OSError as err:
        raise DatasetError(f"{out}: cannot write the bag: {err.strerror or err}") from None
    try:
        with Writer(tmp / out.name, version=9, storage_plugin=plugin) as writer:
            writer.set_custom_data(MARKER_KEY, _version())
            conns = {
                topic: writer.add_connection(topic, MSGTYPES[topic], typestore=ts)
                for topic in TOPICS.values()
                if msgs.counts[topic]
            }
            for t_ns, topic, msg in msgs.items:
                writer.write(conns[topic], t_ns, ts.serialize_cdr(msg, MSGTYPES[topic]))
        if out.is_dir():
            out.rmdir()  # empty (io.prepare_output): a folder is renamed onto nothing else
        os.rename(tmp / out.name, out)
    except (OSError, WriterError) as err:
        why = getattr(err, "strerror", None) or err
        raise DatasetError(f"{out}: cannot write the bag: {why}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)  # the unique folder made above, only ours


def export_rosbag2(
    dataset: Dataset,
    out: Path,
    *,
    storage: str = "mcap",
    force: bool = False,
    odometry: BagOdometry | None = None,
    labels: bool = False,
) -> dict[str, Any]:
    """Write ``dataset`` as a rosbag2 folder at ``out`` (topics: module doc); returns message
    counts per topic.

    ``odometry``: the dead reckoning /odom and /tf carry, one pose per odometry sample (None:
    no /odom, no /tf but the mount). The exporter computes none of its own: estimation is
    slam's. ``labels``: also write the truth's point labels on /groundtruth/labels (off: the
    bag holds no per-point truth). ``force`` replaces a bag folder roverslam wrote and nothing
    else (``io.prepare_output``). Raises DatasetError naming the folder."""
    from rosbags.typesys import Stores, get_typestore

    if storage not in STORAGES:
        raise DatasetError(f"unknown bag storage {storage!r} (known: {', '.join(STORAGES)})")
    out = Path(out)
    prepare_output(
        out, force=force, ours=_bag_entries(out.name), marker=_bag_marker(out.name), create=False
    )
    ts = get_typestore(Stores.ROS2_JAZZY)
    msgs = _Messages(ts)
    steps = dataset.odometry
    t0 = min([*(s.t - s.dt for s in steps[:1]), *(dataset.times[:1])], default=0.0)
    msgs.add(t0, TOPICS["tf_static"], msgs.tf(t0, "base_link", "lidar", dataset.T_base_lidar))
    _proprioception(msgs, dataset, odometry)
    truth = dataset.groundtruth
    if truth is not None:
        for t, M in zip(truth.times, truth.poses, strict=True):
            gt = msgs.odometry(float(t), "world", M, np.zeros((6, 6)))
            msgs.add(t, TOPICS["groundtruth"], gt)
    for i in range(len(dataset)):
        frame = dataset[i]
        if frame.scan is None:
            continue
        msgs.add(frame.t, TOPICS["points"], msgs.cloud(frame.t, _points(frame.scan)))
        if labels:
            rec = np.zeros(len(frame.scan), dtype=LABEL_DTYPE)
            rec["label"] = _labels(dataset, i, len(frame.scan))
            msgs.add(frame.t, TOPICS["labels"], msgs.cloud(frame.t, rec))
    _write_bag(out, msgs, ts, storage)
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


PLY_HEAD = b"ply\nformat binary_little_endian 1.0\ncomment roverslam\n"  # datasets/ply.py


def _is_our_ply(path: Path) -> bool:
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
        with os.fdopen(fd, "rb") as f:
            return f.read(len(PLY_HEAD)) == PLY_HEAD
    except OSError:
        return False


def _ply_entries(out: Path):
    """What a PLY export of ours holds: times.txt and ``NNNNNN.ply`` scans roverslam wrote
    (their header says so), and the temporary files a killed export leaves beside them."""
    scan = "[0-9]" * 6 + ".ply"

    def ours(rel: str, is_dir: bool) -> bool:
        if is_dir or "/" in rel:
            return False
        if fnmatchcase(rel, "times.txt") or fnmatchcase(rel, ".times.txt*.tmp"):
            return True
        if fnmatchcase(rel, f".{scan}*.tmp"):
            return True
        return fnmatchcase(rel, scan) and _is_our_ply(out / rel)

    return ours


def export_ply(dataset: Dataset, out: Path, *, force: bool = False) -> dict[str, Any]:
    """One binary PLY per frame (x, y, z, intensity, ring, time_offset, label) and times.txt.

    ``force`` replaces an export of ours (times.txt and our PLY scans) and nothing else
    (``io.prepare_output``). Raises DatasetError naming the folder."""
    out = Path(out)
    prepare_output(out, force=force, ours=_ply_entries(out), marker=Marker("times.txt"))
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
