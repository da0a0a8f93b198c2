"""The roverslam dataset folder: a layout a user can read without our code.

    scenario.yaml          the resolved, validated scenario (datasets/config/)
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

Written by ``datasets/format.py`` (``DatasetWriter``), read and checked by
``datasets/manifest.py``; this module holds the names both keep to.
"""

from __future__ import annotations

import json
from importlib import metadata

from .io import Marker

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
