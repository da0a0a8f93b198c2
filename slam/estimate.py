"""What every estimator reads (epochs) and returns (an Estimate).

An ``Epoch`` is one LIDAR epoch as the rover sees it: the odometry samples since the previous
epoch and the range/bearing observations (or the scan). Built from ``Dataset`` frames, so the
estimators never see ground truth.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.dataset import Frame
from roverslam.datasets.records import OdometryStep, RangeBearing

Array = NDArray[np.float64]
ObservationKind = Literal["ideal", "extracted"]


@dataclass(frozen=True, slots=True)
class Epoch:
    """One LIDAR epoch: proprioception since the previous epoch, and the observations."""

    t: float  # [s] mission time of the epoch
    odometry: tuple[OdometryStep, ...]  # samples in (t_previous, t]
    observations: tuple[RangeBearing, ...]  # range/bearing, lidar at the rover's planar pose


def epochs_from_frames(
    frames: Iterable[Frame], observations: ObservationKind = "ideal"
) -> list[Epoch]:
    """Epochs from dataset frames, with the ideal or the point-cloud-extracted observations."""
    out = []
    for f in frames:
        obs = f.ideal_observations if observations == "ideal" else f.observations
        out.append(Epoch(t=float(f.t), odometry=tuple(f.odometry), observations=tuple(obs)))
    return out


@dataclass
class Estimate:
    """An estimator's output at the epoch times (world frame, planar)."""

    name: str
    times: Array  # (N,) [s] epoch times
    poses: Array  # (N, 3) (x [m], y [m], psi [rad]): the final estimate (smoothed for graphs)
    covariances: Array | None = None  # (N, 3, 3) vehicle covariance, world frame
    online: Array | None = None  # (N, 3) filtered estimate at each epoch (graphs; else = poses)
    online_covariances: Array | None = None  # (N, 3, 3) covariance of ``online``
    landmark_xy: Array = field(default_factory=lambda: np.zeros((0, 2)))  # (M, 2) [m]
    landmark_cov: Array = field(default_factory=lambda: np.zeros((0, 2, 2)))  # (M, 2, 2)
    landmark_source: Array = field(default_factory=lambda: np.zeros(0, np.int64))  # (M,)
    # ``landmark_source``: the landmark_id of the observation that created each map landmark
    # (-1 when unknown); carried for metrics only, never read by the estimator unless oracle.
    nis: Array = field(default_factory=lambda: np.zeros(0))  # (K,) NIS of each update
    nis_dof: Array = field(default_factory=lambda: np.zeros(0, np.int64))  # (K,) its dof
    runtime_s: float = 0.0  # wall time of the estimation itself
    n_steps: int = 0  # epochs processed
    notes: dict = field(default_factory=dict)  # per-variant facts (associations, options)
