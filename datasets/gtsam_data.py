"""Real planar SLAM data that ship with the GTSAM wheel: Victoria Park (``gtsam:victoria_park``)
as frames of the paper's inputs and measurements.

``open_gtsam("victoria_park")`` reads ``victoria_park.txt`` from the installed ``gtsam`` package's
``Data`` folder (the file ``gtsam.findExampleDataFile`` finds) and returns a ``GtsamDataset``:
one frame per pose, its odometry increment, and the landmark measurements taken there as the
paper's z = (r, beta). The file's landmark ids go to the truth stream only
(``FrameTruth.observation_ids``); there is no true trajectory (``groundtruth`` is None).

The file is parsed by ``datasets/gtsam_file.py`` (GTSAM's own rules); the range-only Plaza1 /
Plaza2 sets are read by ``datasets/range_only.py`` (both re-exported here).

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

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .dataset import Frame, InMemoryDataset
from .gtsam_file import (
    EXAMPLES,
    PlanarGraph,
    example_file,
    gtsam_data_folder,
    parse_planar_graph,
)
from .range_only import PLAZA, RangeOnlyData, open_plaza
from .records import FrameTruth, OdometryStep, RangeBearing

MeasurementCovariance = Literal["polar", "gtsam"]
_STEP_S = 1.0  # [s] nominal time between poses (the file has none)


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
