"""Exports as the composition root runs them: the ROS 2 bag's /odom and /tf are slam's dead
reckoning.

``datasets/exporters.py`` writes files and estimates nothing; here the bag gets the ``dr``
variant's odometry (slam/dead_reckoning.py, paper Eqs. 6-7, with the scenario's noise and slip
model as ``bench`` runs it), propagated sample by sample from the scenario's nominal start pose
(the mission's start and heading: no truth) with the scenario's P0. It reads the sensor stream
only, so every topic but ``/groundtruth*`` is the same bytes whatever the truth stream holds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from roverslam.datasets.config import Scenario
from roverslam.datasets.dataset import Dataset
from roverslam.datasets.errors import DatasetError
from roverslam.datasets.exporters import BagOdometry, export


def bag_odometry(dataset: Dataset) -> BagOdometry:
    """slam's dead reckoning after each of ``dataset.odometry``'s samples."""
    from roverslam.bench import initial_covariance, noise_from_scenario
    from roverslam.slam.dead_reckoning import DeadReckoning

    sc = dataset.scenario or Scenario()
    q0 = np.array([*sc.mission.start_m, np.deg2rad(sc.mission.start_heading_deg)])
    dr = DeadReckoning(q0, initial_covariance(sc), noise_from_scenario(sc))
    steps = dataset.odometry
    poses, covs = np.zeros((len(steps), 3)), np.zeros((len(steps), 3, 3))
    for k, s in enumerate(steps):
        dr.predict((s,))
        poses[k], covs[k] = dr.q, dr.P
    return BagOdometry(poses=poses, covariances=covs)


def export_dataset(dataset: Dataset, out: Path, format: str = "rosbag2", **options: Any) -> dict:
    """``roverslam export``: ``datasets.exporters.export``, the bag with ``bag_odometry``
    (``labels=True`` adds the truth's point labels on /groundtruth/labels). A
    dataset written without its point files (``generate --no-point-files``) has nothing to
    export: refused, naming it, rather than written as a bag or sequence without scans."""
    if getattr(dataset, "has_scans", True) is False:
        where = getattr(dataset, "root", None) or "the dataset"
        raise DatasetError(
            f"{where}: written without point files (generate --no-point-files); "
            "nothing to export: generate it again with its scans"
        )
    if format == "rosbag2":
        options = {"odometry": bag_odometry(dataset)} | options
    return export(dataset, out, format, **options)
