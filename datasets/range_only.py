"""Range-only real data: the CMU Plaza1 / Plaza2 sets as the GTSAM wheel ships them."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import DatasetError
from .gtsam_file import gtsam_data_folder

PLAZA = {"plaza1": "Plaza1", "plaza2": "Plaza2"}  # name -> the files' prefix in the Data folder


@dataclass(frozen=True)
class RangeOnlyData:
    """A range-only run of the CMU Plaza sets (Djugash et al. 2006, "Range-only SLAM for robots
    operating cooperatively with sensor networks", ICRA), as GTSAM ships them: the robot's
    odometry and its ranges to radio beacons (sensor stream), the GPS ground truth and the
    surveyed beacon positions (truth stream). Not a ``Dataset``: its frames hold range and
    bearing, and a range-only measurement has no bearing.

    Files (``RangeISAMExample_plaza2.cpp`` of GTSAM reads the same): ``NAME_DR.txt`` rows
    (t [s], distance travelled [m], heading increment [rad]) since the previous row;
    ``NAME_TD.txt`` rows (t [s], sender id, receiver (beacon) id, range [m]); ``NAME_.mat``
    (scipy) with ``GT`` (t, x, y, heading) and ``DRp`` (t, x, y, heading: the odometry composed
    from the true start, whose heading is the direction of travel), ``TL`` (beacon id, x, y).
    A beacon's id is what its radio sends: sensor data, not truth.
    """

    name: str
    odometry: np.ndarray  # (N, 3) t [s], distance [m], heading increment [rad]
    ranges: np.ndarray  # (K, 2) t [s], range [m]
    beacon_ids: np.ndarray  # (K,) int64, the beacon each range is to
    truth_xy: np.ndarray  # (N + 1, 3) t [s], x [m], y [m]: GPS ground truth (truth stream)
    start: np.ndarray  # (3,) x [m], y [m], heading [rad] of the start (truth stream)
    beacons: np.ndarray  # (B, 3) id, x [m], y [m]: surveyed positions (truth stream)


def _table(path: Path, cols: int) -> np.ndarray:
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise DatasetError(f"{path}: cannot read ({e})") from None
    rows = []
    for n, line in enumerate(text.splitlines(), start=1):
        words = line.split()
        if not words:
            continue
        if len(words) != cols:
            raise DatasetError(f"{path}:{n}: expected {cols} values, got {len(words)}")
        try:
            vals = [float(w) for w in words]
        except ValueError as e:
            raise DatasetError(f"{path}:{n}: not a number ({e})") from None
        if not all(math.isfinite(v) for v in vals):
            raise DatasetError(f"{path}:{n}: non-finite value")
        rows.append(vals)
    if not rows:
        raise DatasetError(f"{path}: no rows")
    return np.array(rows, dtype=np.float64)


def open_plaza(name: str, folder: Path | None = None) -> RangeOnlyData:
    """``plaza1`` or ``plaza2`` from the gtsam wheel's Data folder (or ``folder``)."""
    key = name.lower().removeprefix("gtsam:")
    if key not in PLAZA:
        raise DatasetError(f"{name}: no such range-only dataset (known: {', '.join(PLAZA)})")
    base = (folder or gtsam_data_folder()) / PLAZA[key]
    dr = _table(Path(f"{base}_DR.txt"), 3)
    td = _table(Path(f"{base}_TD.txt"), 4)
    mat_path = Path(f"{base}_.mat")
    try:
        from scipy.io import loadmat

        mat = loadmat(str(mat_path))
    except (OSError, ValueError) as e:
        raise DatasetError(f"{mat_path}: cannot read ({e})") from None
    for field_name, width in (("GT", 4), ("DRp", 4), ("TL", 3)):
        if field_name not in mat or np.shape(mat[field_name])[1:] != (width,):
            raise DatasetError(f"{mat_path}: no {field_name} table of {width} columns")
    gt, drp = np.asarray(mat["GT"], float), np.asarray(mat["DRp"], float)
    if len(gt) != len(dr) + 1:
        raise DatasetError(f"{mat_path}: GT has {len(gt)} rows, the odometry {len(dr)} + 1")
    if np.any(np.diff(dr[:, 0]) < 0):
        raise DatasetError(f"{base}_DR.txt: time stamps go backwards")
    td = td[np.argsort(td[:, 0], kind="stable")]  # Plaza1's TD has two blocks out of order
    return RangeOnlyData(
        name=key,
        odometry=dr,
        ranges=td[:, [0, 3]].copy(),
        beacon_ids=td[:, 2].astype(np.int64),
        truth_xy=gt[:, :3].copy(),
        start=drp[0, 1:4].copy(),
        beacons=np.asarray(mat["TL"], float),
    )
