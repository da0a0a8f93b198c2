"""Rock observations re-detected in a dataset's scans by a perception method: what
``roverslam bench --observations rocks:NAME`` runs the variants on.

Each frame's scan is levelled with the IMU's roll and pitch at the scan time and its detections
moved from the LIDAR to the rover base, as ``roverslam generate`` extracts the observations it
records (``attitude_at``, ``level_from_attitude``, ``offset_from_attitude``; the built-in
extractor ``ours-rocks`` so reproduces the recorded ``extracted`` observations), then turned into
range/bearing observations (``perception.landmarks.to_range_bearing``). The method gets the
sensor stream only (``PerceptionInputs``: the scan, the levelling, the sensor model, the mount
height); the truth's point labels are read apart, by ``detected_ids``, for the scoring and the
``*-oracle`` variants.
"""

from __future__ import annotations

import time
from dataclasses import InitVar, dataclass, field, replace
from typing import Any

import numpy as np

from roverslam.datasets.dataset import Dataset, Frame
from roverslam.datasets.errors import ConfigError, DatasetError
from roverslam.datasets.records import RangeBearing
from roverslam.perception.landmarks import ExtractParams
from roverslam.perception_methods import PerceptionMethodSpec, perception_inputs, registry

PREFIX = "rocks:"  # --observations rocks:NAME: NAME a rock detector of the perception registry


def detector_name(observations: str) -> str | None:
    """NAME of ``rocks:NAME``, None for the recorded observations (extracted, ideal)."""
    return observations[len(PREFIX) :] if observations.startswith(PREFIX) else None


def rock_detectors() -> list[str]:
    """The names ``rocks:NAME`` takes: the registry's rock detectors (built-in, plug-in)."""
    return [n for n, s in registry().items() if s.kind == "rocks"]


def detector_spec(observations: str) -> PerceptionMethodSpec:
    """The spec of ``rocks:NAME``; a ConfigError naming --observations and the valid names
    when NAME is no rock detector, or the method cannot run here (a module it needs)."""
    name = detector_name(observations) or ""
    s = registry().get(name)
    if s is None or s.kind != "rocks":
        names = ", ".join(PREFIX + n for n in rock_detectors())
        raise ConfigError(
            f"--observations: {observations!r}: {name!r} is not a rock detector of the "
            f"perception registry (one of {names}; a plug-in's: --perception-plugin)"
        )
    why = s.missing()
    if why is not None:
        raise ConfigError(f"--observations: {observations!r} cannot run here: {why}")
    return s


def detector_json(s: PerceptionMethodSpec) -> dict[str, Any]:
    """How metrics.json's ``options.detector`` records the method (its options included)."""
    return {
        "name": s.name,
        "description": s.description,
        "source": s.source,
        "entry_point": s.entry_point,
        "options": s.options_json(),
    }


@dataclass
class Redetector:
    """A rock detector run on each frame of one dataset; keeps each observation's support
    (its returns' indices in the scan) for ``detected_ids``, and the method's time."""

    spec: PerceptionMethodSpec
    dataset: InitVar[Dataset]  # read for the sensor side only: scans, odometry, mount, LIDAR
    supports: dict[int, list[np.ndarray]] = field(default_factory=dict)  # frame -> supports
    time_s: float = 0.0  # the method's own time over the frames [s]

    def __post_init__(self, dataset: Dataset) -> None:
        from roverslam.datasets.config import Scenario
        from roverslam.scan_pipeline import lidar_for, site_prior

        if "scans" not in dataset.sensor_streams:
            raise DatasetError(
                f"--observations {PREFIX}{self.spec.name}: the dataset has no scans (velodyne/) "
                "to detect rocks in; generate it with its point files"
            )
        scenario = dataset.scenario or Scenario()
        if isinstance(self.spec.options, ExtractParams):  # the dataset's site as its prior
            self.spec = replace(self.spec, options=site_prior(self.spec.options, scenario))
        self.method = self.spec.make()
        self.model = lidar_for(scenario, None)
        self.mount = np.asarray(dataset.T_base_lidar)
        self.odometry = tuple(dataset.odometry)
        self.odometry_t = np.array([s.t for s in self.odometry])
        opts = self.spec.options  # the floors of to_range_bearing: the extractor's own
        self.params = opts if isinstance(opts, ExtractParams) else ExtractParams()

    def __call__(self, frame: Frame) -> tuple[RangeBearing, ...]:
        """The frame's observations: its scan levelled with the IMU's roll and pitch at the
        scan time, the detections at the base (``extract_observations``' steps)."""
        from roverslam.generate import attitude_at
        from roverslam.perception.landmarks import (
            level_from_attitude,
            offset_from_attitude,
            to_range_bearing,
        )

        scan = frame.scan
        if scan is None:
            raise DatasetError(
                f"--observations {PREFIX}{self.spec.name}: frame {frame.index} has no scan"
            )
        roll, pitch = attitude_at(self.odometry, frame.t, self.odometry_t)  # the IMU's
        T_lev = level_from_attitude(roll, pitch, self.mount)
        off = offset_from_attitude(roll, pitch, self.mount)
        t0 = time.perf_counter()
        dets = list(
            self.method(perception_inputs(scan, T_lev, self.model, float(self.mount[2, 3])))
        )
        self.time_s += time.perf_counter() - t0
        self.supports[frame.index] = [np.asarray(d.support, np.int64) for d in dets]
        return tuple(to_range_bearing(d, scan.t, self.params, off) for d in dets)

    def summary(self) -> dict[str, Any]:
        """metrics.json's record of the run's detector: the spec, detections and time."""
        n = sum(len(v) for v in self.supports.values())
        return detector_json(self.spec) | {"detections": n, "time_s": self.time_s}


def detected_ids(
    dataset: Dataset, supports: dict[int, list[np.ndarray]]
) -> list[tuple[int | None, ...]]:
    """The truth stream's rock id of each re-detected observation, per frame: the majority
    point label of its support (``observation_ids``, as ``generate`` records its own), None
    each where the frame has no point labels. Scoring and oracle side only."""
    from roverslam.perception.evaluation import observation_ids

    out = []
    for i in range(len(dataset)):
        sup = supports.get(i, [])
        labels = dataset.frame_truth(i).point_labels if sup else None
        out.append(observation_ids(sup, labels) if labels is not None else (None,) * len(sup))
    return out
