"""Writing a roverslam dataset folder (its layout: ``datasets/layout.py``).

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

import json
import logging
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from . import tables
from .config import Scenario, dump_yaml
from .dataset import Frame
from .errors import DatasetError
from .geometry import invert
from .io import (
    atomic_write_bytes,
    clear_output,
    foreign_entries,
    inspect_output,
    names_of,
    prepare_output,
)
from .layout import (
    DATASET_ENTRIES,
    DATASET_MARKER,
    DEPENDENCIES,
    FORMAT_NAME,
    FORMAT_VERSION,
    FRAME_DIRS,
    MANIFEST,
    OPTIONAL_FILES,
    PARTIAL,
    PARTIAL_ENTRIES,
    TEXT_FILES,
    frame_files,
    frame_name,
    versions,
)
from .manifest import (
    check_file,
    file_table,
    has_point_files,
    read_manifest,
    read_marker,
    sha256_file,
    started_with_point_files,
)
from .records import FrameTruth, Landmark, OdometryStep, RangeBearing, Scan, Trajectory
from .scan_io import labels_bytes, rings_bytes, velodyne_bytes
from .site_io import landmarks_csv

log = logging.getLogger(__name__)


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
    ``drive`` (a closed-loop run's modes, ``roverslam generate --navigate``) goes into the
    manifest as ``drive``, ``extraction`` (what extracted the observations: the extractor's
    version) as ``extraction``; a run resumes only a dataset of the same drive and extraction.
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
        drive: dict[str, Any] | None = None,
        extraction: dict[str, Any] | None = None,
    ) -> None:
        self.out = Path(out)
        self.drive = drive
        self.extraction = extraction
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
        head = {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "complete": complete,
            "versions": versions(),
            "seed": self.seed,
            "config_hash": self.scenario.digest(),
            "scenario": self.scenario.name,
            "point_files": self.point_files,
        }
        if self.extraction is not None:
            head["extraction"] = self.extraction
        return head if self.drive is None else head | {"drive": self.drive}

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
            and old.get("drive") == self.drive
            and old.get("extraction") == self.extraction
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
            f"{out}: holds an unfinished dataset of another scenario or seed, driven or extracted "
            "otherwise "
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


__all__ = [
    "DATASET_ENTRIES",
    "DATASET_MARKER",
    "DEPENDENCIES",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "FRAME_DIRS",
    "MANIFEST",
    "OPTIONAL_FILES",
    "PARTIAL",
    "PARTIAL_ENTRIES",
    "TEXT_FILES",
    "DatasetWriter",
    "check_file",
    "file_table",
    "frame_files",
    "frame_name",
    "has_point_files",
    "read_manifest",
    "read_marker",
    "sha256_file",
    "started_with_point_files",
    "versions",
    "write_dataset",
    "write_frame_files",
    "write_scan_files",
]
