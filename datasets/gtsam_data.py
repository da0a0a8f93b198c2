"""Real planar SLAM data that ship with the GTSAM wheel: Victoria Park (``gtsam:victoria_park``),
and the range-only Plaza1 / Plaza2 sets (``open_plaza``, ``RangeOnlyData``; end of the module).

``open_gtsam("victoria_park")`` reads ``victoria_park.txt`` from the installed ``gtsam`` package's
``Data`` folder (the file ``gtsam.findExampleDataFile`` finds) and returns a ``GtsamDataset``:
one frame per pose, its odometry increment, and the landmark measurements taken there as the
paper's z = (r, beta). The file's landmark ids go to the truth stream only
(``FrameTruth.observation_ids``); there is no true trajectory (``groundtruth`` is None).

The file is parsed here, without importing gtsam (``datasets/`` is the floor of the package
star), following GTSAM's own parser (``gtsam/slam/dataset.cpp``: ``parseEdge``,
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

Odometry into the paper's inputs (``slam/motion.py``: distance along the midpoint heading, yaw
increment). A frame's odometry is one ``OdometryStep`` with ``distance`` = sign(dx) |(dx, dy)|
(the chord; negative when reversing) and ``yaw`` the running sum of dtheta, so the increment
the estimators take is dtheta itself. The motion model then moves the chord along the heading
psi + dtheta / 2; the file's chord points along psi + atan(dy / dx). The two agree on an arc,
which is what a wheeled vehicle's odometry integrates; ``GtsamDataset.conversion`` reports the
largest difference and the end-point gap between composing the file's Pose2s and running the
paper's model on the converted inputs (Victoria Park: see ``conversion``). The first frame
carries the IMU reference sample (dt = 0, yaw 0) and no motion.

The estimators take one ``OdometryNoise`` per run; ``GtsamDataset.odometry_model`` gives it from
the file: sigma_d from the covariance moved onto the chord, J_d Sigma J_d^T with
J_d = (dx, dy, 0) / d (sigma_x when dy = 0), and sigma_yaw = sqrt(Sigma_theta theta), each the
median over the steps (with the spread recorded). The lateral variance (Sigma_yy, 2 mm per
step) has no place in a two-input model and is dropped; over N steps it would add a random
walk of sigma_y sqrt(N) (0.17 m over Victoria Park's 6,968 steps), far below the heading
noise's drift. Off-diagonal terms are dropped likewise (zero in Victoria Park).

The file has no time stamps: frame k is at t = k seconds (nominal 1 s steps).
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from .dataset import Frame, InMemoryDataset
from .errors import DatasetError
from .records import FrameTruth, OdometryStep, RangeBearing

MeasurementCovariance = Literal["polar", "gtsam"]
EXAMPLES = {"victoria_park": "victoria_park.txt"}  # gtsam:NAME -> file in gtsam's Data folder
_EDGE_TAGS = ("ODOMETRY", "EDGE2", "EDGE", "EDGE_SE2")
_SKIP_TAGS = ("VERTEX", "VERTEX2", "VERTEX_SE2", "VERTEX_XY")
_STEP_S = 1.0  # [s] nominal time between poses (the file has none)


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


# --- the file as GTSAM reads it ---------------------------------------------------------------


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


def parse_planar_graph(path: str | Path, max_poses: int | None = None) -> PlanarGraph:
    """Read a GTSAM planar text file (module doc); ``max_poses`` keeps the first poses and the
    measurements taken from them."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise DatasetError(f"{path}: cannot read ({e})") from None
    pose_ids: list[int] = []
    where: dict[int, int] = {}
    od, od_cov, od_lines = [], [], []
    m_pose, m_lm, m_br, m_xy, m_xycov, m_sig, m_lines = [], [], [], [], [], [], []
    for n, line in enumerate(text.splitlines(), start=1):
        words = line.split()
        if not words or words[0].startswith("#"):
            continue
        tag = words[0]
        if tag in _EDGE_TAGS:
            v = _floats(path, n, tag, words, 11)
            id1, id2 = _index(path, n, tag, v[0]), _index(path, n, tag, v[1])
            if not pose_ids:
                pose_ids.append(id1)
                where[id1] = 0
            if id1 != pose_ids[-1] or id2 in where:
                raise DatasetError(
                    f"{path}:{n}: {tag} {id1} -> {id2} does not continue the chain of poses "
                    f"(latest pose {pose_ids[-1]})"
                )
            if max_poses is not None and len(pose_ids) >= max_poses:
                break
            cov = _pose2_covariance(path, n, v[5:])
            where[id2] = len(pose_ids)
            pose_ids.append(id2)
            od.append(v[2:5])
            od_cov.append(cov)
            od_lines.append(n)
        elif tag in ("LANDMARK", "BR"):
            v = _floats(path, n, tag, words, 7 if tag == "LANDMARK" else 6)
            id1, id2 = _index(path, n, tag, v[0]), _index(path, n, tag, v[1])
            if not pose_ids:  # a measurement before any odometry: the first pose
                pose_ids.append(id1)
                where[id1] = 0
            if id1 != pose_ids[-1]:
                raise DatasetError(
                    f"{path}:{n}: {tag} from pose {id1}, not the latest pose {pose_ids[-1]} "
                    "(measurements must follow their pose)"
                )
            if tag == "LANDMARK":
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
                m_xy.append((x, y))
                m_xycov.append(C)
            else:
                br, sig = (v[2], v[3]), (v[4], v[5])
                if br[1] <= 0 or sig[0] <= 0 or sig[1] <= 0:
                    raise DatasetError(f"{path}:{n}: BR range and sigmas must be positive")
                m_xy.append((np.nan, np.nan))
                m_xycov.append(np.full((2, 2), np.nan))
            m_pose.append(where[id1])
            m_lm.append(id2)
            m_br.append(br)
            m_sig.append(sig)
            m_lines.append(n)
        elif tag in _SKIP_TAGS:
            continue
        else:
            raise DatasetError(f"{path}:{n}: unknown tag {tag!r}")
    if not pose_ids:
        raise DatasetError(f"{path}: no poses (no ODOMETRY or LANDMARK line)")
    i64 = np.int64
    return PlanarGraph(
        path=path,
        pose_ids=np.array(pose_ids, dtype=i64),
        odometry=np.array(od, dtype=np.float64).reshape(-1, 3),
        odometry_cov=np.array(od_cov, dtype=np.float64).reshape(-1, 3, 3),
        odometry_lines=np.array(od_lines, dtype=i64),
        meas_pose=np.array(m_pose, dtype=i64),
        meas_landmark=np.array(m_lm, dtype=i64),
        meas_bearing_range=np.array(m_br, dtype=np.float64).reshape(-1, 2),
        meas_xy=np.array(m_xy, dtype=np.float64).reshape(-1, 2),
        meas_xy_cov=np.array(m_xycov, dtype=np.float64).reshape(-1, 2, 2),
        meas_gtsam_sigmas=np.array(m_sig, dtype=np.float64).reshape(-1, 2),
        meas_lines=np.array(m_lines, dtype=i64),
    )


# --- conversion into the paper's inputs and measurements ------------------------------------


def polar_covariance(xy: np.ndarray, cov_xy: np.ndarray) -> np.ndarray:
    """(K, 2, 2) covariance of (r, beta) from (K, 2) points and their (K, 2, 2) covariance:
    J Sigma J^T with J = d(r, beta)/d(x, y) = [[x/r, y/r], [-y/r^2, x/r^2]]."""
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    r = np.sqrt(r2)
    J = np.empty((len(xy), 2, 2))
    J[:, 0, 0], J[:, 0, 1] = x / r, y / r
    J[:, 1, 0], J[:, 1, 1] = -y / r2, x / r2
    R = J @ cov_xy @ np.swapaxes(J, 1, 2)
    return 0.5 * (R + np.swapaxes(R, 1, 2))


def measurement_covariances(g: PlanarGraph, model: MeasurementCovariance = "polar") -> np.ndarray:
    """(K, 2, 2) covariance of z = (r, beta) [m^2, m rad; m rad, rad^2] per measurement."""
    if model not in ("polar", "gtsam"):
        raise ValueError(f"measurement_covariance must be 'polar' or 'gtsam', got {model!r}")
    R = np.zeros((len(g.meas_lines), 2, 2))
    R[:, 0, 0] = g.meas_gtsam_sigmas[:, 1] ** 2
    R[:, 1, 1] = g.meas_gtsam_sigmas[:, 0] ** 2
    if model == "polar":
        has_xy = np.isfinite(g.meas_xy[:, 0])
        R[has_xy] = polar_covariance(g.meas_xy[has_xy], g.meas_xy_cov[has_xy])
    return R


def chord_inputs(odometry: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,) signed chord lengths [m] and (N,) yaw increments [rad] of Pose2 steps (N, 3)."""
    dx, dy, dth = odometry[:, 0], odometry[:, 1], odometry[:, 2]
    d = np.where(dx < 0, -1.0, 1.0) * np.hypot(dx, dy)
    return d, dth


@dataclass(frozen=True, slots=True)
class OdometryModel:
    """The per-step noise of the paper's inputs, derived from the file's covariances (module
    doc); ``roverslam.realdata.noise_for`` turns it into an ``OdometryNoise``."""

    sigma_d_m: float  # [m] per step, along the chord (median over the steps)
    sigma_yaw_rad: float  # [rad] per step, yaw increment (median)
    yaw_mode: str  # "increment": the file's dtheta are increments
    sigma_lateral_m: float  # [m] per step, dropped (no lateral input in the paper's model)
    spread: dict = field(default_factory=dict)  # min/max of the per-step sigmas


def odometry_model(g: PlanarGraph) -> OdometryModel:
    """``OdometryModel`` from the file's odometry covariances (module doc)."""
    if len(g.odometry) == 0:
        return OdometryModel(0.0, 0.0, "increment", 0.0)
    d, _ = chord_inputs(g.odometry)
    u = np.zeros((len(d), 3))
    moving = np.abs(d) > 0
    u[moving, 0] = g.odometry[moving, 0] / d[moving]
    u[moving, 1] = g.odometry[moving, 1] / d[moving]
    u[~moving, 0] = 1.0
    var_d = np.einsum("ni,nij,nj->n", u, g.odometry_cov, u)
    s_d, s_yaw = np.sqrt(var_d), np.sqrt(g.odometry_cov[:, 2, 2])
    lateral = np.stack([-u[:, 1], u[:, 0], np.zeros(len(u))], axis=1)
    s_lat = np.sqrt(np.einsum("ni,nij,nj->n", lateral, g.odometry_cov, lateral))
    return OdometryModel(
        sigma_d_m=float(np.median(s_d)),
        sigma_yaw_rad=float(np.median(s_yaw)),
        yaw_mode="increment",
        sigma_lateral_m=float(np.median(s_lat)),
        spread={
            "sigma_d_m": (float(s_d.min()), float(s_d.max())),
            "sigma_yaw_rad": (float(s_yaw.min()), float(s_yaw.max())),
        },
    )


def compose_pose2(odometry: np.ndarray) -> np.ndarray:
    """(N + 1, 3) poses from the origin composing the Pose2 steps (N, 3) exactly."""
    th = np.concatenate([[0.0], np.cumsum(odometry[:, 2])])
    c, s = np.cos(th[:-1]), np.sin(th[:-1])
    dx, dy = odometry[:, 0], odometry[:, 1]
    xy = np.concatenate(
        [[[0.0, 0.0]], np.cumsum(np.stack([c * dx - s * dy, s * dx + c * dy], 1), 0)]
    )
    return np.column_stack([xy, th])


def compose_paper(d: np.ndarray, dyaw: np.ndarray) -> np.ndarray:
    """(N + 1, 3) poses from the origin by the paper's model (midpoint heading, Eq. 6)."""
    th = np.concatenate([[0.0], np.cumsum(dyaw)])
    mid = th[:-1] + 0.5 * dyaw
    xy = np.concatenate(
        [[[0.0, 0.0]], np.cumsum(np.stack([d * np.cos(mid), d * np.sin(mid)], 1), 0)]
    )
    return np.column_stack([xy, th])


def conversion_report(g: PlanarGraph) -> dict[str, float]:
    """How far the paper's inputs are from the file's Pose2 steps (module doc)."""
    if len(g.odometry) == 0:
        return {}
    d, dth = chord_inputs(g.odometry)
    dx = np.where(g.odometry[:, 0] == 0, 1e-300, g.odometry[:, 0])
    dev = np.arctan(g.odometry[:, 1] / dx) - 0.5 * dth
    exact, paper = compose_pose2(g.odometry), compose_paper(d, dth)
    gap = np.hypot(*(exact[:, :2] - paper[:, :2]).T)
    return {
        "max_chord_heading_error_rad": float(np.max(np.abs(dev))),
        "max_lateral_step_error_m": float(np.max(np.abs(d * np.sin(dev)))),
        "max_dead_reckoning_gap_m": float(gap.max()),
        "final_dead_reckoning_gap_m": float(gap[-1]),
        "path_length_m": float(np.sum(np.abs(d))),
    }


# --- the dataset -----------------------------------------------------------------------------


@dataclass(frozen=True)
class GtsamDataset(InMemoryDataset):
    """A GTSAM example dataset as frames (module doc): the file's ids in the truth stream only."""

    name: str = ""
    graph: PlanarGraph | None = None  # the factors as GTSAM reads them (scoring, cross-checks)
    odometry_model: OdometryModel | None = None  # the noise of the paper's inputs, from the file
    measurement_covariance: str = "polar"
    conversion: dict = field(default_factory=dict)  # conversion_report of the odometry
    n_landmarks: int = 0  # distinct landmark ids in the file (truth stream)


def dataset_from_graph(
    g: PlanarGraph, name: str = "", measurement_covariance: MeasurementCovariance = "polar"
) -> GtsamDataset:
    """Frames from a parsed file: frame k is pose k of the chain (module doc)."""
    N = len(g.pose_ids)
    R = measurement_covariances(g, measurement_covariance)
    d, dth = chord_inputs(g.odometry)
    heading = np.cumsum(dth)
    heading = (heading + np.pi) % (2 * np.pi) - np.pi  # the "IMU" yaw: the summed increments
    per_pose: list[list[int]] = [[] for _ in range(N)]
    for m, k in enumerate(g.meas_pose):
        per_pose[int(k)].append(m)
    frames, truths, steps = [], [], []
    ref = OdometryStep(t=0.0, dt=0.0, distance=0.0, yaw=0.0)
    steps.append(ref)
    for k in range(N):
        t = k * _STEP_S
        if k == 0:
            odo: tuple[OdometryStep, ...] = (ref,)
        else:
            s = OdometryStep(t=t, dt=_STEP_S, distance=float(d[k - 1]), yaw=float(heading[k - 1]))
            odo = (s,)
            steps.append(s)
        obs = tuple(
            RangeBearing(
                t=t,
                range=float(g.meas_bearing_range[m, 1]),
                bearing=float(g.meas_bearing_range[m, 0]),
                covariance=R[m],
            )
            for m in per_pose[k]
        )
        ids = tuple(int(g.meas_landmark[m]) for m in per_pose[k])
        # real data have one set of measurements: it is both the "extracted" and the "ideal"
        frames.append(Frame(index=k, t=t, odometry=odo, observations=obs, ideal_observations=obs))
        truths.append(FrameTruth(index=k, observation_ids=ids, ideal_observation_ids=ids))
    return GtsamDataset(
        frames=tuple(frames),
        odometry_steps=tuple(steps),
        groundtruth=None,
        truths=tuple(truths),
        name=name,
        graph=g,
        odometry_model=odometry_model(g),
        measurement_covariance=measurement_covariance,
        conversion=conversion_report(g),
        n_landmarks=int(len(np.unique(g.meas_landmark))),
    )


def open_gtsam(
    spec: str,
    *,
    max_poses: int | None = None,
    measurement_covariance: MeasurementCovariance = "polar",
) -> GtsamDataset:
    """``roverslam.datasets.open("gtsam:victoria_park")``: ``spec`` is what follows
    ``gtsam:``, a name in ``EXAMPLES`` or a path to a file in the same format. ``max_poses``
    keeps a prefix of the run."""
    if max_poses is not None and max_poses < 1:
        raise ValueError("max_poses must be >= 1")
    name = spec.removeprefix("gtsam:")
    g = parse_planar_graph(example_file(name), max_poses=max_poses)
    return dataset_from_graph(g, name=name, measurement_covariance=measurement_covariance)


# --- range-only: Plaza1 / Plaza2 ---------------------------------------------------------------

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


__all__ = [
    "EXAMPLES",
    "GtsamDataset",
    "OdometryModel",
    "PLAZA",
    "PlanarGraph",
    "RangeOnlyData",
    "conversion_report",
    "dataset_from_graph",
    "example_file",
    "gtsam_data_folder",
    "measurement_covariances",
    "odometry_model",
    "open_gtsam",
    "open_plaza",
    "parse_planar_graph",
    "polar_covariance",
]
