"""Writing a site: terrain and rocks as PLY, the landmark table as CSV."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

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
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise DatasetError(f"{path}: cannot read: {err.strerror}") from None
    lines = text.splitlines()
    if not lines or tuple(lines[0].split(",")) != LANDMARK_COLUMNS:
        raise DatasetError(f"{path}: expected header {','.join(LANDMARK_COLUMNS)}")
    try:
        rows = [line.split(",") for line in lines[1:] if line]
        return tuple(
            Landmark(int(r[0]), np.array([float(r[1]), float(r[2]), float(r[3])]), float(r[4]))
            for r in rows
        )
    except (ValueError, IndexError):
        raise DatasetError(f"{path}: malformed row") from None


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
