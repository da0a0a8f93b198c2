"""Point-cloud files, read and written with numpy alone (Open3D stays in ``perception/``).

- KITTI ``velodyne/NNNNNN.bin``: little-endian float32 records (x, y, z, intensity) [m, -],
  Geiger et al. (2012), KITTI odometry devkit.
- SemanticKITTI ``labels/NNNNNN.label``: one little-endian uint32 per point, the lower 16 bits
  the semantic class, the upper 16 bits the instance id (Behley et al. 2019, ICCV, and the
  ``semantic-kitti.yaml`` class table). We use SemanticKITTI's own class numbers so its tools
  colour our scans: ``72`` "terrain" for the ground, ``99`` "other-object" for rocks, whose
  instance id is the rock id (1..65535).
- ``rings/NNNNNN.bin`` (roverslam's own, optional for readers): per point a little-endian
  uint16 beam index then a float32 firing time [s] after the scan time, 6 bytes per point.
- PCD v0.7 (Point Cloud Library) ``ascii`` and ``binary`` data; PLY via ``datasets/ply.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .errors import DatasetError
from .ply import read_points_ply
from .records import GROUND_LABEL, Scan

GROUND_CLASS = 72  # SemanticKITTI "terrain"
ROCK_CLASS = 99  # SemanticKITTI "other-object"; instance id = rock id
MAX_ROCK_ID = 0xFFFF
POINT_DTYPE = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4")])
RING_DTYPE = np.dtype([("ring", "<u2"), ("time_offset", "<f4")])  # packed: 6 bytes


def read_bytes(path: Path) -> bytes:
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing") from None
    except OSError as err:
        raise DatasetError(f"{path}: cannot read: {err.strerror}") from None


def velodyne_bytes(scan: Scan) -> bytes:
    rec = np.empty(len(scan), dtype=POINT_DTYPE)
    rec["x"], rec["y"], rec["z"] = scan.points[:, 0], scan.points[:, 1], scan.points[:, 2]
    rec["intensity"] = scan.intensity
    return rec.tobytes()


def labels_bytes(label: NDArray[np.uint32], where: str = "scan") -> bytes:
    """Scan labels (0 ground, k rock k) -> SemanticKITTI uint32 labels."""
    label = np.asarray(label, dtype=np.uint32)
    if label.size and int(label.max()) > MAX_ROCK_ID:
        raise DatasetError(f"{where}: rock id {int(label.max())} exceeds {MAX_ROCK_ID}")
    rock = label != GROUND_LABEL
    out = np.where(rock, (label << np.uint32(16)) | np.uint32(ROCK_CLASS), np.uint32(GROUND_CLASS))
    return out.astype("<u4").tobytes()


def rings_bytes(scan: Scan) -> bytes:
    rec = np.empty(len(scan), dtype=RING_DTYPE)
    rec["ring"], rec["time_offset"] = scan.ring, scan.time_offset
    return rec.tobytes()


def _records(path: Path, raw: bytes, dtype: np.dtype, n: int | None = None) -> np.ndarray:
    if len(raw) % dtype.itemsize:
        raise DatasetError(
            f"{path}: truncated ({len(raw)} bytes is not a whole number of "
            f"{dtype.itemsize}-byte points)"
        )
    rec = np.frombuffer(raw, dtype=dtype)
    if n is not None and len(rec) != n:
        raise DatasetError(f"{path}: {len(rec)} points, but the scan has {n}")
    return rec


def decode_velodyne(path: Path, raw: bytes) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """KITTI bin bytes -> points (N, 3) float32 [m], intensity (N,) float32."""
    rec = _records(path, raw, POINT_DTYPE)
    pts = np.stack([rec["x"], rec["y"], rec["z"]], axis=1).astype(np.float32)
    return pts, rec["intensity"].astype(np.float32)


def decode_labels(path: Path, raw: bytes, n: int) -> NDArray[np.uint32]:
    """SemanticKITTI labels -> scan labels (0 ground or other, k for a rock with instance k)."""
    lab = _records(path, raw, np.dtype("<u4"), n).astype(np.uint32)
    rock = (lab & np.uint32(0xFFFF)) == ROCK_CLASS
    return np.where(rock, lab >> np.uint32(16), np.uint32(GROUND_LABEL)).astype(np.uint32)


def decode_rings(path: Path, raw: bytes, n: int) -> tuple[NDArray[np.uint16], NDArray[np.float32]]:
    rec = _records(path, raw, RING_DTYPE, n)
    return rec["ring"].astype(np.uint16), rec["time_offset"].astype(np.float32)


def make_scan(
    t: float,
    points: NDArray,
    intensity: NDArray | None = None,
    ring: NDArray | None = None,
    time_offset: NDArray | None = None,
) -> Scan:
    """A Scan with missing per-point fields filled (intensity 0, ring 0, offset 0)."""
    n = len(points)
    return Scan(
        t=float(t),
        points=np.ascontiguousarray(points, dtype=np.float32).reshape(n, 3),
        intensity=np.zeros(n, np.float32) if intensity is None else intensity.astype(np.float32),
        ring=np.zeros(n, np.uint16) if ring is None else ring.astype(np.uint16),
        time_offset=np.zeros(n, np.float32)
        if time_offset is None
        else time_offset.astype(np.float32),
    )


# --- PCD -------------------------------------------------------------------------------------

_PCD_TYPES = {
    ("F", 4): "<f4",
    ("F", 8): "<f8",
    ("U", 1): "<u1",
    ("U", 2): "<u2",
    ("U", 4): "<u4",
    ("I", 1): "<i1",
    ("I", 2): "<i2",
    ("I", 4): "<i4",
}


def read_pcd(path: Path) -> dict[str, np.ndarray]:
    """PCD v0.7 ``ascii`` or ``binary`` -> {field: column}; ``binary_compressed`` is refused."""
    raw = read_bytes(path)
    header: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise DatasetError(f"{path}: not a PCD file (no DATA line)")
        line = raw[pos:end].decode("ascii", "replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        header[key.upper()] = vals
        if key.upper() == "DATA":
            break
    try:
        names = header["FIELDS"]
        sizes = [int(v) for v in header["SIZE"]]
        types = header["TYPE"]
        counts = [int(v) for v in header.get("COUNT", ["1"] * len(names))]
        n = int(header["POINTS"][0])
        mode = header["DATA"][0]
    except (KeyError, IndexError, ValueError):
        raise DatasetError(f"{path}: incomplete PCD header") from None
    cols = []
    for name, size, typ, cnt in zip(names, sizes, types, counts, strict=True):
        dt = _PCD_TYPES.get((typ.upper(), size))
        if dt is None:
            raise DatasetError(f"{path}: unsupported PCD field type {typ}{size} for {name!r}")
        cols.append((name, dt, (cnt,)) if cnt > 1 else (name, dt))
    dtype = np.dtype(cols)
    if mode == "binary":
        body = raw[pos:]
        if len(body) < n * dtype.itemsize:
            raise DatasetError(
                f"{path}: truncated ({len(body)} bytes, expected {n * dtype.itemsize})"
            )
        rec = np.frombuffer(body, dtype=dtype, count=n)
        return {k: rec[k].copy() for k in dtype.names}
    if mode == "ascii":
        try:
            table = np.loadtxt(raw[pos:].decode("ascii").splitlines(), ndmin=2)
        except ValueError:
            raise DatasetError(f"{path}: malformed ascii PCD data") from None
        if table.shape[0] != n:
            raise DatasetError(f"{path}: truncated ({table.shape[0]} points, expected {n})")
        out, c = {}, 0
        for name, dt, cnt in zip(names, (d[1] for d in cols), counts, strict=True):
            out[name] = table[:, c : c + cnt].astype(dt).squeeze(axis=1 if cnt == 1 else ())
            c += cnt
        return out
    raise DatasetError(f"{path}: PCD DATA {mode!r} is not supported (use ascii or binary)")


def read_scan_file(path: Path, t: float = 0.0) -> Scan:
    """A point cloud file (.bin KITTI, .pcd, .ply) as a Scan at time ``t`` [s]."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".bin":
        pts, inten = decode_velodyne(path, read_bytes(path))
        return make_scan(t, pts, inten)
    if suffix in (".pcd", ".ply"):
        cols = read_pcd(path) if suffix == ".pcd" else read_points_ply(path)
        if not {"x", "y", "z"} <= cols.keys():
            raise DatasetError(f"{path}: no x, y, z fields")
        pts = np.stack([cols["x"], cols["y"], cols["z"]], axis=1)
        finite = np.isfinite(pts).all(axis=1)  # organised clouds mark no-returns with NaN

        def col(*names: str) -> np.ndarray | None:
            for name in names:
                if name in cols:
                    return np.asarray(cols[name])[finite]
            return None

        return make_scan(
            t,
            pts[finite],
            col("intensity", "reflectivity"),
            col("ring"),
            col("time_offset", "time", "t"),
        )
    raise DatasetError(f"{path}: unknown point-cloud file type {suffix!r} (.bin, .pcd, .ply)")
