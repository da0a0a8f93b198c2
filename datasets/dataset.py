"""The dataset interface every producer and consumer shares.

A ``Dataset`` is a lazy, indexable sequence of ``Frame``s (one per LIDAR epoch) plus streams
that span the whole run: proprioception, and ground truth as its own stream. Estimators read
frames (scans, observations, odometry); only scoring, and variants named ``oracle``, read the
truth stream: ``frame_truth(i)`` (true ids of the observations, point labels, the true pose),
``groundtruth`` and ``landmarks``.
On-disk datasets (``roverslam.datasets.open``) and in-memory ones (``InMemoryDataset``, used by
the pipeline and the tests) implement the same interface.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from .config import Scenario
from .records import FrameTruth, Landmark, OdometryStep, RangeBearing, Scan, Trajectory


@dataclass(frozen=True, slots=True)
class Frame:
    """One LIDAR epoch, as the rover sees it."""

    index: int  # 0-based frame number (the NNNNNN of velodyne/NNNNNN.bin)
    t: float  # [s] mission time of the scan (sweep start)
    odometry: tuple[OdometryStep, ...]  # proprioception samples in (t_previous_frame, t]
    observations: tuple[RangeBearing, ...]  # extracted from the scan's point cloud
    ideal_observations: tuple[RangeBearing, ...]  # the paper's ideal range/bearing sensor
    scan: Scan | None = field(default=None, repr=False)  # the point cloud, if the dataset has it


class Dataset(ABC, Sequence[Frame]):
    """A run: frames in time order, the proprioception stream, and ground truth apart."""

    @abstractmethod
    def __len__(self) -> int: ...

    @abstractmethod
    def __getitem__(self, i: int) -> Frame: ...  # type: ignore[override]

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self[i]

    @property
    @abstractmethod
    def odometry(self) -> tuple[OdometryStep, ...]:
        """Every proprioception sample of the run, in time order."""

    @property
    @abstractmethod
    def groundtruth(self) -> Trajectory | None:
        """True ``T_world_base`` at the frame times (None for real data without truth)."""

    @property
    @abstractmethod
    def landmarks(self) -> tuple[Landmark, ...]:
        """True rock centres and radii (empty when unknown)."""

    @property
    @abstractmethod
    def T_base_lidar(self) -> np.ndarray:
        """(4, 4) mount of the LIDAR on the rover base."""

    @property
    def scenario(self) -> Scenario | None:
        """The scenario that generated the data, when known."""
        return None

    def frame_truth(self, i: int, point_labels: bool = True) -> FrameTruth:
        """The truth stream at frame ``i`` (empty for data without truth); ``point_labels``
        False skips reading the per-point labels where that costs I/O."""
        return FrameTruth(index=int(i))

    @property
    def times(self) -> np.ndarray:
        """(N,) [s] frame times."""
        return np.array([self[i].t for i in range(len(self))], dtype=np.float64)

    @property
    def sensor_streams(self) -> frozenset[str]:
        """The sensor inputs the dataset carries, of ``odometry``, ``observations`` (the
        frames' range/bearing lists, empty ones included) and ``scans``: what a variant may
        need. Here: odometry when there are samples, observations, scans when the first frame
        has one; loaders that know better say so."""
        have = {"observations"}
        if len(self.odometry):
            have.add("odometry")
        if len(self) and self[0].scan is not None:
            have.add("scans")
        return frozenset(have)


@dataclass(frozen=True)
class InMemoryDataset(Dataset):
    """A dataset held in memory: what ``generate`` builds before writing, and what tests use.

    ``groundtruth`` and ``landmarks`` are fields under the interface's own names (a field
    with a default is a plain class attribute, so it stands in for the abstract property)."""

    frames: tuple[Frame, ...]
    odometry_steps: tuple[OdometryStep, ...]
    groundtruth: Trajectory | None = None
    landmarks: tuple[Landmark, ...] = ()
    mount: np.ndarray = field(default_factory=lambda: np.eye(4))
    source_scenario: Scenario | None = None
    truths: tuple[FrameTruth, ...] = ()  # aligned with ``frames`` (empty: no per-frame truth)

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, i: int) -> Frame:  # type: ignore[override]
        return self.frames[i]

    @property
    def odometry(self) -> tuple[OdometryStep, ...]:
        return self.odometry_steps

    @property
    def T_base_lidar(self) -> np.ndarray:
        return self.mount

    @property
    def scenario(self) -> Scenario | None:
        return self.source_scenario

    def frame_truth(self, i: int, point_labels: bool = True) -> FrameTruth:
        return self.truths[i] if self.truths else FrameTruth(index=int(i))
