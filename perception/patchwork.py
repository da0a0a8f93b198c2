"""Patchwork++ ground segmentation (Lee, Lim & Myung 2022, "Patchwork++: Fast and Robust
Ground Segmentation Solving Partial Under-Segmentation Using 3D Point Cloud", IROS), through
its authors' Python binding ``pypatchworkpp`` (PyPI), an optional dependency: ``available()``
says whether it is installed, and the import happens only when a segmenter is made.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class PatchworkParams:
    """Patchwork++'s own defaults, but the sensor height (the mount's, when None)."""

    sensor_height_m: float | None = None  # [m] LIDAR above the ground; None: the mount's
    max_range_m: float = 80.0  # Patchwork++'s default
    min_range_m: float = 2.7  # Patchwork++'s default


def available() -> str | None:
    """None when ``pypatchworkpp`` can be imported, else why not."""
    if importlib.util.find_spec("pypatchworkpp") is None:
        return "pypatchworkpp is not installed (pip install pypatchworkpp)"
    return None


@contextlib.contextmanager
def _stdout_to_stderr() -> Iterator[None]:
    """The C++ library prints on file descriptor 1; keep that off stdout (``--json``)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


class PatchworkSegmenter:
    """One Patchwork++ instance (its parameters fixed), reused scan after scan."""

    def __init__(self, sensor_height_m: float, params: PatchworkParams | None = None) -> None:
        import pypatchworkpp

        p = params or PatchworkParams()
        prm = pypatchworkpp.Parameters()
        prm.verbose = False
        prm.sensor_height = float(
            sensor_height_m if p.sensor_height_m is None else p.sensor_height_m
        )
        prm.max_range = float(p.max_range_m)
        prm.min_range = float(p.min_range_m)
        with _stdout_to_stderr():
            self._pw = pypatchworkpp.patchworkpp(prm)

    def __call__(self, points_level: Array, intensity: Array | None = None) -> NDArray[np.bool_]:
        """(N,) ground mask of ``points_level`` (N, 3) [m], level frame, sensor at the origin,
        ``intensity`` (N,) in [0, 1] for its reflected-noise removal (without it the library
        skips that step and says so on stderr); returns Patchwork++ leaves unclassified
        (outside its range band, rejected as noise) count as not ground."""
        pts = np.ascontiguousarray(points_level, np.float64).reshape(-1, 3)
        if intensity is not None:
            pts = np.ascontiguousarray(np.column_stack([pts, np.asarray(intensity, np.float64)]))
        mask = np.zeros(len(pts), bool)
        if len(pts):
            if intensity is None:
                with _stdout_to_stderr():
                    self._pw.estimateGround(pts)
            else:
                self._pw.estimateGround(pts)
            mask[np.asarray(self._pw.getGroundIndices(), np.int64)] = True
        return mask
