"""Binary little-endian PLY for meshes (with a per-face label) and point clouds.

Readable by Open3D, trimesh, MeshLab and CloudCompare. Written atomically
(``io.atomic_write_bytes``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .errors import DatasetError
from .io import atomic_write_bytes
from .records import Mesh

_NP_TO_PLY = {
    np.dtype("<f4"): "float",
    np.dtype("<f8"): "double",
    np.dtype("<u1"): "uchar",
    np.dtype("<u2"): "ushort",
    np.dtype("<u4"): "uint",
    np.dtype("<i4"): "int",
}
_PLY_TO_NP = {v: k for k, v in _NP_TO_PLY.items()} | {
    "float32": np.dtype("<f4"),
    "float64": np.dtype("<f8"),
    "uint8": np.dtype("<u1"),
    "uint16": np.dtype("<u2"),
    "uint32": np.dtype("<u4"),
    "int32": np.dtype("<i4"),
}


def _vertex_block(fields: dict[str, NDArray]) -> tuple[str, bytes]:
    n = len(next(iter(fields.values())))
    dt = np.dtype([(k, np.asarray(v).dtype.newbyteorder("<")) for k, v in fields.items()])
    rec = np.empty(n, dtype=dt)
    for k, v in fields.items():
        rec[k] = v
    header = f"element vertex {n}\n" + "".join(
        f"property {_NP_TO_PLY[dt[k]]} {k}\n" for k in fields
    )
    return header, rec.tobytes()


def write_points_ply(path: Path, points: NDArray, **attributes: NDArray) -> None:
    """(N, 3) points plus per-point attributes (e.g. intensity float32, label uint32)."""
    pts = np.asarray(points)
    fields = {"x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2]} | attributes
    fields = {k: np.ascontiguousarray(v) for k, v in fields.items()}
    vh, vb = _vertex_block(fields)
    header = f"ply\nformat binary_little_endian 1.0\ncomment roverslam\n{vh}end_header\n"
    atomic_write_bytes(path, header.encode() + vb)


def write_mesh_ply(path: Path, mesh: Mesh) -> None:
    """A mesh with a per-face ``label`` property (0 ground, k rock k)."""
    v = mesh.vertices.astype(np.float32)
    vh, vb = _vertex_block({"x": v[:, 0], "y": v[:, 1], "z": v[:, 2]})
    nt = len(mesh.triangles)
    fdt = np.dtype([("n", "u1"), ("v", "<i4", (3,)), ("label", "<i4")])
    faces = np.empty(nt, dtype=fdt)
    faces["n"] = 3
    faces["v"] = mesh.triangles
    faces["label"] = mesh.labels
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment roverslam\n"
        + vh
        + f"element face {nt}\nproperty list uchar int vertex_indices\nproperty int label\n"
        + "end_header\n"
    )
    atomic_write_bytes(path, header.encode() + vb + faces.tobytes())


def read_points_ply(path: Path) -> dict[str, NDArray]:
    """Read the vertex element of a binary little-endian PLY as a dict of columns."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise DatasetError(f"{path}: cannot read: {err.strerror}") from None
    end = raw.find(b"end_header\n")
    if not raw.startswith(b"ply\n") or end < 0:
        raise DatasetError(f"{path}: not a PLY file (no header)")
    lines = raw[:end].decode("ascii", "replace").splitlines()
    if "format binary_little_endian 1.0" not in lines:
        raise DatasetError(f"{path}: only binary_little_endian PLY is supported")
    n, props, in_vertex = 0, [], False
    for line in lines:
        parts = line.split()
        if parts[:2] == ["element", "vertex"]:
            n, in_vertex = int(parts[2]), True
        elif parts[:1] == ["element"]:
            in_vertex = False
        elif parts[:1] == ["property"] and in_vertex:
            if parts[1] == "list" or parts[1] not in _PLY_TO_NP:
                raise DatasetError(f"{path}: unsupported vertex property {line!r}")
            props.append((parts[2], _PLY_TO_NP[parts[1]]))
    dt = np.dtype(props)
    body = raw[end + len(b"end_header\n") :]
    if len(body) < n * dt.itemsize:
        raise DatasetError(f"{path}: truncated ({len(body)} bytes, expected {n * dt.itemsize})")
    rec = np.frombuffer(body, dtype=dt, count=n)
    return {name: rec[name].copy() for name in dt.names}
