"""File I/O helpers shared by every writer: atomic writes whose errors name the file."""

from __future__ import annotations

import os
from pathlib import Path

from .errors import DatasetError


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename; errors name the file."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise DatasetError(f"{path}: cannot write: {err.strerror or err}") from None
