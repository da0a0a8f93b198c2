"""Trajectories written by other SLAM systems, and their maps: strict readers.

Every reader returns poses ``T_world_body`` (whatever body the writer tracked: the rover base
or the LIDAR; the caller says which) and raises ``DatasetError`` naming the file and the line
(or, for a bag, the message) of the first bad input. No reader repairs its input: times must
be strictly increasing, every number finite, rotations proper.

Formats:

- TUM RGB-D (Sturm et al. 2012, "A benchmark for the evaluation of RGB-D SLAM systems"):
  ``timestamp tx ty tz qx qy qz qw`` per line, Hamilton quaternion with the scalar last. The
  quaternion's norm must be within ``QUAT_NORM_TOL`` of 1 (then it is normalised).
- KITTI odometry (Geiger et al. 2012, devkit ``readme.txt``): 12 numbers a line, the row-major
  3x4 ``[R | t]``. No stamps: a ``times.txt`` beside the file (one time [s] a line, as the
  devkit's) gives them; without one the caller's frame times do, when the counts are equal.
  ``R`` must be orthonormal within ``ROTATION_TOL`` (max |R^T R - I|) with det R > 0.
- ROS 2 bag (``rosbags.highlevel.AnyReader``), one topic of ``nav_msgs/msg/Odometry``,
  ``geometry_msgs/msg/PoseStamped``, ``geometry_msgs/msg/PoseWithCovarianceStamped`` or
  ``nav_msgs/msg/Path`` (the last Path message is the trajectory); times are the header stamps.
  The 6x6 pose covariance (rows and columns x, y, z, rotation about X, Y, Z: the
  ``geometry_msgs/PoseWithCovariance`` definition) is kept when every message gives one; an
  all-zero matrix is "not given".
- Map CSV: a header ``x,y`` or ``x,y,z``, optionally followed by ``cxx,cxy,cyy`` (the planar
  position covariance [m^2]), one landmark a line, world frame [m].

Caps: a text file over ``MAX_TEXT_BYTES`` (64 MiB, ~400 000 TUM lines) and a bag topic over
``MAX_BAG_POSES`` poses are refused before parsing.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .errors import DatasetError
from .tables import matrix_from_quat_xyzw

Array = NDArray[np.float64]

MAX_TEXT_BYTES = 64 * 2**20
MAX_BAG_POSES = 1_000_000
# |‖q‖ - 1| allowed in a TUM line: a quaternion printed with 4 decimals is off by ~1e-4
QUAT_NORM_TOL = 1e-3
# max |R^T R - I| allowed in a KITTI line: a rotation printed with 6 digits is off by ~1e-6
ROTATION_TOL = 1e-3
TUM_COLUMNS = 8
KITTI_COLUMNS = 12
BAG_TYPES = (
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "nav_msgs/msg/Path",
)
FORMATS = ("auto", "tum", "kitti", "bag")
MAP_COLUMNS = (
    ("x", "y"),
    ("x", "y", "z"),
    ("x", "y", "cxx", "cxy", "cyy"),
    ("x", "y", "z", "cxx", "cxy", "cyy"),
)
PLANAR_COV_INDEX = (0, 1, 5)  # x, y, rotation about Z in the 6x6 ROS pose covariance


@dataclass(frozen=True, slots=True)
class TrajectoryFile:
    """A trajectory as read from a file: poses, their times and where each came from."""

    path: Path  # the file (or bag folder) read
    format: str  # tum | kitti | bag
    times: Array  # (N,) [s], strictly increasing
    poses: Array  # (N, 4, 4) T_world_body, as written
    covariances: Array | None  # (N, 6, 6) ROS pose covariance (x, y, z, rot X, Y, Z) or None
    where: tuple[str, ...]  # per pose: "line 7", "message 3" or "message 1, pose 5"
    times_source: str  # "stamps" | "times.txt" | "frame times" (KITTI without times.txt)
    topic: str | None = None  # the bag topic read


@dataclass(frozen=True, slots=True)
class LandmarkMap:
    """A landmark map as read from a CSV file."""

    path: Path
    xy: Array  # (M, 2) [m], world frame
    covariances: Array | None  # (M, 2, 2) [m^2] or None (columns not given)


# --- text ------------------------------------------------------------------------------------


def _text(path: Path) -> str:
    """The file's text, size-capped; every failure a DatasetError naming the file."""
    try:
        size = os.stat(path).st_size
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing") from None
    except OSError as err:
        raise DatasetError(f"{path}: cannot read: {err.strerror or err}") from None
    if not Path(path).is_file():
        raise DatasetError(f"{path}: not a file")
    if size > MAX_TEXT_BYTES:
        raise DatasetError(
            f"{path}: {size} bytes, over the {MAX_TEXT_BYTES // 2**20} MiB cap on trajectory "
            "and map files"
        )
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise DatasetError(
            f"{path}: cannot read: {getattr(err, 'strerror', None) or err}"
        ) from None


def _rows(path: Path, text: str, width: int | None) -> tuple[list[list[float]], list[int]]:
    """Numeric rows (comments ``#`` and blank lines skipped) and their 1-based line numbers;
    each row finite and ``width`` wide (None: the first row's width, at least 1)."""
    rows, lines = [], []
    for n, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.replace(",", " ").split()
        try:
            row = [float(v) for v in parts]
        except ValueError:
            raise DatasetError(f"{path}: line {n}: not numbers: {s[:60]!r}") from None
        want = width if width is not None else (len(rows[0]) if rows else len(row))
        if len(row) != want:
            raise DatasetError(f"{path}: line {n}: expected {want} numbers, got {len(row)}")
        if not all(np.isfinite(row)):
            raise DatasetError(f"{path}: line {n}: not finite (NaN or inf): {s[:60]!r}")
        rows.append(row)
        lines.append(n)
    if not rows:
        raise DatasetError(f"{path}: no poses (only comments or blank lines)")
    return rows, lines


def _check_times(path: Path, t: Array, where: list[str]) -> None:
    """Strictly increasing times, else a DatasetError naming the first offending pose."""
    d = np.diff(t)
    bad = np.flatnonzero(d <= 0.0)
    if len(bad):
        k = int(bad[0]) + 1
        how = "repeats" if d[k - 1] == 0.0 else "is before"
        raise DatasetError(
            f"{path}: {where[k]}: time {float(t[k])!r} s {how} {where[k - 1]}'s "
            f"{float(t[k - 1])!r} s "
            "(times must be strictly increasing)"
        )


def sniff_format(path: Path) -> str:
    """tum, kitti or bag: a folder (or a file in a folder) with ``metadata.yaml`` is a ROS 2
    bag; a text file by the number of columns on its first data line (8 TUM, 12 KITTI)."""
    path = Path(path)
    if path.is_dir() or (path.suffix in (".mcap", ".db3") and path.parent.is_dir()):
        return "bag"
    rows, lines = _rows(path, _text(path), None)
    width = len(rows[0])
    if width == TUM_COLUMNS:
        return "tum"
    if width == KITTI_COLUMNS:
        return "kitti"
    raise DatasetError(
        f"{path}: line {lines[0]}: {width} numbers: neither TUM ({TUM_COLUMNS}) nor KITTI "
        f"({KITTI_COLUMNS}); give --format"
    )


def read_tum_trajectory(path: Path) -> TrajectoryFile:
    """A TUM file -> times and poses; quaternion norms within ``QUAT_NORM_TOL`` of 1."""
    path = Path(path)
    rows, lines = _rows(path, _text(path), TUM_COLUMNS)
    a = np.asarray(rows, dtype=np.float64)
    where = [f"line {n}" for n in lines]
    norm = np.linalg.norm(a[:, 4:8], axis=1)
    bad = np.flatnonzero(np.abs(norm - 1.0) > QUAT_NORM_TOL)
    if len(bad):
        k = int(bad[0])
        raise DatasetError(
            f"{path}: {where[k]}: quaternion norm {norm[k]:.6g} is not 1 "
            f"(tolerance {QUAT_NORM_TOL:g})"
        )
    _check_times(path, a[:, 0], where)
    T = np.tile(np.eye(4), (len(a), 1, 1))
    T[:, :3, :3] = matrix_from_quat_xyzw(a[:, 4:8])
    T[:, :3, 3] = a[:, 1:4]
    return TrajectoryFile(path, "tum", a[:, 0].copy(), T, None, tuple(where), "stamps")


def _check_rotations(path: Path, R: Array, where: list[str]) -> None:
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    bad = np.flatnonzero((err > ROTATION_TOL) | (det <= 0.0))
    if len(bad):
        k = int(bad[0])
        raise DatasetError(
            f"{path}: {where[k]}: rotation not orthonormal (max |R^T R - I| = {err[k]:.3g}, "
            f"det R = {det[k]:.6g}; tolerance {ROTATION_TOL:g}, det > 0)"
        )


def _inside(folder: Path, path: Path) -> bool:
    """Whether ``path`` (symlinks resolved) stays inside ``folder``."""
    try:
        path.resolve().relative_to(folder.resolve())
    except (ValueError, OSError):
        return False
    return True


def read_kitti_trajectory(path: Path, frame_times: Array | None = None) -> TrajectoryFile:
    """A KITTI poses file -> poses, timed by the ``times.txt`` beside it if there is one (same
    count), else by ``frame_times`` when the file has exactly that many poses."""
    path = Path(path)
    rows, lines = _rows(path, _text(path), KITTI_COLUMNS)
    where = [f"line {n}" for n in lines]
    T = np.tile(np.eye(4), (len(rows), 1, 1))
    T[:, :3, :4] = np.asarray(rows, dtype=np.float64).reshape(-1, 3, 4)
    _check_rotations(path, T[:, :3, :3], where)
    times_path = path.parent / "times.txt"
    if times_path.exists() and times_path != path:
        if not _inside(path.parent, times_path):
            raise DatasetError(f"{times_path}: a link out of {path.parent}; not following it")
        t_rows, t_lines = _rows(times_path, _text(times_path), 1)
        t = np.asarray(t_rows, dtype=np.float64)[:, 0]
        if len(t) != len(T):
            raise DatasetError(f"{times_path}: {len(t)} times for the {len(T)} poses of {path}")
        _check_times(times_path, t, [f"line {n}" for n in t_lines])
        return TrajectoryFile(path, "kitti", t, T, None, tuple(where), "times.txt")
    if frame_times is None or len(frame_times) != len(T):
        n = "no" if frame_times is None else len(frame_times)
        raise DatasetError(
            f"{path}: KITTI poses carry no times: {len(T)} poses for {n} dataset frames "
            f"(give exactly one pose per frame, or a times.txt beside the file)"
        )
    t = np.asarray(frame_times, dtype=np.float64).copy()
    return TrajectoryFile(path, "kitti", t, T, None, tuple(where), "frame times")


# --- ROS 2 bags ------------------------------------------------------------------------------


def _stamp(header) -> float:
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def _pose_matrix(pose, bag: Path, where: str) -> Array:
    """geometry_msgs/Pose -> (4, 4); its quaternion within ``QUAT_NORM_TOL`` of unit norm."""
    p, o = pose.position, pose.orientation
    vals = np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w], dtype=np.float64)
    if not np.all(np.isfinite(vals)):
        raise DatasetError(f"{bag}: {where}: pose not finite (NaN or inf)")
    norm = float(np.linalg.norm(vals[3:]))
    if abs(norm - 1.0) > QUAT_NORM_TOL:
        raise DatasetError(
            f"{bag}: {where}: quaternion norm {norm:.6g} is not 1 (tolerance {QUAT_NORM_TOL:g})"
        )
    T = np.eye(4)
    T[:3, :3] = matrix_from_quat_xyzw(vals[3:])
    T[:3, 3] = vals[:3]
    return T


def _bag_connections(reader, bag: Path, topic: str) -> tuple[list, str]:
    """The connections of ``topic`` and their one message type, checked: a known type, and
    (but for a Path) at most ``MAX_BAG_POSES`` messages."""
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        known = ", ".join(sorted({c.topic for c in reader.connections})) or "none"
        raise DatasetError(f"{bag}: no topic {topic!r} (topics: {known})")
    msgtype = conns[0].msgtype
    if msgtype not in BAG_TYPES or any(c.msgtype != msgtype for c in conns):
        raise DatasetError(
            f"{bag}: topic {topic}: type {msgtype} is not supported "
            f"(supported: {', '.join(BAG_TYPES)})"
        )
    count = sum(c.msgcount for c in conns)
    if msgtype != "nav_msgs/msg/Path" and count > MAX_BAG_POSES:
        raise DatasetError(
            f"{bag}: topic {topic}: {count} messages, over the cap of {MAX_BAG_POSES}"
        )
    return conns, msgtype


def _bag_rows(reader, conns: list, msgtype: str, bag: Path, topic: str) -> tuple[list, ...]:
    """(times, poses, covariances or None, where) of the topic's messages; of a Path topic,
    the poses of its last message (the trajectory)."""
    times: list[float] = []
    poses: list[Array] = []
    covs: list[Array | None] = []
    where: list[str] = []
    last = None
    for k, (conn, _, raw) in enumerate(reader.messages(connections=conns), start=1):
        if msgtype == "nav_msgs/msg/Path":
            last = (k, raw, conn)  # only the last Path is the trajectory
            continue
        msg = reader.deserialize(raw, conn.msgtype)
        w = f"topic {topic}: message {k}"
        pose = msg.pose.pose if hasattr(msg.pose, "covariance") else msg.pose
        times.append(_stamp(msg.header))
        poses.append(_pose_matrix(pose, bag, w))
        covs.append(_covariance(msg.pose, bag, w))
        where.append(w)
    if last is not None:
        k, raw, conn = last
        msg = reader.deserialize(raw, conn.msgtype)
        if len(msg.poses) > MAX_BAG_POSES:
            raise DatasetError(
                f"{bag}: topic {topic}: message {k}: {len(msg.poses)} poses, over the "
                f"cap of {MAX_BAG_POSES}"
            )
        for j, ps in enumerate(msg.poses, start=1):
            w = f"topic {topic}: message {k}, pose {j}"
            times.append(_stamp(ps.header))
            poses.append(_pose_matrix(ps.pose, bag, w))
            covs.append(None)
            where.append(w)
    return times, poses, covs, where


def read_bag_trajectory(bag: Path, topic: str) -> TrajectoryFile:
    """The poses of one topic of a ROS 2 bag folder (see the module doc for the types)."""
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import ReaderError
    from rosbags.typesys import Stores, get_typestore

    bag = Path(bag)
    if bag.is_file() and bag.suffix in (".mcap", ".db3"):
        bag = bag.parent
    if not (bag / "metadata.yaml").is_file():
        raise DatasetError(f"{bag}: not a ROS 2 bag folder (no metadata.yaml)")
    try:
        with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            conns, msgtype = _bag_connections(reader, bag, topic)
            times, poses, covs, where = _bag_rows(reader, conns, msgtype, bag, topic)
    except DatasetError:
        raise
    except (AnyReaderError, ReaderError, OSError, KeyError, ValueError, TypeError) as err:
        raise DatasetError(f"{bag}: cannot read the bag: {err}") from None
    if not poses:
        raise DatasetError(f"{bag}: topic {topic}: no poses")
    t = np.asarray(times, dtype=np.float64)
    if not np.all(np.isfinite(t)):
        raise DatasetError(f"{bag}: {where[int(np.flatnonzero(~np.isfinite(t))[0])]}: bad stamp")
    _check_times(bag, t, where)
    given = [c is not None for c in covs]
    cov = None
    if any(given):
        if not all(given):
            k = given.index(False)
            raise DatasetError(
                f"{bag}: {where[k]}: no pose covariance (all zero) where other messages give one"
            )
        cov = np.stack(covs)  # type: ignore[arg-type]
    return TrajectoryFile(bag, "bag", t, np.stack(poses), cov, tuple(where), "stamps", topic)


def _covariance(pose_msg, bag: Path, where: str) -> Array | None:
    """The 6x6 covariance of a PoseWithCovariance (None: the message type has none, or it is
    all zero); finite and with a positive planar (x, y, yaw) block, else a DatasetError."""
    if not hasattr(pose_msg, "covariance"):
        return None
    c = np.asarray(pose_msg.covariance, dtype=np.float64)
    if c.size != 36:
        raise DatasetError(f"{bag}: {where}: covariance has {c.size} values, not 36")
    c = c.reshape(6, 6)
    if not np.all(np.isfinite(c)):
        raise DatasetError(f"{bag}: {where}: covariance not finite (NaN or inf)")
    if not c.any():
        return None
    P = c[np.ix_(PLANAR_COV_INDEX, PLANAR_COV_INDEX)]
    if np.any(np.linalg.eigvalsh(0.5 * (P + P.T)) <= 0.0):
        raise DatasetError(
            f"{bag}: {where}: the covariance's x, y, yaw block is not positive definite"
        )
    return c


def read_trajectory(
    path: Path, format: str = "auto", topic: str | None = None, frame_times: Array | None = None
) -> TrajectoryFile:
    """Read a trajectory in ``format`` (``auto``: ``sniff_format``); a bag needs ``topic``;
    ``frame_times`` times a KITTI file without a ``times.txt`` beside it."""
    if format not in FORMATS:
        raise DatasetError(f"{path}: unknown format {format!r} (known: {', '.join(FORMATS)})")
    fmt = sniff_format(path) if format == "auto" and topic is None else format
    if topic is not None and fmt in ("auto", "bag"):
        return read_bag_trajectory(Path(path), topic)
    if fmt == "bag":
        raise DatasetError(f"{path}: a ROS 2 bag needs a topic (BAG:/topic)")
    if topic is not None:
        raise DatasetError(f"{path}: a topic ({topic}) is only read from a ROS 2 bag")
    if fmt == "tum":
        return read_tum_trajectory(Path(path))
    return read_kitti_trajectory(Path(path), frame_times)


# --- maps ------------------------------------------------------------------------------------


def read_landmark_map(path: Path) -> LandmarkMap:
    """A map CSV (see the module doc) -> positions (M, 2) and covariances (M, 2, 2) or None;
    each covariance positive semi-definite."""
    path = Path(path)
    lines = _text(path).splitlines()
    header = tuple(c.strip() for c in lines[0].split(",")) if lines else ()
    if header not in MAP_COLUMNS:
        raise DatasetError(
            f"{path}: line 1: header {','.join(header) or '(empty)'}: expected one of "
            + "; ".join(",".join(c) for c in MAP_COLUMNS)
        )
    body = "\n" * 1 + "\n".join(lines[1:])  # keep the line numbers
    try:
        rows, nums = _rows(path, body, len(header))
    except DatasetError as err:
        if "no poses" not in str(err):
            raise
        return LandmarkMap(path, np.zeros((0, 2)), None)
    a = np.asarray(rows, dtype=np.float64)
    xy = a[:, :2].copy()
    if "cxx" not in header:
        return LandmarkMap(path, xy, None)
    i = header.index("cxx")
    cxx, cxy, cyy = a[:, i], a[:, i + 1], a[:, i + 2]
    bad = np.flatnonzero((cxx < 0) | (cyy < 0) | (cxx * cyy - cxy**2 < 0))
    if len(bad):
        raise DatasetError(
            f"{path}: line {nums[int(bad[0])]}: covariance cxx, cxy, cyy is not positive "
            "semi-definite"
        )
    cov = np.stack([np.stack([cxx, cxy], -1), np.stack([cxy, cyy], -1)], -2)
    return LandmarkMap(path, xy, cov)
