"""What every estimator reads (epochs) and returns (an Estimate).

An ``Epoch`` is one LIDAR epoch as the rover sees it: the odometry samples since the previous
epoch and the range/bearing observations (or the scan). Built from ``Dataset`` frames, so the
estimators never see ground truth.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.dataset import Frame
from roverslam.datasets.records import OdometryStep, RangeBearing, Scan

Array = NDArray[np.float64]
ObservationKind = Literal["ideal", "extracted"]


@dataclass(frozen=True, slots=True)
class Epoch:
    """One LIDAR epoch: proprioception since the previous epoch, and the observations."""

    t: float  # [s] mission time of the epoch
    odometry: tuple[OdometryStep, ...]  # samples in (t_previous, t]
    observations: tuple[RangeBearing, ...]  # range/bearing, lidar at the rover's planar pose


@dataclass(frozen=True)
class EstimatorInputs:
    """What a plug-in estimator is given (``estimate(inputs) -> Estimate``): the sensor stream
    and the run's settings, the same that the built-ins get; never the truth.

    The start ``q0`` is the run's (a draw from ``P0`` around the mission's start, seeded), so
    every variant of a run starts from the same pose."""

    name: str  # the variant's name, for ``Estimate.name``
    epochs: tuple[Epoch, ...]  # odometry, IMU and range/bearing observations per LIDAR epoch
    q0: Array  # (3,) start pose (x [m], y [m], psi [rad]), world frame
    P0: Array  # (3, 3) its covariance
    noise: Any  # slam/motion.py OdometryNoise: the odometry and IMU noise (and slip) model
    association: str  # the run's association setting (nn | jcbb); plug-ins associate themselves
    seed: int  # for any random choice (numpy.random.default_rng(seed))
    T_base_lidar: Array  # (4, 4) the LIDAR's mount on the rover base
    scans: Sequence[Scan] | None = None  # aligned with ``epochs``; None unless the spec needs
    options: Any = None  # the variant's options (its VariantSpec.options)
    sensors: Any = None  # the scenario sensor settings (datasets/config/), None if unknown


def epoch_from_frame(frame: Frame, observations: ObservationKind = "ideal") -> Epoch:
    """The epoch of one dataset frame, with the ideal or the point-cloud-extracted
    observations (the one place that chooses between them)."""
    obs = frame.ideal_observations if observations == "ideal" else frame.observations
    return Epoch(t=float(frame.t), odometry=tuple(frame.odometry), observations=tuple(obs))


def epochs_from_frames(
    frames: Iterable[Frame], observations: ObservationKind = "ideal"
) -> list[Epoch]:
    """Epochs from dataset frames (``epoch_from_frame``)."""
    return [epoch_from_frame(f, observations) for f in frames]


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
    associations: list[NDArray[np.int64]] = field(default_factory=list)  # per epoch, (m_k,):
    # the map landmark (index into ``landmark_xy``) each observation was associated with, -1
    # when rejected, clutter or never confirmed (a confirmed tentative's earlier sightings are
    # mapped to its landmark retroactively); empty for estimators without landmarks
    nis: Array = field(default_factory=lambda: np.zeros(0))  # (K,) NIS of each update
    nis_dof: Array = field(default_factory=lambda: np.zeros(0, np.int64))  # (K,) its dof
    nis_epoch: Array = field(default_factory=lambda: np.zeros(0, np.int64))  # (K,) its epoch
    slip: Array | None = None  # (N, 2) slip-state estimate and its sigma per epoch (ekf-slip)
    runtime_s: float = 0.0  # wall time of the estimation itself
    n_steps: int = 0  # epochs processed
    notes: dict = field(default_factory=dict)  # per-variant facts (association, gates, counts)


class EstimationError(RuntimeError):
    """An estimator cannot go on (e.g. a singular innovation covariance); the message names the
    epoch index and its time."""


def epoch_error(what: str, k: int, t: float) -> EstimationError:
    """``EstimationError`` naming epoch ``k`` at mission time ``t`` [s]."""
    return EstimationError(f"{what} at epoch {k} (t = {t:.3f} s)")


def finite_observations(obs: Sequence[RangeBearing]) -> NDArray[np.int64]:
    """Indices of the observations whose range, bearing and covariance are all finite."""
    keep = [
        i
        for i, o in enumerate(obs)
        if np.isfinite(o.range) and np.isfinite(o.bearing) and np.all(np.isfinite(o.covariance))
    ]
    return np.array(keep, dtype=np.int64)


Ids = Sequence[Sequence[int | None]]  # per epoch, per observation: a true landmark id or None


def check_ids(ids: Ids | None, epochs: Sequence[Epoch], association: str) -> None:
    """``ids`` must be given (aligned with ``epochs`` and their observations) iff oracle."""
    if association == "oracle":
        if ids is None:
            raise ValueError("association='oracle' needs ids (the truth stream's landmark ids)")
        if len(ids) != len(epochs) or any(
            len(i) != len(e.observations) for i, e in zip(ids, epochs, strict=True)
        ):
            raise ValueError("ids must align with epochs and each epoch's observations")
    elif association not in ("nn", "jcbb"):
        raise ValueError(f"association must be 'oracle', 'nn' or 'jcbb', got {association!r}")
