"""The roverslam dataset folder: a layout a user can read without our code.

    scenario.yaml          the resolved, validated scenario (datasets/config.py)
    manifest.json          format version, package versions, root seed, config hash, and the
                           size and SHA-256 of every other file; ``complete`` is false while
                           ``generate`` runs; ``point_files`` false for a folder written
                           without the three point files below (no scans, no point labels:
                           what a Monte Carlo sweep that only reads observations needs)
    velodyne/NNNNNN.bin    KITTI scans: float32 x, y, z [m], intensity, LIDAR frame
    labels/NNNNNN.label    truth: SemanticKITTI labels, 72 ground, 99 rock | rock id << 16
    rings/NNNNNN.bin       per point uint16 beam index, float32 firing time after the scan [s]
    poses.txt              KITTI 3x4 LIDAR poses T_lidar0_lidar(k), relative to the first scan
    calib.txt              KITTI devkit keys, the LIDAR as camera 0: ``P0:``-``P3:`` a nominal
                           stereo pair (no camera is simulated), ``Tr:`` the identity (so
                           poses.txt are the LIDAR poses to every KITTI reader), and
                           ``Tr_base_lidar:`` the mount T_base_lidar (3x4); see datasets/tables.py
    times.txt              scan times [s], one per frame
    groundtruth.tum        true T_world_base at the scan times, TUM format, seconds
    odometry.csv, imu.csv  wheel odometry (t, dt, distance) and IMU yaw, roll, pitch, every
                           sample (the first, dt = 0 at t = 0, is the IMU's reference reading)
    landmarks.csv          true rock centres and radii (datasets/site_io.py)
    observations.csv       extracted and ideal range/bearing with covariances, per frame
    observation_ids.csv    truth: the rock id of each observations.csv row (empty: clutter)
    slip.csv               truth: the wheels' mean longitudinal slip per frame (Eq. 5)
    README.md              the dataset card (datasets/card.py)

Writing is crash-safe: each file goes to a temporary name and is renamed when complete
(``io.atomic_write_bytes``); a frame is done when its marker ``.partial/NNNNNN.json`` (its
observations, their true ids and its point count) lands, after its point files. The truth
stream (labels, observation_ids.csv, groundtruth.tum, landmarks.csv) is read into
``FrameTruth`` and the dataset's truth properties, never into what an estimator reads. A run
started again on the same scenario and seed resumes at the missing frames and ends with the
same bytes as an uninterrupted run: nothing written depends on the wall clock or on the order
frames finish in.
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from . import tables, validate
from .config import Scenario, dump_yaml
from .dataset import Frame
from .errors import DatasetError
from .geometry import invert
from .io import (
    Marker,
    atomic_write_bytes,
    clear_output,
    foreign_entries,
    inspect_output,
    names_of,
    path_inside,
    prepare_output,
)
from .records import FrameTruth, Landmark, OdometryStep, RangeBearing, Scan, Trajectory
from .scan_io import labels_bytes, rings_bytes, velodyne_bytes
from .site_io import landmarks_csv

log = logging.getLogger(__name__)
FORMAT_NAME = "roverslam-dataset"
FORMAT_VERSION = "2.0"  # 2.0: the truth stream apart (observation_ids.csv), IMU roll/pitch
MANIFEST = "manifest.json"
PARTIAL = ".partial"
FRAME_DIRS = {"velodyne": ".bin", "labels": ".label", "rings": ".bin"}
OPTIONAL_FILES = ("slip.csv",)  # written always; read when listed (2.0 folders made before it)
TEXT_FILES = (
    "scenario.yaml",
    "poses.txt",
    "calib.txt",
    "times.txt",
    "groundtruth.tum",
    "odometry.csv",
    "imu.csv",
    "landmarks.csv",
    "observations.csv",
    "observation_ids.csv",
    "slip.csv",
    "README.md",
)
_NNNNNN = "[0-9]" * 6
# what a dataset folder holds: all ``DatasetWriter`` writes, and all ``--force`` may remove
DATASET_ENTRIES = (
    MANIFEST,
    *TEXT_FILES,
    *(p for d, ext in FRAME_DIRS.items() for p in (f"{d}/", f"{d}/{_NNNNNN}{ext}")),
    f"{PARTIAL}/",
    f"{PARTIAL}/{_NNNNNN}.json",
)
PARTIAL_ENTRIES = (f"{_NNNNNN}.json",)


def _is_our_manifest(data: bytes) -> bool:
    head = json.loads(data)
    return isinstance(head, dict) and head.get("format") == FORMAT_NAME


DATASET_MARKER = Marker(MANIFEST, _is_our_manifest)  # proves roverslam wrote the folder

# Every installed package that shapes what a dataset or a result holds, its version recorded in
# each manifest: the arrays (numpy, scipy), the ray casting (open3d), the meshes (trimesh), the
# terramechanics kernels (numba), the config (pydantic, pyyaml), the rosbag export (rosbags),
# and the estimators whose output the bench writes beside it (gtsam, kiss-icp).
DEPENDENCIES = (
    "numpy",
    "scipy",
    "open3d",
    "trimesh",
    "numba",
    "pydantic",
    "pyyaml",
    "rosbags",
    "gtsam",
    "kiss-icp",
)


def frame_name(index: int) -> str:
    return f"{index:06d}"


def frame_files(index: int) -> list[str]:
    """Relative paths of frame ``index``'s point files."""
    return [f"{d}/{frame_name(index)}{ext}" for d, ext in FRAME_DIRS.items()]


def versions() -> dict[str, str]:
    """Installed versions of roverslam and the libraries that shape its output."""
    out = {}
    for pkg in ("roverslam", *DEPENDENCIES):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing") from None
    except OSError as err:
        raise DatasetError(f"{path}: cannot read: {err.strerror}") from None
    return h.hexdigest()


def _rb_list(zs: Iterable[RangeBearing]) -> list[list[Any]]:
    return [
        [
            float(z.t),
            float(z.range),
            float(z.bearing),
            *np.asarray(z.covariance, np.float64).ravel().tolist(),
        ]
        for z in zs
    ]


def _rb_tuple(rows: list[list[Any]]) -> tuple[RangeBearing, ...]:
    return tuple(
        RangeBearing(r[0], r[1], r[2], np.array(r[3:7], dtype=np.float64).reshape(2, 2))
        for r in rows
    )


class DatasetWriter:
    """Writes a dataset folder frame by frame, resumable after a crash.

    ``begin()`` returns the frames already on disk from an interrupted run of the same scenario
    and seed; ``write_frame`` stores one frame atomically; ``finish`` writes the streams, the
    card and the manifest. An existing dataset is never overwritten unless ``force``, and
    ``force`` removes only what a dataset folder of ours holds (see ``begin``).
    ``point_files`` False writes no velodyne/labels/rings files (the manifest says so).
    """

    def __init__(
        self,
        out: Path,
        scenario: Scenario,
        *,
        seed: int,
        mount: np.ndarray,
        force: bool = False,
        point_files: bool = True,
    ) -> None:
        self.out = Path(out)
        self.scenario = scenario
        self.seed = int(seed)
        self.mount = np.asarray(mount, dtype=np.float64)
        self.force = force
        self.point_files = bool(point_files)
        self._points: dict[int, int | None] = {}  # points per scan, per frame
        self._observations: dict[int, tuple[tuple[RangeBearing, ...], ...]] = {}
        self._ids: dict[int, tuple[tuple[int | None, ...], ...]] = {}  # truth, per frame
        self._slip: dict[int, float] = {}  # truth, per frame

    # -- set-up and resume ---------------------------------------------------------------

    def _head(self, complete: bool) -> dict[str, Any]:
        return {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "complete": complete,
            "versions": versions(),
            "seed": self.seed,
            "config_hash": self.scenario.digest(),
            "scenario": self.scenario.name,
            "point_files": self.point_files,
        }

    def begin(self) -> set[int]:
        """Prepare the folder; returns the indices of frames an interrupted run already wrote.

        Resumes an unfinished dataset of the same scenario, seed and mode. ``force`` replaces
        a dataset folder roverslam wrote (``DATASET_MARKER``), removing only its own entries
        (``DATASET_ENTRIES``); a folder holding anything else is refused, naming it, with
        nothing removed (``io.prepare_output``). Symbolic links in the folder are refused."""
        out = self.out
        entries = inspect_output(out)
        done: set[int] = set()
        if entries and self.force:
            prepare_output(out, force=True, ours=DATASET_ENTRIES, marker=DATASET_MARKER)
        elif entries:
            done = self._resume(entries)
        try:
            out.mkdir(parents=True, exist_ok=True)
            for d in (*(FRAME_DIRS if self.point_files else ()), PARTIAL):
                (out / d).mkdir(exist_ok=True)
        except OSError as err:
            raise DatasetError(f"{out}: cannot create folder: {err.strerror or err}") from None
        atomic_write_bytes(out / "scenario.yaml", dump_yaml(self.scenario).encode())
        atomic_write_bytes(out / MANIFEST, _json(self._head(complete=False)))
        return done

    def _resume(self, entries: list[tuple[str, bool]]) -> set[int]:
        """The frames done in a non-empty ``out`` without ``force``: an unfinished dataset of
        this run resumes; anything else is refused (``--force`` advised only where it would
        replace the folder)."""
        out = self.out
        old = self._read_head()
        foreign = foreign_entries(entries, DATASET_ENTRIES)
        if old is None:
            names = foreign or [r + ("/" if d else "") for r, d in entries if "/" not in r]
            raise DatasetError(
                f"{out}: holds files roverslam did not write ({names_of(names)}); choose a new or "
                "empty folder"
            )
        resumable = (
            not old.get("complete")
            and old.get("config_hash") == self.scenario.digest()
            and old.get("seed") == self.seed
            and old.get("format_version") == FORMAT_VERSION
        )
        if resumable and old.get("point_files", True) != self.point_files:
            with_ = "with" if old.get("point_files", True) else "without"
            raise DatasetError(
                f"{out}: holds an unfinished dataset started {with_} point files; resume it "
                "the same way (or use --force to start over)"
            )
        if resumable:
            return self._done_frames()  # other files in the folder are left as they are
        if foreign:
            raise DatasetError(
                f"{out}: holds a dataset and files roverslam did not write ({names_of(foreign)}); "
                "move them away or choose another folder"
            )
        if old.get("complete"):
            raise DatasetError(f"{out}: a dataset exists already (use --force to overwrite)")
        raise DatasetError(
            f"{out}: holds an unfinished dataset of another scenario or seed "
            "(use --force to start over)"
        )

    def _read_head(self) -> dict[str, Any] | None:
        path = self.out / MANIFEST
        try:
            head = json.loads(path.read_text())
        except (OSError, ValueError):
            return None
        return head if isinstance(head, dict) and head.get("format") == FORMAT_NAME else None

    def _done_frames(self) -> set[int]:
        done = set()
        for marker in sorted((self.out / PARTIAL).glob("*.json")):
            rec = read_marker(marker)
            if rec is None:
                continue  # a marker is renamed into place complete; anything else is redone
            index = rec["index"]
            files = frame_files(index) if self.point_files else []
            if all((self.out / f).is_file() for f in files):
                points = rec.get("points")  # markers of older runs: from the scan's size
                if points is None and files:
                    points = (self.out / files[0]).stat().st_size // 16
                self._points[index] = points
                self._observations[index] = (
                    _rb_tuple(rec["observations"]),
                    _rb_tuple(rec["ideal_observations"]),
                )
                self._ids[index] = (
                    tuple(rec["observation_ids"]),
                    tuple(rec["ideal_observation_ids"]),
                )
                slip = rec.get("slip")
                self._slip[index] = float("nan") if slip is None else float(slip)
                done.add(index)
        return done

    # -- frames --------------------------------------------------------------------------

    def write_frame(self, frame: Frame, truth: FrameTruth) -> None:
        """Write one frame's files (``write_frame_files``) and record its observations."""
        write_frame_files(self.out, frame, truth, point_files=self.point_files)
        self.record(frame, truth)

    def record(self, frame: Frame, truth: FrameTruth, points: int | None = None) -> None:
        """Note a frame whose files were written elsewhere (e.g. by a worker process); its
        scan is not needed here (None is fine: then ``points`` is its point count)."""
        _check_ids(self.out, frame, truth)
        i = int(frame.index)
        self._points[i] = len(frame.scan) if frame.scan is not None else points
        self._observations[i] = (tuple(frame.observations), tuple(frame.ideal_observations))
        self._ids[i] = (tuple(truth.observation_ids), tuple(truth.ideal_observation_ids))
        self._slip[i] = float(truth.slip)

    def points_per_scan(self, n: int) -> list[int | None]:
        """Points in each of the first ``n`` frames' scans (None: not known)."""
        return [self._points.get(i) for i in range(n)]

    def observation_counts(self) -> tuple[int, int]:
        """(extracted, ideal) observations over the frames written so far."""
        obs = self._observations.values()
        return sum(len(z[0]) for z in obs), sum(len(z[1]) for z in obs)

    # -- the whole run -------------------------------------------------------------------

    def finish(
        self,
        frame_times: np.ndarray,
        odometry: tuple[OdometryStep, ...],
        truth: Trajectory,
        rocks: tuple[Landmark, ...],
        card: str,
    ) -> dict[str, Any]:
        """Write the streams, the card and the manifest (``complete``); returns the manifest."""
        n = len(frame_times)
        missing = [i for i in range(n) if i not in self._observations]
        if missing:
            raise DatasetError(f"{self.out}: frames {missing[:5]} were never written")
        if len(truth) != n:
            raise DatasetError(f"{self.out}: ground truth has {len(truth)} poses for {n} frames")
        T_wl = truth.poses @ self.mount
        rows = [
            (i, src, z)
            for i in range(n)
            for src, zs in zip(tables.OBSERVATION_SOURCES, self._observations[i], strict=True)
            for z in zs
        ]
        id_rows = [
            (i, src, lid)
            for i in range(n)
            for src, ids in zip(tables.OBSERVATION_SOURCES, self._ids[i], strict=True)
            for lid in ids
        ]
        texts = {
            "poses.txt": tables.kitti_poses_text(invert(T_wl[0]) @ T_wl if n else T_wl),
            "calib.txt": tables.kitti_calib_text(self.mount),
            "times.txt": tables.times_text(frame_times),
            "groundtruth.tum": tables.tum_text(truth.times, truth.poses),
            "odometry.csv": tables.odometry_csv(odometry),
            "imu.csv": tables.imu_csv(odometry),
            "landmarks.csv": landmarks_csv(rocks),
            "observations.csv": tables.observations_csv(rows),
            "observation_ids.csv": tables.observation_ids_csv(id_rows),
            "slip.csv": tables.slip_csv(
                np.asarray(frame_times), np.array([self._slip.get(i, np.nan) for i in range(n)])
            ),
            "README.md": card,
        }
        for name, text in texts.items():
            atomic_write_bytes(self.out / name, text.encode())
        scans = [f for i in range(n) for f in frame_files(i)] if self.point_files else []
        manifest = self._head(complete=True) | {
            "n_frames": n,
            "files": file_table(self.out, [*TEXT_FILES, *scans]),
        }
        atomic_write_bytes(self.out / MANIFEST, _json(manifest))
        left = clear_output(self.out / PARTIAL, PARTIAL_ENTRIES)
        if left:
            log.warning("%s: left in place, not written by roverslam: %s", self.out / PARTIAL, left)
        return manifest


def _check_ids(out: Path, frame: Frame, truth: FrameTruth) -> None:
    if len(truth.observation_ids) != len(frame.observations) or len(
        truth.ideal_observation_ids
    ) != len(frame.ideal_observations):
        raise DatasetError(
            f"{out}: frame {frame.index}: the truth's observation ids do not align with its "
            "observations"
        )


def _id_list(ids: Iterable[int | None]) -> list[int | None]:
    return [None if i is None else int(i) for i in ids]


def write_frame_files(
    out: Path, frame: Frame, truth: FrameTruth, *, point_files: bool = True
) -> None:
    """One frame's scan files (the labels from ``truth``; none when ``point_files`` is False),
    then its marker ``.partial/NNNNNN.json`` (its observations, their true ids and the scan's
    point count), each atomically: a frame is done once its marker exists. Safe to call from
    any process."""
    if point_files and (frame.scan is None or truth.point_labels is None):
        raise DatasetError(f"{out}: frame {frame.index} has no scan (or no labels) to write")
    _check_ids(out, frame, truth)
    if point_files:
        write_scan_files(out, frame.index, frame.scan, truth.point_labels)
    marker = {
        "index": int(frame.index),
        "t": float(frame.t),
        "points": None if frame.scan is None else len(frame.scan),
        "observations": _rb_list(frame.observations),
        "ideal_observations": _rb_list(frame.ideal_observations),
        "observation_ids": _id_list(truth.observation_ids),
        "ideal_observation_ids": _id_list(truth.ideal_observation_ids),
        "slip": None if not np.isfinite(truth.slip) else float(truth.slip),
    }
    atomic_write_bytes(Path(out) / PARTIAL / f"{frame_name(frame.index)}.json", _json(marker))


def write_scan_files(out: Path, index: int, scan: Scan, labels: np.ndarray) -> None:
    """The three point files of one frame (``labels``: the truth's, per point), each written
    atomically."""
    where = f"{out}/labels/{frame_name(index)}.label"
    payloads = (velodyne_bytes(scan), labels_bytes(labels, where), rings_bytes(scan))
    for rel, data in zip(frame_files(index), payloads, strict=True):
        atomic_write_bytes(Path(out) / rel, data)


def file_table(root: Path, names: list[str]) -> dict[str, dict[str, Any]]:
    """{relative path: {"bytes", "sha256"}} for the named files under ``root``."""
    out = {}
    for name in names:
        path = Path(root) / name
        out[name] = {"bytes": path.stat().st_size, "sha256": sha256_file(path)}
    return out


def _json(obj: Any) -> bytes:
    return (json.dumps(obj, indent=1, sort_keys=False) + "\n").encode()


def write_dataset(
    dataset: Any,
    out: Path,
    scenario: Scenario,
    *,
    seed: int | None = None,
    card: str = "",
    force: bool = False,
    stop_after: int | None = None,
) -> dict[str, Any] | None:
    """Write an in-memory Dataset (frames with scans) as a dataset folder.

    ``stop_after=k`` writes only the first k missing frames and returns None, as a run killed
    mid-way would leave the folder (the resume tests use it).
    """
    if dataset.groundtruth is None:
        raise DatasetError(f"{out}: a roverslam dataset needs ground truth")
    writer = DatasetWriter(
        Path(out),
        scenario,
        seed=scenario.seed if seed is None else seed,
        mount=dataset.T_base_lidar,
        force=force,
    )
    done = writer.begin()
    written = 0
    for frame in dataset:
        if frame.index in done:
            continue
        if stop_after is not None and written >= stop_after:
            return None
        writer.write_frame(frame, dataset.frame_truth(frame.index))
        written += 1
    return writer.finish(
        dataset.times, dataset.odometry, dataset.groundtruth, dataset.landmarks, card
    )


# --- reading ---------------------------------------------------------------------------------


def read_manifest(root: Path) -> dict[str, Any]:
    """The manifest of a complete dataset; DatasetError naming the file otherwise, and naming
    any file entry that leaves ``root`` (``io.path_inside``)."""
    path = Path(root) / MANIFEST
    if path.is_symlink():
        path_inside(root, MANIFEST, source=path)  # a link within the folder is read
    if not path.exists() and not path.is_symlink():
        raise DatasetError(f"{path}: missing (not a roverslam dataset folder?)")
    manifest = _read_json(path)
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT_NAME:
        raise DatasetError(f"{path}: not a {FORMAT_NAME} manifest")
    major = str(manifest.get("format_version", "0")).split(".")[0]
    if major != FORMAT_VERSION.split(".")[0]:
        raise DatasetError(
            f"{path}: format version {manifest.get('format_version')} is not readable by this "
            f"roverslam (reads {FORMAT_VERSION})"
        )
    if not manifest.get("complete"):
        raise DatasetError(
            f"{path}: the dataset is incomplete (generation was interrupted); run the same "
            "`roverslam generate` again to resume it"
        )
    files = manifest.get("files")
    if not isinstance(files, dict) or not all(
        isinstance(v, dict) and {"bytes", "sha256"} <= v.keys() for v in files.values()
    ):
        raise DatasetError(f"{path}: corrupt (no valid file table)")
    for name, entry in files.items():
        if not validate.is_count(entry["bytes"]):
            raise DatasetError(
                f"{path}: corrupt (files.{name[:80]}.bytes is {_short(entry['bytes'])}, not a "
                "byte count)"
            )
        if not (isinstance(entry["sha256"], str) and _SHA256.fullmatch(entry["sha256"])):
            raise DatasetError(
                f"{path}: corrupt (files.{name[:80]}.sha256 is not 64 hexadecimal digits)"
            )
    if "n_frames" in manifest and not validate.is_count(manifest["n_frames"]):
        raise DatasetError(
            f"{path}: corrupt (n_frames is {_short(manifest['n_frames'])}, not a count)"
        )
    for name in files:
        path_inside(root, name, source=path)
    absent = [name for name in TEXT_FILES if name not in files and name not in OPTIONAL_FILES]
    if absent:
        raise DatasetError(f"{path}: lists no entry for {', '.join(absent)}")
    if not isinstance(manifest.get("point_files", True), bool):
        raise DatasetError(f"{path}: corrupt (point_files is not true or false)")
    return manifest


_SHA256 = re.compile(r"[0-9a-f]{64}")


def _short(value: object) -> str:
    """``repr(value)`` cut to 40 characters (a corrupt file's value in a message)."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _read_json(path: Path) -> Any:
    """A JSON file of at most ``validate.MAX_JSON_BYTES`` (a regular file, UTF-8) nested at
    most 64 deep; DatasetError naming it otherwise."""
    text = validate.read_text_file(path, validate.MAX_JSON_BYTES)
    try:
        data = json.loads(text)
    except ValueError as err:
        raise DatasetError(f"{path}: corrupt (not valid JSON: {str(err)[:80]})") from None
    except RecursionError:
        raise DatasetError(f"{path}: corrupt (JSON nested too deeply)") from None
    if not validate.json_depth_ok(data):
        raise DatasetError(f"{path}: corrupt (JSON nested too deeply)")
    return data


def _marker_rows(rows: Any) -> bool:
    return isinstance(rows, list) and all(
        isinstance(r, list) and len(r) == 7 and all(validate.finite_number(v) for v in r)
        for r in rows
    )


def _marker_ids(ids: Any, n: int) -> bool:
    return (
        isinstance(ids, list)
        and len(ids) == n
        and all(i is None or validate.is_count(i) for i in ids)
    )


def read_marker(path: Path) -> dict[str, Any] | None:
    """A frame's resume marker ``.partial/NNNNNN.json``, checked whole: its ``index`` that of
    its name, its observations rows of 7 finite numbers (t, range, bearing, covariance), their
    ids as many as they (ints or null), ``points`` a count or null, ``slip`` a number or null.
    A damaged marker gives None with a warning naming it (the frame is then made again)."""
    path = Path(path)
    try:
        index = int(path.stem) if re.fullmatch(r"\d{6}", path.stem) else None
        rec = _read_json(path) if index is not None else None
    except DatasetError as err:
        log.warning("%s; the frame is made again", err)
        return None
    ok = (
        isinstance(rec, dict)
        and validate.is_count(rec.get("index"))
        and rec["index"] == index
        and _marker_rows(rec.get("observations"))
        and _marker_rows(rec.get("ideal_observations"))
        and _marker_ids(rec.get("observation_ids"), len(rec["observations"]))
        and _marker_ids(rec.get("ideal_observation_ids"), len(rec["ideal_observations"]))
        and (rec.get("points") is None or validate.is_count(rec.get("points")))
        and (rec.get("slip") is None or validate.finite_number(rec.get("slip")))
    )
    if not ok:
        log.warning("%s: damaged resume marker; the frame is made again", path)
        return None
    return rec


def started_with_point_files(root: Path) -> bool:
    """Whether ``root`` holds an unfinished dataset whose run writes point files (a resumed
    run must keep to that); False when it holds none."""
    try:
        head = json.loads((Path(root) / MANIFEST).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(head, dict) and not head.get("complete") and has_point_files(head)


def has_point_files(manifest: dict[str, Any]) -> bool:
    """Whether the dataset holds its scans (velodyne/labels/rings); absent in folders written
    before the key existed, which always do."""
    return bool(manifest.get("point_files", True))


def check_file(root: Path, name: str, entry: dict[str, Any], *, hash_it: bool) -> None:
    """Missing, truncated or corrupt (checksum mismatch) files raise DatasetError naming them;
    so does ``name`` leaving ``root`` (absolute, ``..``, a link out: ``io.path_inside``)."""
    path = path_inside(root, name, source=Path(root) / MANIFEST)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing (listed in {MANIFEST})") from None
    if size < entry["bytes"]:
        raise DatasetError(f"{path}: truncated ({size} bytes, expected {entry['bytes']})")
    if size != entry["bytes"]:
        raise DatasetError(f"{path}: corrupt ({size} bytes, expected {entry['bytes']})")
    if hash_it and sha256_file(path) != entry["sha256"]:
        raise DatasetError(f"{path}: corrupt (SHA-256 does not match {MANIFEST})")
