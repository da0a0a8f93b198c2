"""The text tables of a dataset: KITTI poses, TUM trajectories, calib, times, and CSV streams.

Floats are written with ``repr`` (the shortest string that reads back to the same double), so a
write-read round trip is exact. Readers raise ``DatasetError`` naming the file and the line, and
check what they read (datasets/validate.py): a regular file of at most ``MAX_TABLE_BYTES`` in
UTF-8; finite numbers (NaN only where a column says it means "not measured"); times strictly
increasing; rotations orthonormal and quaternions of unit norm within the stated tolerances;
ranges positive and covariances positive semi-definite.

- KITTI odometry (Geiger et al. 2012, devkit ``readme.txt``): ``poses.txt`` one row-major 3x4
  matrix per line; ``times.txt`` one time [s] per line; ``calib.txt`` ``KEY: v1 v2 ...`` lines.
- TUM RGB-D (Sturm et al. 2012, "A benchmark for the evaluation of RGB-D SLAM systems"):
  ``timestamp tx ty tz qx qy qz qw``, Hamilton quaternion with the scalar last.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from . import validate
from .errors import DatasetError
from .records import OdometryStep, RangeBearing

Array = NDArray[np.float64]

ODOMETRY_COLUMNS = ("t_s", "dt_s", "distance_m")
IMU_COLUMNS = ("t_s", "yaw_rad", "roll_rad", "pitch_rad")
OBSERVATION_COLUMNS = (
    "frame",
    "source",
    "t_s",
    "range_m",
    "bearing_rad",
    "cov_rr_m2",
    "cov_rb_m_rad",
    "cov_bb_rad2",
)
OBSERVATION_SOURCES = ("extracted", "ideal")
# the truth stream's ids, one row per observations.csv row, in the same order
OBSERVATION_ID_COLUMNS = ("frame", "source", "landmark_id")


def _f(x: float) -> str:
    return repr(float(x))


def read_text(path: Path) -> str:
    """The file's text; a missing, unreadable, non-regular, oversized (``MAX_TABLE_BYTES``) or
    non-UTF-8 file is a DatasetError naming it."""
    return validate.read_text_file(path, validate.MAX_TABLE_BYTES)


# --- rotations -------------------------------------------------------------------------------


def quat_xyzw_from_matrix(R: Array) -> Array:
    """(..., 3, 3) rotation -> (..., 4) quaternion (qx, qy, qz, qw), qw >= 0.

    Shepperd (1978), "Quaternion from rotation matrix", J. Guidance Control 1(3): the largest of
    the four |q_i| from the diagonal, the other three from sums and differences of the
    off-diagonal terms divided by it, so no component is taken from a cancelling difference
    (small rotations keep their full precision)."""
    R = np.asarray(R, dtype=np.float64)
    shape = R.shape[:-2]
    R = R.reshape(-1, 3, 3)
    m00, m11, m22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    d = np.stack(
        [
            1.0 + m00 - m11 - m22,
            1.0 - m00 + m11 - m22,
            1.0 - m00 - m11 + m22,
            1.0 + m00 + m11 + m22,
        ],
        axis=-1,
    )
    k = np.argmax(d, axis=-1)
    s21, s02, s10 = R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]
    a01, a02, a12 = R[:, 0, 1] + R[:, 1, 0], R[:, 0, 2] + R[:, 2, 0], R[:, 1, 2] + R[:, 2, 1]
    rows = {  # 4 q_k q_i for i = x, y, z, w, given the largest component k
        0: (d[:, 0], a01, a02, s21),
        1: (a01, d[:, 1], a12, s02),
        2: (a02, a12, d[:, 2], s10),
        3: (s21, s02, s10, d[:, 3]),
    }
    q = np.zeros((len(R), 4))
    for kk, terms in rows.items():
        sel = k == kk
        if sel.any():
            qk = 0.5 * np.sqrt(np.maximum(d[sel, kk], 0.0))
            q[sel] = np.stack([t[sel] for t in terms], axis=-1) / (4.0 * qk[:, None])
    q *= np.where(q[:, 3:4] < 0.0, -1.0, 1.0)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return q.reshape(*shape, 4)


def matrix_from_quat_xyzw(q: Array) -> Array:
    """(..., 4) quaternion (qx, qy, qz, qw), normalised first -> (..., 3, 3) rotation."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


# --- KITTI -----------------------------------------------------------------------------------


def kitti_poses_text(poses: Array) -> str:
    """(N, 4, 4) poses -> KITTI ``poses.txt``: the top 3x4 block, row-major, per line."""
    return "".join(" ".join(_f(v) for v in T[:3, :4].ravel()) + "\n" for T in poses)


KITTI_POSE_FIELDS = tuple(f"{'r' if c < 3 else 't'}{r}{c}" for r in range(3) for c in range(4))


def read_kitti_poses(path: Path) -> Array:
    """KITTI ``poses.txt`` -> (N, 4, 4). DatasetError naming the line of a non-finite entry or
    a rotation that is not orthonormal (``validate.ORTHONORMAL_TOL``)."""
    lines, rows = validate.number_rows(path, read_text(path), 12)
    validate.finite(path, lines, rows, KITTI_POSE_FIELDS)
    T = np.tile(np.eye(4), (len(rows), 1, 1))
    T[:, :3, :4] = rows.reshape(-1, 3, 4)
    validate.rotations(path, lines, T[:, :3, :3])
    return T


def times_text(times: Array) -> str:
    return "".join(_f(t) + "\n" for t in times)


def read_times(path: Path) -> Array:
    """KITTI ``times.txt`` -> (N,) [s]: finite, non-negative, strictly increasing (DatasetError
    naming the line otherwise)."""
    lines, rows = validate.number_rows(path, read_text(path), 1)
    t = rows[:, 0].copy()
    validate.finite(path, lines, rows, ("time",))
    validate.non_negative(path, lines, t, "time")
    validate.increasing(path, lines, t)
    return t


def calib_text(entries: dict[str, Array]) -> str:
    """``KEY: v1 v2 ...`` lines; (4, 4) transforms are written as their top 3x4 block."""
    out = []
    for key, value in entries.items():
        v = np.asarray(value, dtype=np.float64)
        if v.shape == (4, 4):
            v = v[:3, :4]
        out.append(f"{key}: " + " ".join(_f(x) for x in v.ravel()) + "\n")
    return "".join(out)


def read_calib(path: Path) -> dict[str, Array]:
    """KITTI ``calib.txt`` -> {key: flat values}; ``calib_time`` lines are skipped."""
    entries = {}
    for n, line in enumerate(read_text(path).splitlines(), start=1):
        if not line.strip() or line.startswith("calib_time"):
            continue
        key, sep, rest = line.partition(":")
        if not sep:
            raise DatasetError(f"{path}: line {n}: expected 'KEY: values'")
        try:
            values = np.array([float(v) for v in rest.split()], dtype=np.float64)
        except ValueError:
            raise DatasetError(f"{path}: line {n}: not numbers after {key[:40]!r}") from None
        if not np.isfinite(values).all():
            raise DatasetError(f"{path}: line {n}: {key.strip()[:40]} holds a non-finite number")
        entries[key.strip()] = values
    return entries


def se3_from_3x4(values: Array, path: Path, key: str) -> Array:
    """A calib.txt transform (12 finite numbers, a rotation within ``ORTHONORMAL_TOL``) as
    (4, 4); DatasetError naming the file and the key otherwise."""
    if np.asarray(values).size != 12:
        raise DatasetError(f"{path}: {key} must have 12 numbers, got {np.asarray(values).size}")
    T = np.eye(4)
    T[:3, :4] = np.asarray(values, dtype=np.float64).reshape(3, 4)
    if not np.isfinite(T).all():
        raise DatasetError(f"{path}: {key} holds a non-finite number")
    try:
        validate.rotations(path, [0], T[:3, :3])
    except DatasetError as err:
        raise DatasetError(str(err).replace("line 0:", f"{key}:")) from None
    return T


# calib.txt as the KITTI odometry devkit defines it: ``P0``-``P3`` the 3x4 projections of the
# rectified cameras (points in camera-0 coordinates -> pixels), ``Tr`` the velodyne -> camera-0
# transform T_cam0_velo, so that camera-0 poses C (poses.txt) give velodyne poses
# Tr^-1 C Tr. Our folders have no camera: the LIDAR *is* camera 0, so ``Tr`` is the identity,
# poses.txt holds the LIDAR poses under either reading, and P0-P3 are a nominal stereo pair in
# the devkit's form P_i = K [I | t_i] (focal length 700 px, principal point (620, 188) px of a
# 1241 x 376 image, baseline 0.54 m; P2, P3 equal P0, P1), present because KITTI readers
# require them. Nothing is rendered for them: do not project with them. The LIDAR's mount on
# the rover, T_base_lidar, has its own key, ``Tr_base_lidar``. (Folders written before this
# layout have one line, ``Tr``, holding the mount: ``calib_mount`` reads both.)
NOMINAL_FOCAL_PX = 700.0
NOMINAL_PRINCIPAL_PX = (620.0, 188.0)
NOMINAL_BASELINE_M = 0.54
MOUNT_KEY = "Tr_base_lidar"


def nominal_projections() -> dict[str, Array]:
    """P0-P3: the nominal stereo pair above, each (3, 4)."""
    f, (cx, cy), b = NOMINAL_FOCAL_PX, NOMINAL_PRINCIPAL_PX, NOMINAL_BASELINE_M
    K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    left = K @ np.hstack([np.eye(3), np.zeros((3, 1))])
    right = K @ np.hstack([np.eye(3), np.array([[-b], [0.0], [0.0]])])
    return {"P0": left, "P1": right, "P2": left.copy(), "P3": right.copy()}


def kitti_calib_text(T_base_lidar: Array) -> str:
    """A roverslam folder's calib.txt: P0-P3 (nominal), ``Tr`` the identity (the LIDAR is
    camera 0), ``Tr_base_lidar`` the mount."""
    return calib_text(nominal_projections() | {"Tr": np.eye(4), MOUNT_KEY: T_base_lidar})


def calib_mount(calib: dict[str, Array], path: Path, legacy_tr: bool = True) -> Array | None:
    """T_base_lidar from a calib.txt's entries: ``Tr_base_lidar``; without it, with
    ``legacy_tr``, the ``Tr`` of a roverslam folder written before P0-P3 (which held the
    mount); else ``None``."""
    if MOUNT_KEY in calib:
        return se3_from_3x4(calib[MOUNT_KEY], path, MOUNT_KEY)
    if legacy_tr and "Tr" in calib:
        return se3_from_3x4(calib["Tr"], path, "Tr")
    return None


# --- TUM -------------------------------------------------------------------------------------


def tum_text(times: Array, poses: Array) -> str:
    """``timestamp tx ty tz qx qy qz qw`` per pose, with a header comment."""
    q = quat_xyzw_from_matrix(poses[:, :3, :3])
    lines = ["# timestamp tx ty tz qx qy qz qw\n"]
    for t, T, qi in zip(times, poses, q, strict=True):
        lines.append(" ".join(_f(v) for v in (t, *T[:3, 3], *qi)) + "\n")
    return "".join(lines)


TUM_FIELDS = ("timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw")


def read_tum(path: Path) -> tuple[Array, Array]:
    """TUM file -> times (N,) [s], poses (N, 4, 4). DatasetError naming the line of a
    non-finite number, a time not after the previous one, or a quaternion whose norm is not 1
    within ``validate.QUATERNION_NORM_TOL`` (what passes is normalised)."""
    lines, rows = validate.number_rows(path, read_text(path), 8)
    validate.finite(path, lines, rows, TUM_FIELDS)
    validate.unit_quaternions(path, lines, rows[:, 4:8])
    validate.increasing(path, lines, rows[:, 0], "timestamp")
    T = np.tile(np.eye(4), (len(rows), 1, 1))
    T[:, :3, :3] = matrix_from_quat_xyzw(rows[:, 4:8]) if len(rows) else T[:, :3, :3]
    T[:, :3, 3] = rows[:, 1:4]
    return rows[:, 0].copy(), T


# --- CSV streams -----------------------------------------------------------------------------


def _csv_rows(path: Path, columns: tuple[str, ...]) -> list[tuple[int, list[str]]]:
    """(line number, fields) of each non-empty row after the header."""
    lines = read_text(path).splitlines()
    if not lines or tuple(lines[0].split(",")) != columns:
        raise DatasetError(f"{path}: expected header {','.join(columns)}")
    rows = []
    for n, line in enumerate(lines[1:], start=2):
        if not line:
            continue
        row = line.split(",")
        if len(row) != len(columns):
            raise DatasetError(f"{path}: line {n}: expected {len(columns)} fields, got {len(row)}")
        rows.append((n, row))
    return rows


def _csv_numbers(path: Path, rows: list[tuple[int, list[str]]], width: int) -> Array:
    """(N, width) floats of ``rows``; DatasetError naming the line of a field that is not."""
    out = np.empty((len(rows), width), dtype=np.float64)
    for k, (n, row) in enumerate(rows):
        try:
            out[k] = [float(v) for v in row]
        except ValueError:
            raise DatasetError(f"{path}: line {n}: not numbers") from None
    return out


def odometry_csv(steps: tuple[OdometryStep, ...]) -> str:
    """Wheel odometry: sample end time [s], period [s], distance [m] (blind to slip)."""
    buf = io.StringIO()
    buf.write(",".join(ODOMETRY_COLUMNS) + "\n")
    for s in steps:
        buf.write(f"{_f(s.t)},{_f(s.dt)},{_f(s.distance)}\n")
    return buf.getvalue()


def imu_csv(steps: tuple[OdometryStep, ...]) -> str:
    """IMU yaw, roll and pitch [rad] at each odometry sample's end time [s] (nan: not
    measured)."""
    buf = io.StringIO()
    buf.write(",".join(IMU_COLUMNS) + "\n")
    for s in steps:
        buf.write(f"{_f(s.t)},{_f(s.yaw)},{_f(s.roll)},{_f(s.pitch)}\n")
    return buf.getvalue()


def read_odometry(odometry_path: Path, imu_path: Path) -> tuple[OdometryStep, ...]:
    """Join ``odometry.csv`` and ``imu.csv`` row by row into OdometryStep records.

    DatasetError naming the file and line of a non-finite number (roll and pitch may be NaN:
    not measured; never infinite), a negative ``dt_s``, a time not after the previous row's,
    or an IMU time that differs from the odometry's."""
    odo_rows = _csv_rows(odometry_path, ODOMETRY_COLUMNS)
    imu_rows = _csv_rows(imu_path, IMU_COLUMNS)
    if len(odo_rows) != len(imu_rows):
        raise DatasetError(
            f"{imu_path}: {len(imu_rows)} rows but {odometry_path} has {len(odo_rows)}"
        )
    odo = _csv_numbers(odometry_path, odo_rows, len(ODOMETRY_COLUMNS))
    imu = _csv_numbers(imu_path, imu_rows, len(IMU_COLUMNS))
    odo_lines, imu_lines = [n for n, _ in odo_rows], [n for n, _ in imu_rows]
    validate.finite(odometry_path, odo_lines, odo, ODOMETRY_COLUMNS)
    validate.non_negative(odometry_path, odo_lines, odo[:, 1], "dt_s")
    validate.increasing(odometry_path, odo_lines, odo[:, 0], "t_s")
    validate.finite(imu_path, imu_lines, imu[:, :2], IMU_COLUMNS[:2])
    tilt = imu[:, 2:4]
    validate.finite(imu_path, imu_lines, np.where(np.isnan(tilt), 0.0, tilt), IMU_COLUMNS[2:])
    mismatch = np.flatnonzero(odo[:, 0] != imu[:, 0])
    if len(mismatch):
        k = int(mismatch[0])
        raise DatasetError(
            f"{imu_path}: line {imu_lines[k]}: time {imu[k, 0]!r} != odometry time {odo[k, 0]!r}"
        )
    return tuple(
        OdometryStep(t=t, dt=dt, distance=d, yaw=yaw, roll=roll, pitch=pitch)
        for (t, dt, d), (_, yaw, roll, pitch) in zip(odo.tolist(), imu.tolist(), strict=True)
    )


def observation_row(frame: int, source: str, z: RangeBearing) -> str:
    c = np.asarray(z.covariance, dtype=np.float64)
    vals = (z.t, z.range, z.bearing, c[0, 0], c[0, 1], c[1, 1])
    return f"{frame},{source}," + ",".join(_f(v) for v in vals) + "\n"


def observations_csv(rows: list[tuple[int, str, RangeBearing]]) -> str:
    """Range/bearing observations: frame index, source (extracted|ideal), covariance terms."""
    return ",".join(OBSERVATION_COLUMNS) + "\n" + "".join(observation_row(*r) for r in rows)


SLIP_COLUMNS = ("t_s", "slip")


def slip_csv(times: Array, slip: Array) -> str:
    """The truth stream's mean wheel slip per frame (nan: not driving)."""
    body = "".join(f"{_f(t)},{_f(v)}\n" for t, v in zip(times, slip, strict=True))
    return ",".join(SLIP_COLUMNS) + "\n" + body


def read_slip(path: Path, n_frames: int) -> Array:
    """``slip.csv`` -> (n_frames,) slip per frame."""
    rows = _csv_rows(path, SLIP_COLUMNS)
    if len(rows) != n_frames:
        raise DatasetError(f"{path}: {len(rows)} rows for {n_frames} frames")
    values = _csv_numbers(path, rows, len(SLIP_COLUMNS))
    lines = [n for n, _ in rows]
    validate.finite(path, lines, values[:, :1], SLIP_COLUMNS[:1])
    slip = values[:, 1]  # NaN: not driving forward; never infinite
    validate.finite(path, lines, np.where(np.isnan(slip), 0.0, slip), SLIP_COLUMNS[1:])
    return slip.copy()


def observation_ids_csv(rows: list[tuple[int, str, int | None]]) -> str:
    """The truth stream's rock id of each observation (empty: clutter), row by row with
    ``observations.csv``."""
    body = "".join(f"{f},{s},{'' if i is None else int(i)}\n" for f, s, i in rows)
    return ",".join(OBSERVATION_ID_COLUMNS) + "\n" + body


def read_observation_ids(path: Path, n_frames: int) -> list[dict[str, list[int | None]]]:
    """``observation_ids.csv`` -> per frame {"extracted": [...], "ideal": [...]}."""
    out: list[dict[str, list[int | None]]] = [
        {s: [] for s in OBSERVATION_SOURCES} for _ in range(n_frames)
    ]
    for n, row in _csv_rows(path, OBSERVATION_ID_COLUMNS):
        try:
            frame, source, lid = int(row[0]), row[1], (int(row[2]) if row[2] else None)
        except ValueError:
            raise DatasetError(f"{path}: line {n}: malformed row") from None
        if not 0 <= frame < n_frames or source not in OBSERVATION_SOURCES:
            raise DatasetError(f"{path}: line {n}: bad frame {frame} or source {source!r}")
        out[frame][source].append(lid)
    return out


def read_observations(path: Path, n_frames: int) -> list[dict[str, list[RangeBearing]]]:
    """``observations.csv`` -> per frame {"extracted": [...], "ideal": [...]}, in file order.

    DatasetError naming the line of a bad frame index or source, a non-finite time, range or
    bearing, a range not above 0, or a covariance that is not finite and positive
    semi-definite."""
    out: list[dict[str, list[RangeBearing]]] = [
        {s: [] for s in OBSERVATION_SOURCES} for _ in range(n_frames)
    ]
    rows = _csv_rows(path, OBSERVATION_COLUMNS)
    lines = [n for n, _ in rows]
    keys = []
    for n, row in rows:
        try:
            frame, source = int(row[0]), row[1]
        except ValueError:
            raise DatasetError(f"{path}: line {n}: malformed row") from None
        if not 0 <= frame < n_frames or source not in OBSERVATION_SOURCES:
            raise DatasetError(f"{path}: line {n}: bad frame {frame} or source {source[:20]!r}")
        keys.append((frame, source))
    v = _csv_numbers(path, [(n, row[2:]) for n, row in rows], 6)
    validate.finite(path, lines, v[:, :3], OBSERVATION_COLUMNS[2:5])
    validate.positive(path, lines, v[:, 1], "range_m")
    validate.covariances_2x2(path, lines, v[:, 3], v[:, 4], v[:, 5])
    for (frame, source), (t, r, b, crr, crb, cbb) in zip(keys, v.tolist(), strict=True):
        cov = np.array([[crr, crb], [crb, cbb]])
        out[frame][source].append(RangeBearing(t, r, b, cov))
    return out


def partition_odometry(
    steps: tuple[OdometryStep, ...], frame_times: Array
) -> list[tuple[OdometryStep, ...]]:
    """Split the proprioception stream per frame: frame k gets the samples in (t_{k-1}, t_k];
    frame 0 gets every sample up to t_0."""
    t = np.array([s.t for s in steps], dtype=np.float64)
    edges = np.searchsorted(t, np.asarray(frame_times, dtype=np.float64), side="right")
    starts = np.concatenate([[0], edges[:-1]]) if len(edges) else edges
    return [tuple(steps[a:b]) for a, b in zip(starts, edges, strict=True)]
