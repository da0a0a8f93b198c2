"""The truth stream stays apart: no estimator input carries it, and what the scenario states
about the sensor (sigma_beta) is what a written dataset holds."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import roverslam.datasets as rd
from roverslam.datasets.config import Scenario
from roverslam.datasets.dataset import Frame
from roverslam.datasets.format import write_dataset
from roverslam.datasets.geometry import wrap_angle
from roverslam.datasets.records import FrameTruth, OdometryStep, RangeBearing, Scan

from roverslam.synthetic import synthetic_dataset

# names that would smuggle the simulator's truth into what an estimator reads
FORBIDDEN_FIELDS = frozenset(
    {
        "id",
        "ids",
        "label",
        "labels",
        "point_labels",
        "landmark_id",
        "landmark_ids",
        "rock_id",
        "observation_ids",
        "ideal_observation_ids",
        "truth",
        "true_pose",
        "pose",
        "T_world_base",
        "T_world_lidar",
        "slip",
    }
)
FORBIDDEN_PARTS = ("label", "truth", "true", "landmark_id", "world")


@pytest.mark.parametrize("record", [Scan, RangeBearing, OdometryStep, Frame])
def test_no_estimator_input_carries_truth(record: type) -> None:
    names = {f.name for f in dataclasses.fields(record)}
    assert not names & FORBIDDEN_FIELDS, f"{record.__name__} carries {names & FORBIDDEN_FIELDS}"
    for name in names:
        assert not any(part in name.lower() for part in FORBIDDEN_PARTS), (record, name)


def test_the_truth_record_holds_what_the_inputs_may_not() -> None:
    # the guard above means something only while the truth has a place of its own
    names = {f.name for f in dataclasses.fields(FrameTruth)}
    assert {"observation_ids", "ideal_observation_ids", "point_labels", "T_world_base"} <= names
    assert names - {"index"} <= FORBIDDEN_FIELDS


def _sigma_beta_dataset(tmp_path: Path, sigma_beta_deg: float) -> rd.Dataset:
    sc = Scenario.model_validate(
        {
            "name": f"beta{sigma_beta_deg}",
            "site": {"rocks": {"count": 800}},
            "sensors": {"lidar": {"sigma_beta_deg": sigma_beta_deg, "sigma_r_m": 0.01}},
        }
    )
    mem = synthetic_dataset(
        sc, seed=2, n_epochs=3, scans=True, scan_kwargs={"n_rings": 4, "n_azimuth": 24}
    )
    out = tmp_path / f"beta{sigma_beta_deg}"
    write_dataset(mem, out, sc, seed=2)
    return rd.open(out)


def _bearing_errors(ds: rd.Dataset) -> np.ndarray:
    """Ideal bearings minus the truth's (base pose and rock centre, both from the truth)."""
    centres = {r.id: r.centre for r in ds.landmarks}
    err = []
    for frame in ds:
        truth = ds.frame_truth(frame.index)
        T = truth.T_world_base
        heading = math.atan2(T[1, 0], T[0, 0])
        for z, lid in zip(frame.ideal_observations, truth.ideal_observation_ids, strict=True):
            c = centres[lid]
            b = math.atan2(c[1] - T[1, 3], c[0] - T[0, 3]) - heading
            err.append(float(wrap_angle(z.bearing - b)))
    return np.array(err)


@pytest.mark.slow
def test_a_written_dataset_holds_the_scenarios_sigma_beta(tmp_path: Path) -> None:
    spreads = {}
    for sigma_deg in (0.3, 3.0):
        ds = _sigma_beta_dataset(tmp_path, sigma_deg)
        sigma = math.radians(sigma_deg)
        covs = [z.covariance for f in ds for z in f.ideal_observations]
        assert covs
        for c in covs:
            np.testing.assert_allclose(c, np.diag([0.01**2, sigma**2]), rtol=1e-12)
        err = _bearing_errors(ds)
        # the sample std of n normal draws: relative standard error 1/sqrt(2n), here < 6 %;
        # 30 % is > 5 standard errors
        assert len(err) >= 150
        assert np.std(err) == pytest.approx(sigma, rel=0.30)
        spreads[sigma_deg] = np.std(err)
        assert ds.odometry[0].t == 0.0 and ds.odometry[0].dt == 0.0
        assert ds.odometry[0].distance == 0.0
    assert spreads[3.0] > 5.0 * spreads[0.3]
