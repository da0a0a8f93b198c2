"""The landmark walk's size in the factor graphs (docs/design/graph_walk.md): one variable per
re-observation, the count that drives the graphs' time and memory at scale."""

from __future__ import annotations

import numpy as np
import pytest
from roverslam.slam.estimate import epochs_from_frames
from roverslam.slam.graph import GraphOptions, run_graph
from roverslam.slam.motion import OdometryNoise

from roverslam.synthetic import synthetic_dataset
from tests.slam.scoring import truth_ids

P0 = np.diag([0.1**2, 0.1**2, np.deg2rad(0.1) ** 2])


@pytest.fixture(scope="module")
def short_traverse():
    ds = synthetic_dataset(seed=3, n_epochs=25)
    return ds, epochs_from_frames(ds), truth_ids(ds)


@pytest.mark.parametrize("walk_m", [0.0, 0.005])
def test_walk_variables_are_one_per_re_observation(short_traverse, walk_m: float) -> None:
    """With the oracle every observation of a rock is a factor; each one after the rock's
    first epoch goes on a new walk variable (none without the walk)."""
    ds, epochs, ids = short_traverse
    q0 = ds.groundtruth.planar[0]
    o = GraphOptions("isam2", "oracle", online_marginals=False, landmark_walk_m=walk_m)
    est = run_graph(epochs, q0, P0, OdometryNoise(), o, ids=ids)
    first: dict[int, int] = {}
    re_observations = 0
    for k, e in enumerate(ids):
        for i in {int(i) for i in e if i is not None}:
            if i in first:
                re_observations += first[i] != k
            else:
                first[i] = k
    assert re_observations >= 50  # the case is not empty
    assert est.notes["landmarks"] == len(first)
    assert est.notes["walk_variables"] == (re_observations if walk_m > 0.0 else 0)
    assert len(est.poses) == len(epochs)
