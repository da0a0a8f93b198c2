"""GTSAM's planar SLAM text format, parsed without importing gtsam (``datasets/`` is the
floor of the package star), and the installed gtsam wheel's ``Data`` folder that holds the
example files.

The parser follows GTSAM's own (``gtsam/slam/dataset.cpp``: ``parseEdge``,
``createNoiseModel``, ``ParseMeasurement<BearingRange2D>``) so that both read the same factors:

- ``ODOMETRY id1 id2 dx dy dtheta v0 .. v5`` (also ``EDGE2``, ``EDGE``, ``EDGE_SE2``): the Pose2
  ``id1^-1 id2`` in ``id1``'s frame, and its covariance in Pose2's tangent (x, y, theta), laid
  out as GTSAM's ``NoiseFormatAUTO`` guesses: ``COV`` [v0 v1 v2; v1 v3 v4; v2 v4 v5] when
  v1 = v2 = v4 = 0, ``GRAPH`` (TORO order, a covariance) [v0 v1 v4; v1 v2 v5; v4 v5 v3] when
  v2 != 0 and v4 = v5 = 0; anything else is an error, as it is in GTSAM. Victoria Park's lines
  are ``COV`` diag(1e-4, 4e-6, 4e-6): sigma_x 1 cm, sigma_y 2 mm, sigma_theta 2 mrad per step.
- ``LANDMARK id1 id2 x y vxx vxy vyy``: the landmark ``id2`` at (x, y) [m] in pose ``id1``'s
  frame with that covariance. GTSAM turns it into bearing atan2(y, x) and range |(x, y)|, and
  ignores the covariance's geometry: sigma_r = sqrt(vxx), sigma_beta = sqrt(vxx / 10) when
  vxx = vyy (to 1e-4), else both 1. ``measurement_covariance="polar"`` (the default) keeps the
  file's covariance instead, moved into (r, beta) by the polar Jacobian J = d(r, beta)/d(x, y):
  R = J Sigma_xy J^T (for Victoria Park's isotropic 0.4 m^2: sigma_r 0.63 m, sigma_beta
  0.63 m / r); ``"gtsam"`` gives load2D's diagonal.
- ``BR id1 id2 bearing range sigma_bearing sigma_range``: taken as it is.
- ``VERTEX*`` lines (initial values) are skipped; an unknown tag, a short or non-numeric line,
  a non-finite value, an odometry edge that does not continue the chain of poses, or a
  measurement from a pose other than the latest raise ``DatasetError`` naming file and line.
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import DatasetError

EXAMPLES = {"victoria_park": "victoria_park.txt"}  # gtsam:NAME -> file in gtsam's Data folder
_EDGE_TAGS = ("ODOMETRY", "EDGE2", "EDGE", "EDGE_SE2")
_SKIP_TAGS = ("VERTEX", "VERTEX2", "VERTEX_SE2", "VERTEX_XY")


def gtsam_data_folder() -> Path:
    """The ``Data`` folder of the installed gtsam wheel, found without importing gtsam.

    ``importlib.util.find_spec`` locates the package without executing it: ``datasets/`` may
    not import gtsam, and importing it would cost half a second here for a file path.
    ``gtsam.findExampleDataFile`` searches the same installed folder.
    """
    spec = importlib.util.find_spec("gtsam")
    if spec is None or not spec.submodule_search_locations:
        raise DatasetError("gtsam: the gtsam package is not installed (its wheel holds the data)")
    return Path(next(iter(spec.submodule_search_locations))) / "Data"


def example_file(name: str) -> Path:
    """The file of a GTSAM example dataset by its ``gtsam:NAME`` name, or a path as given."""
    if name in EXAMPLES:
        path = gtsam_data_folder() / EXAMPLES[name]
    else:
        path = Path(name)
        if not path.is_absolute() and not path.exists():
            path = gtsam_data_folder() / name
    if not path.is_file():
        raise DatasetError(f"{path}: no such GTSAM dataset file (known: {', '.join(EXAMPLES)})")
    return path


@dataclass(frozen=True)
class PlanarGraph:
    """The factors of a GTSAM planar SLAM text file, in file order, as load2D reads them."""

    path: Path
    pose_ids: np.ndarray  # (N,) int64, the file's pose ids in chain order
    odometry: np.ndarray  # (N - 1, 3) float64 (dx [m], dy [m], dtheta [rad]), id_k^-1 id_k+1
    odometry_cov: np.ndarray  # (N - 1, 3, 3) covariance in Pose2's tangent (x, y, theta)
    odometry_lines: np.ndarray  # (N - 1,) int64, 1-based line numbers
    meas_pose: np.ndarray  # (K,) int64, chain index (0..N-1) of the measuring pose
    meas_landmark: np.ndarray  # (K,) int64, the file's landmark id
    meas_bearing_range: np.ndarray  # (K, 2) (bearing [rad], range [m]) as GTSAM computes it
    meas_xy: np.ndarray  # (K, 2) [m] the landmark in the pose frame (NaN for BR lines)
    meas_xy_cov: np.ndarray  # (K, 2, 2) [m^2] the file's x-y covariance (NaN for BR lines)
    meas_gtsam_sigmas: np.ndarray  # (K, 2) (sigma_bearing [rad], sigma_range [m]) of load2D
    meas_lines: np.ndarray  # (K,) int64, 1-based line numbers


def _floats(path: Path, n: int, tag: str, words: list[str], count: int) -> list[float]:
    if len(words) - 1 < count:
        raise DatasetError(
            f"{path}:{n}: {tag} needs {count} values, got {len(words) - 1} (truncated line?)"
        )
    try:
        vals = [float(w) for w in words[1 : 1 + count]]
    except ValueError as e:
        raise DatasetError(f"{path}:{n}: {tag}: not a number ({e})") from None
    if not all(math.isfinite(v) for v in vals):
        raise DatasetError(f"{path}:{n}: {tag}: non-finite value")
    return vals


def _index(path: Path, n: int, tag: str, v: float) -> int:
    if v < 0 or v != int(v):
        raise DatasetError(f"{path}:{n}: {tag}: id {v!r} is not a non-negative integer")
    return int(v)


def _pose2_covariance(path: Path, n: int, v: list[float]) -> np.ndarray:
    """GTSAM's createNoiseModel with NoiseFormatAUTO: the COV or GRAPH (TORO) layout."""
    if v[0] != 0 and v[1] == 0 and v[2] != 0 and v[3] != 0 and v[4] == 0 and v[5] == 0:
        C = [[v[0], v[1], v[4]], [v[1], v[2], v[5]], [v[4], v[5], v[3]]]  # GRAPH
    elif v[0] != 0 and v[1] == 0 and v[2] == 0 and v[3] != 0 and v[4] == 0 and v[5] != 0:
        C = [[v[0], v[1], v[2]], [v[1], v[3], v[4]], [v[2], v[4], v[5]]]  # COV
    else:
        raise DatasetError(f"{path}:{n}: unrecognised covariance layout {v} (GTSAM: COV or GRAPH)")
    C = np.array(C, dtype=np.float64)
    if np.any(np.linalg.eigvalsh(C) <= 0):
        raise DatasetError(f"{path}:{n}: covariance is not positive definite")
    return C


def _landmark(path: Path, n: int, v: list[float]) -> tuple[tuple, tuple, tuple, np.ndarray]:
    """A LANDMARK line's (bearing, range), load2D's (sigma_bearing, sigma_range), its (x, y)
    and its x-y covariance (module doc)."""
    x, y, vxx, vxy, vyy = v[2:7]
    C = np.array([[vxx, vxy], [vxy, vyy]])
    if vxx <= 0 or vyy <= 0 or vxx * vyy - vxy * vxy <= 0:
        raise DatasetError(f"{path}:{n}: LANDMARK covariance not positive definite")
    r = math.hypot(x, y)
    if r == 0.0:
        raise DatasetError(f"{path}:{n}: LANDMARK at zero range")
    br = (math.atan2(y, x), r)
    # dataset.cpp: "assume it describes the uncertainty at a range of 10m"
    sig = (math.sqrt(vxx / 10.0), math.sqrt(vxx)) if abs(vxx - vyy) < 1e-4 else (1, 1)
    return br, sig, (x, y), C


@dataclass
class _Factors:
    """The factors read so far, in file order (``parse_planar_graph``'s accumulator)."""

    path: Path
    pose_ids: list[int] = field(default_factory=list)
    where: dict[int, int] = field(default_factory=dict)  # pose id -> chain index
    od: list = field(default_factory=list)
    od_cov: list = field(default_factory=list)
    od_lines: list = field(default_factory=list)
    m_pose: list = field(default_factory=list)
    m_lm: list = field(default_factory=list)
    m_br: list = field(default_factory=list)
    m_xy: list = field(default_factory=list)
    m_xycov: list = field(default_factory=list)
    m_sig: list = field(default_factory=list)
    m_lines: list = field(default_factory=list)

    def _first_pose(self, id1: int) -> None:
        if not self.pose_ids:
            self.pose_ids.append(id1)
            self.where[id1] = 0

    def edge(self, n: int, tag: str, words: list[str], max_poses: int | None) -> bool:
        """Add an odometry line; False when ``max_poses`` poses are read (stop there)."""
        path = self.path
        v = _floats(path, n, tag, words, 11)
        id1, id2 = _index(path, n, tag, v[0]), _index(path, n, tag, v[1])
        self._first_pose(id1)
        if id1 != self.pose_ids[-1] or id2 in self.where:
            raise DatasetError(
                f"{path}:{n}: {tag} {id1} -> {id2} does not continue the chain of poses "
                f"(latest pose {self.pose_ids[-1]})"
            )
        if max_poses is not None and len(self.pose_ids) >= max_poses:
            return False
        cov = _pose2_covariance(path, n, v[5:])
        self.where[id2] = len(self.pose_ids)
        self.pose_ids.append(id2)
        self.od.append(v[2:5])
        self.od_cov.append(cov)
        self.od_lines.append(n)
        return True

    def measurement(self, n: int, tag: str, words: list[str]) -> None:
        """Add a LANDMARK or BR line, taken from the latest pose (a measurement before any
        odometry: from the first pose)."""
        path = self.path
        v = _floats(path, n, tag, words, 7 if tag == "LANDMARK" else 6)
        id1, id2 = _index(path, n, tag, v[0]), _index(path, n, tag, v[1])
        self._first_pose(id1)
        if id1 != self.pose_ids[-1]:
            raise DatasetError(
                f"{path}:{n}: {tag} from pose {id1}, not the latest pose {self.pose_ids[-1]} "
                "(measurements must follow their pose)"
            )
        if tag == "LANDMARK":
            br, sig, xy, C = _landmark(path, n, v)
        else:
            br, sig = (v[2], v[3]), (v[4], v[5])
            if br[1] <= 0 or sig[0] <= 0 or sig[1] <= 0:
                raise DatasetError(f"{path}:{n}: BR range and sigmas must be positive")
            xy, C = (np.nan, np.nan), np.full((2, 2), np.nan)
        self.m_xy.append(xy)
        self.m_xycov.append(C)
        self.m_pose.append(self.where[id1])
        self.m_lm.append(id2)
        self.m_br.append(br)
        self.m_sig.append(sig)
        self.m_lines.append(n)

    def graph(self) -> PlanarGraph:
        i64, f64 = np.int64, np.float64
        return PlanarGraph(
            path=self.path,
            pose_ids=np.array(self.pose_ids, dtype=i64),
            odometry=np.array(self.od, dtype=f64).reshape(-1, 3),
            odometry_cov=np.array(self.od_cov, dtype=f64).reshape(-1, 3, 3),
            odometry_lines=np.array(self.od_lines, dtype=i64),
            meas_pose=np.array(self.m_pose, dtype=i64),
            meas_landmark=np.array(self.m_lm, dtype=i64),
            meas_bearing_range=np.array(self.m_br, dtype=f64).reshape(-1, 2),
            meas_xy=np.array(self.m_xy, dtype=f64).reshape(-1, 2),
            meas_xy_cov=np.array(self.m_xycov, dtype=f64).reshape(-1, 2, 2),
            meas_gtsam_sigmas=np.array(self.m_sig, dtype=f64).reshape(-1, 2),
            meas_lines=np.array(self.m_lines, dtype=i64),
        )


def parse_planar_graph(path: str | Path, max_poses: int | None = None) -> PlanarGraph:
    """Read a GTSAM planar text file (module doc); ``max_poses`` keeps the first poses and the
    measurements taken from them. DatasetError naming the file and line on what GTSAM refuses."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise DatasetError(f"{path}: cannot read ({e})") from None
    factors = _Factors(path)
    for n, line in enumerate(text.splitlines(), start=1):
        words = line.split()
        if not words or words[0].startswith("#"):
            continue
        tag = words[0]
        if tag in _EDGE_TAGS:
            if not factors.edge(n, tag, words, max_poses):
                break
        elif tag in ("LANDMARK", "BR"):
            factors.measurement(n, tag, words)
        elif tag not in _SKIP_TAGS:
            raise DatasetError(f"{path}:{n}: unknown tag {tag!r}")
    if not factors.pose_ids:
        raise DatasetError(f"{path}: no poses (no ODOMETRY or LANDMARK line)")
    return factors.graph()
