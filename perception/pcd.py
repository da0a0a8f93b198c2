"""Scans as PCD files (Open3D's tensor I/O keeps intensity, ring, time and label fields)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import open3d as o3d
from roverslam.datasets.errors import DatasetError
from roverslam.datasets.records import Scan


def write_scan_pcd(path: Path, scan: Scan, labels: np.ndarray | None = None) -> Path:
    """Write ``scan`` as a binary PCD (x y z intensity ring time, and ``label`` when the truth's
    point labels are given), atomically."""
    path = Path(path)
    pc = o3d.t.geometry.PointCloud(o3d.core.Tensor(np.ascontiguousarray(scan.points)))
    pc.point["intensity"] = o3d.core.Tensor(scan.intensity.reshape(-1, 1))
    pc.point["ring"] = o3d.core.Tensor(scan.ring.astype(np.uint32).reshape(-1, 1))
    pc.point["time"] = o3d.core.Tensor(scan.time_offset.reshape(-1, 1))
    if labels is not None:
        pc.point["label"] = o3d.core.Tensor(np.asarray(labels, np.uint32).reshape(-1, 1))
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    if not o3d.t.io.write_point_cloud(str(tmp), pc):
        tmp.unlink(missing_ok=True)
        raise DatasetError(f"{path}: cannot write PCD")
    os.replace(tmp, path)
    return path


def read_scan_pcd(path: Path) -> dict[str, np.ndarray]:
    """The PCD's fields as arrays (``positions`` (N, 3) and each per-point field (N,))."""
    pc = o3d.t.io.read_point_cloud(str(path))
    if pc.is_empty() and Path(path).stat().st_size == 0:
        raise DatasetError(f"{path}: empty PCD")
    out = {"positions": pc.point.positions.numpy()}
    for name in ("intensity", "ring", "time", "label"):
        if name in pc.point:
            out[name] = pc.point[name].numpy().ravel()
    return out
