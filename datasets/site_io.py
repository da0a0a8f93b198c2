"""Writing a site: terrain and rocks as PLY, the landmark table as CSV."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from . import validate
from .errors import DatasetError
from .io import atomic_write_bytes
from .ply import write_mesh_ply
from .records import Landmark, Site

LANDMARK_COLUMNS = ("id", "x_m", "y_m", "z_m", "radius_m")


def landmarks_csv(rocks: tuple[Landmark, ...]) -> str:
    """The landmark table: one row per rock, true centre [m] and radius [m]."""
    buf = io.StringIO()
    buf.write(",".join(LANDMARK_COLUMNS) + "\n")
    for r in rocks:
        buf.write(f"{r.id},{r.centre[0]:.6f},{r.centre[1]:.6f},{r.centre[2]:.6f},{r.radius:.6f}\n")
    return buf.getvalue()


def read_landmarks_csv(path: Path) -> tuple[Landmark, ...]:
    """The landmark table -> Landmarks; DatasetError naming the line of a malformed row, a
    non-finite centre or radius, or a radius not above 0 (datasets/validate.py)."""
    path = Path(path)
    lines = validate.read_text_file(path, validate.MAX_TABLE_BYTES).splitlines()
    if not lines or tuple(lines[0].split(",")) != LANDMARK_COLUMNS:
        raise DatasetError(f"{path}: expected header {','.join(LANDMARK_COLUMNS)}")
    numbers, ids = [], []
    for n, line in enumerate(lines[1:], start=2):
        if not line:
            continue
        r = line.split(",")
        try:
            if len(r) != len(LANDMARK_COLUMNS):
                raise ValueError
            ids.append(int(r[0]))
            numbers.append((n, [float(v) for v in r[1:]]))
        except ValueError:
            raise DatasetError(f"{path}: line {n}: malformed row") from None
    rows = [n for n, _ in numbers]
    values = np.array([v for _, v in numbers], dtype=np.float64).reshape(-1, 4)
    validate.finite(path, rows, values, LANDMARK_COLUMNS[1:])
    validate.positive(path, rows, values[:, 3], "radius_m")
    return tuple(Landmark(i, v[:3].copy(), float(v[3])) for i, v in zip(ids, values, strict=True))


def write_site(site: Site, out: Path) -> dict[str, Path]:
    """Write ``terrain.ply``, ``rocks.ply`` and ``landmarks.csv`` into ``out``."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DatasetError(f"{out}: cannot create folder: {err.strerror}") from None
    files = {
        "terrain": out / "terrain.ply",
        "rocks": out / "rocks.ply",
        "landmarks": out / "landmarks.csv",
    }
    write_mesh_ply(files["terrain"], site.terrain)
    write_mesh_ply(files["rocks"], site.rock_mesh)
    atomic_write_bytes(files["landmarks"], landmarks_csv(site.rocks).encode())
    return files
