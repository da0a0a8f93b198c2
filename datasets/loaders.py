"""``open(path) -> Dataset``: one registry of loaders, so the bench runs on data we did not make.

Loaders are registered by name with a lazy ``"module:Class"`` target and a detector (after
Gymnasium's ``register``); ``open`` asks each detector in order unless ``format=`` names one.

- ``roverslam``: our folder (datasets/format.py), checked against its manifest on open.
- ``kitti``: the KITTI odometry layout, a sequence folder ``velodyne/*.bin`` with optional
  ``times.txt``, ``calib.txt`` and ``poses.txt`` (or the devkit's ``../../poses/NN.txt``). KITTI
  poses are camera poses; with a ``Tr`` in calib.txt the LIDAR poses are Tr^-1 P Tr (the
  devkit's convention, as KISS-ICP's loader applies it). Our own folders write ``Tr`` as the
  identity (the LIDAR is camera 0) and the mount as ``Tr_base_lidar``, which this loader reads
  back: the ground truth is then T_world_base with the world the first LIDAR pose's frame.
  Folders written before that (the mount in ``Tr``) are read with ``lidar_poses=True``.
- ``scans``: a folder of ``.bin``/``.pcd``/``.ply`` scans, sorted by name, no ground truth.
"""

from __future__ import annotations

import importlib
import logging
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from . import tables
from .config import Scenario, read_yaml_file, run_refusal, scenario_from_dict
from .dataset import Dataset, Frame
from .errors import ConfigError, DatasetError
from .format import FRAME_DIRS, MANIFEST, check_file, frame_files, has_point_files, read_manifest
from .geometry import invert
from .records import FrameTruth, Landmark, OdometryStep, Scan, Trajectory
from .scan_io import decode_labels, decode_rings, decode_velodyne, read_bytes, read_scan_file
from .site_io import read_landmarks_csv

log = logging.getLogger(__name__)
SCAN_SUFFIXES = (".bin", ".pcd", ".ply")


# --- our folder ------------------------------------------------------------------------------


class RoverslamDataset(Dataset):
    """A roverslam dataset folder. ``verify="full"`` hashes every file on open; ``"sizes"``
    checks sizes on open and hashes each frame's files when its scan is first read.
    ``scans=False`` leaves ``Frame.scan`` None (for estimators that read only observations).
    A folder generated without point files (manifest ``point_files`` false) opens the same way,
    scans or not: its frames have no scan, its truth no point labels, and ``scan(i)`` raises
    a DatasetError saying why."""

    def __init__(self, root: Path, *, verify: str = "full", scans: bool = True) -> None:
        if verify not in ("full", "sizes"):
            raise ValueError("verify must be 'full' or 'sizes'")
        self.root = root = Path(root)
        self.manifest = manifest = read_manifest(root)
        self._files = manifest["files"]
        self.has_scans = has_point_files(manifest)
        self._load_scans = scans and self.has_scans
        self._verified: set[str] = set()
        for name, entry in self._files.items():
            hash_it = verify == "full" or not name.startswith(tuple(FRAME_DIRS))
            check_file(root, name, entry, hash_it=hash_it)
            if hash_it:
                self._verified.add(name)
        self._scenario = _read_scenario(root / "scenario.yaml")
        self._times = tables.read_times(root / "times.txt")
        n = len(self._times)
        if manifest.get("n_frames") != n:
            raise DatasetError(
                f"{root / 'times.txt'}: {n} frames, manifest says {manifest.get('n_frames')}"
            )
        listed = [f for i in range(n) for f in frame_files(i)] if self.has_scans else []
        absent = [f for f in listed if f not in self._files]
        if absent:
            raise DatasetError(f"{root / MANIFEST}: lists no entry for {absent[0]}")
        calib = tables.read_calib(root / "calib.txt")
        mount = tables.calib_mount(calib, root / "calib.txt")  # old folders: the mount in Tr
        if mount is None:
            raise DatasetError(f"{root / 'calib.txt'}: no {tables.MOUNT_KEY} line")
        self._mount = mount
        t_gt, T_gt = tables.read_tum(root / "groundtruth.tum")
        if len(t_gt) != n:
            raise DatasetError(f"{root / 'groundtruth.tum'}: {len(t_gt)} poses for {n} frames")
        self._truth = Trajectory(t_gt, T_gt)
        self._odometry = tables.read_odometry(root / "odometry.csv", root / "imu.csv")
        self._per_frame = tables.partition_odometry(self._odometry, self._times)
        self._obs = tables.read_observations(root / "observations.csv", n)
        self._ids = tables.read_observation_ids(root / "observation_ids.csv", n)
        self._slip = (
            tables.read_slip(root / "slip.csv", n)
            if "slip.csv" in self._files
            else np.full(n, np.nan)
        )
        for i in range(n):
            for src in tables.OBSERVATION_SOURCES:
                if len(self._ids[i][src]) != len(self._obs[i][src]):
                    raise DatasetError(
                        f"{root / 'observation_ids.csv'}: frame {i} has "
                        f"{len(self._ids[i][src])} {src} ids for {len(self._obs[i][src])} "
                        "observations"
                    )
        self._rocks = read_landmarks_csv(root / "landmarks.csv")

    def __len__(self) -> int:
        return len(self._times)

    def __getitem__(self, i: int) -> Frame:  # type: ignore[override]
        i = _index(i, len(self))
        return Frame(
            index=i,
            t=float(self._times[i]),
            odometry=self._per_frame[i],
            observations=tuple(self._obs[i]["extracted"]),
            ideal_observations=tuple(self._obs[i]["ideal"]),
            scan=self.scan(i) if self._load_scans else None,
        )

    def _read(self, name: str) -> tuple[Path, bytes]:
        if name not in self._verified:
            check_file(self.root, name, self._files[name], hash_it=True)
            self._verified.add(name)
        return self.root / name, read_bytes(self.root / name)

    def scan(self, i: int) -> Scan:
        """Frame ``i``'s point cloud, read (and checked, if not yet) from its point files."""
        i = _index(i, len(self))
        if not self.has_scans:
            raise DatasetError(
                f"{self.root / MANIFEST}: generated without point files (point_files: false): "
                f"frame {i} has no scan; scan-based estimators (KISS-ICP) and exports need a "
                "dataset generated with them (`roverslam generate` writes them by default)"
            )
        velodyne, _, rings = frame_files(i)
        points, intensity = decode_velodyne(*self._read(velodyne))
        ring, offset = decode_rings(*self._read(rings), len(points))
        return Scan(float(self._times[i]), points, intensity, ring, offset)

    def frame_truth(self, i: int, point_labels: bool = True) -> FrameTruth:
        """The truth stream at frame ``i``: true pose, observation ids, point labels (read
        from ``labels/`` only when the dataset's scans are loaded)."""
        i = _index(i, len(self))
        labels = None
        if self._load_scans and point_labels:
            velodyne, label_file, _ = frame_files(i)
            n = self._files[velodyne]["bytes"] // 16
            labels = decode_labels(*self._read(label_file), n)
        return FrameTruth(
            index=i,
            T_world_base=self._truth.poses[i],
            observation_ids=tuple(self._ids[i]["extracted"]),
            ideal_observation_ids=tuple(self._ids[i]["ideal"]),
            point_labels=labels,
            slip=float(self._slip[i]),
        )

    def verify(self) -> None:
        """Hash every file against the manifest now."""
        for name, entry in self._files.items():
            check_file(self.root, name, entry, hash_it=True)
            self._verified.add(name)

    @property
    def odometry(self) -> tuple[OdometryStep, ...]:
        return self._odometry

    @property
    def sensor_streams(self) -> frozenset[str]:
        have = {"observations"} | ({"odometry"} if self._odometry else set())
        return frozenset(have | ({"scans"} if self._load_scans else set()))

    @property
    def groundtruth(self) -> Trajectory:
        return self._truth

    @property
    def landmarks(self) -> tuple[Landmark, ...]:
        return self._rocks

    @property
    def T_base_lidar(self) -> np.ndarray:
        return self._mount

    @property
    def scenario(self) -> Scenario:
        return self._scenario

    @property
    def times(self) -> np.ndarray:
        return self._times.copy()


def _read_scenario(path: Path) -> Scenario:
    """The dataset's scenario. Fields this roverslam does not know (a dataset written by another
    version) are dropped with a warning naming them; any other invalid value is an error."""
    data = read_yaml_file(path, DatasetError)  # strict: see datasets/config/yaml_io.py
    if not isinstance(data, dict):
        raise DatasetError(f"{path}: corrupt (the scenario is not a mapping)")
    try:
        scenario = Scenario.model_validate(data)
        why = run_refusal(scenario)
        if why:
            raise DatasetError(f"{path}: {why}")
        return scenario
    except ValidationError as err:
        errors = err.errors()
        if not isinstance(data, dict) or any(e["type"] != "extra_forbidden" for e in errors):
            try:
                scenario_from_dict(data, str(path))
            except ConfigError as cerr:
                raise DatasetError(str(cerr)) from None
            raise  # unreachable: the same data failed above
    for e in errors:
        node = data
        try:
            for key in e["loc"][:-1]:
                node = node[key]
            node.pop(e["loc"][-1], None)
        except (KeyError, IndexError, TypeError, AttributeError):
            loc = ".".join(map(str, e["loc"]))
            raise DatasetError(f"{path}: {loc}: unknown field (misspelled key?)") from None
    log.warning(
        "%s: ignoring fields this roverslam does not know: %s",
        path,
        ", ".join(".".join(map(str, e["loc"])) for e in errors),
    )
    try:
        return scenario_from_dict(data, str(path))
    except ConfigError as err:
        raise DatasetError(str(err)) from None


def _index(i: int, n: int) -> int:
    if not isinstance(i, (int, np.integer)):
        raise TypeError(f"frame index must be an integer, got {type(i).__name__}")
    j = int(i) + n if i < 0 else int(i)
    if not 0 <= j < n:
        raise IndexError(f"frame {i} out of range ({n} frames)")
    return j


# --- scans from elsewhere --------------------------------------------------------------------


@dataclass(frozen=True)
class ScanFolderDataset(Dataset):
    """Scans from files (KITTI bins, PCD, PLY) with optional times and ground truth.

    No proprioception and no observations: estimators that need them fall back to what the
    scans give (KISS-ICP); ``groundtruth`` is ``T_world_base`` with the LIDAR as the base."""

    files: tuple[Path, ...]
    frame_times: np.ndarray
    truth: Trajectory | None = None
    mount: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.files)

    def __getitem__(self, i: int) -> Frame:  # type: ignore[override]
        i = _index(i, len(self))
        t = float(self.frame_times[i])
        return Frame(i, t, (), (), (), scan=read_scan_file(self.files[i], t))

    @property
    def odometry(self) -> tuple[OdometryStep, ...]:
        return ()

    @property
    def groundtruth(self) -> Trajectory | None:
        return self.truth

    @property
    def landmarks(self) -> tuple[Landmark, ...]:
        return ()

    @property
    def T_base_lidar(self) -> np.ndarray:
        return np.eye(4) if self.mount is None else self.mount

    @property
    def sensor_streams(self) -> frozenset[str]:
        return frozenset({"scans"})  # no proprioception, no observations

    @property
    def times(self) -> np.ndarray:
        return self.frame_times.copy()


def _scan_files(folder: Path, suffixes: tuple[str, ...]) -> tuple[Path, ...]:
    def key(p: Path) -> tuple[int, str]:
        digits = re.findall(r"\d+", p.stem)
        return (int(digits[-1]) if digits else -1, p.name)

    try:
        files = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in suffixes]
    except OSError as err:
        raise DatasetError(f"{folder}: cannot list: {err.strerror}") from None
    if not files:
        raise DatasetError(f"{folder}: no scan files ({', '.join(suffixes)})")
    return tuple(sorted(files, key=key))


def _scan_times(times_path: Path, n: int, period_s: float) -> np.ndarray:
    """(n,) [s] scan times from ``times_path`` if it exists, else k * period_s."""
    if not times_path.is_file():
        return period_s * np.arange(n, dtype=np.float64)
    times = tables.read_times(times_path)
    if len(times) != n:
        raise DatasetError(f"{times_path}: {len(times)} times for {n} scans")
    return times


def open_scan_folder(path: Path, *, period_s: float = 0.1) -> ScanFolderDataset:
    """A folder of scans; times from ``times.txt`` beside them if present, else k * period_s."""
    path = Path(path)
    files = _scan_files(path, SCAN_SUFFIXES)
    times = _scan_times(path / "times.txt", len(files), period_s)
    return ScanFolderDataset(files, times)


def open_kitti(
    path: Path, *, lidar_poses: bool | None = None, period_s: float = 0.1
) -> ScanFolderDataset:
    """A KITTI odometry sequence folder. ``lidar_poses`` (default: True for roverslam folders)
    says poses.txt holds LIDAR poses; otherwise they are camera poses, turned into LIDAR poses
    with calib.txt's Tr. Without a ``Tr_base_lidar`` in calib.txt the LIDAR is the base; with
    one (our folders) it is the mount, and the ground truth the base poses. The world frame is
    the first LIDAR pose's."""
    path = Path(path)
    files = _scan_files(path / "velodyne", (".bin",))
    times = _scan_times(path / "times.txt", len(files), period_s)
    if lidar_poses is None:
        lidar_poses = (path / MANIFEST).is_file()
    calib_path = path / "calib.txt"
    calib = tables.read_calib(calib_path) if calib_path.is_file() else {}
    mount = tables.calib_mount(calib, calib_path, legacy_tr=False)
    candidates = [path / "poses.txt", path.parent.parent / "poses" / f"{path.name}.txt"]
    poses_path = next((p for p in candidates if p.is_file()), None)
    truth = None
    if poses_path is not None:
        P = tables.read_kitti_poses(poses_path)
        if len(P) != len(files):
            raise DatasetError(f"{poses_path}: {len(P)} poses for {len(files)} scans")
        if not lidar_poses and "Tr" in calib:
            Tr = tables.se3_from_3x4(calib["Tr"], calib_path, "Tr")
            P = invert(Tr) @ P @ Tr  # devkit: camera poses -> LIDAR poses
        if mount is not None:
            P = P @ invert(mount)  # T_lidar0_base
        truth = Trajectory(times.copy(), P)
    return ScanFolderDataset(files, times, truth, mount)


# --- the registry ----------------------------------------------------------------------------


@dataclass(frozen=True)
class LoaderSpec:
    name: str
    target: str  # "module:callable", imported when first used
    detect: Callable[[Path], bool]
    description: str

    def load(self) -> Callable[..., Dataset]:
        module, _, attr = self.target.partition(":")
        return getattr(importlib.import_module(module), attr)


LOADERS: dict[str, LoaderSpec] = {}


def register(name: str, target: str, detect: Callable[[Path], bool], description: str) -> None:
    """Add a loader: ``target`` is ``"module:callable"`` taking (path, **options)."""
    if name in LOADERS:
        raise ValueError(f"loader {name!r} is registered already")
    LOADERS[name] = LoaderSpec(name, target, detect, description)


def _has_scans(path: Path) -> bool:
    return path.is_dir() and any(
        p.suffix.lower() in SCAN_SUFFIXES for p in path.iterdir() if p.is_file()
    )


def _is_ours(path: Path) -> bool:
    # scenario.yaml without a manifest is one of ours that lost its manifest: report that
    return (path / MANIFEST).is_file() or (path / "scenario.yaml").is_file()


register(
    "roverslam",
    "roverslam.datasets.loaders:RoverslamDataset",
    _is_ours,
    "roverslam dataset folder (manifest.json)",
)
register(
    "kitti",
    "roverslam.datasets.loaders:open_kitti",
    lambda p: (p / "velodyne").is_dir(),
    "KITTI odometry sequence (velodyne/*.bin)",
)
register(
    "scans",
    "roverslam.datasets.loaders:open_scan_folder",
    _has_scans,
    "folder of .bin/.pcd/.ply scans",
)


def open(path: str | Path, *, format: str | None = None, **options: Any) -> Dataset:  # noqa: A001
    """Open a dataset folder with the named loader, or the first whose detector accepts it.
    ``"gtsam:NAME"`` opens an example dataset of the GTSAM wheel (gtsam_data.py)."""
    if isinstance(path, str) and path.startswith("gtsam:"):
        from .gtsam_data import open_gtsam

        return open_gtsam(path, **options)
    path = Path(path)
    if not path.exists():
        raise DatasetError(f"{path}: no such dataset folder")
    if not path.is_dir():
        raise DatasetError(f"{path}: not a folder")
    if format is not None:
        if format not in LOADERS:
            raise DatasetError(f"unknown dataset format {format!r} (known: {', '.join(LOADERS)})")
        spec = LOADERS[format]
    else:
        spec = next((s for s in LOADERS.values() if s.detect(path)), None)
        if spec is None:
            raise DatasetError(
                f"{path}: not a dataset this roverslam reads "
                f"({'; '.join(s.description for s in LOADERS.values())})"
            )
    return spec.load()(path, **options)


__all__ = ["LOADERS", "RoverslamDataset", "ScanFolderDataset", "open", "register"]
