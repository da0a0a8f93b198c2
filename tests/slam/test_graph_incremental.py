"""``IncrementalGraph`` (slam/graph/incremental.py): ``run_graph``'s iSAM2 stepped one epoch
at a time gives its online poses and marginals bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from roverslam.slam.estimate import Epoch, epochs_from_frames
from roverslam.slam.graph import GraphOptions, IncrementalGraph, run_graph
from roverslam.slam.motion import OdometryNoise

from roverslam.synthetic import synthetic_dataset
from tests.slam.scoring import truth_ids

P0 = np.diag([0.1**2, 0.1**2, np.deg2rad(0.1) ** 2])


@pytest.fixture(scope="module")
def short_traverse():
    ds = synthetic_dataset(seed=3, n_epochs=25)
    return ds, epochs_from_frames(ds), truth_ids(ds)


@pytest.mark.parametrize(
    "options",
    [
        GraphOptions("isam2", "jcbb", landmark_walk_m=0.005),  # the loop's: JCBB, the walk
        GraphOptions("isam2", "nn", optimizer="dogleg"),
        GraphOptions("isam2", "oracle", update_every=3),  # batching needs no hold here
    ],
    ids=["jcbb-walk", "nn-dogleg", "oracle-batched"],
)
def test_stepping_gives_run_graphs_online_poses_bit_for_bit(short_traverse, options) -> None:
    ds, epochs, ids = short_traverse
    q0 = ds.groundtruth.planar[0]
    est = run_graph(epochs, q0, P0, OdometryNoise(), options, ids=ids)
    g = IncrementalGraph(q0, P0, OdometryNoise(), options)
    assert np.array_equal(g.pose, q0) and np.array_equal(g.cov, P0)  # before the first step
    poses, covs = [], []
    for k, ep in enumerate(epochs):
        g.step(ep, ids[k])
        poses.append(g.pose)
        covs.append(g.cov)
    assert g.n_steps == len(epochs) and g.landmarks == est.notes["landmarks"] > 0
    assert np.array_equal(np.array(poses), est.online)
    assert np.array_equal(np.array(covs), est.online_covariances)
    assert g.notes["guard_reseeds"] == est.notes["guard_reseeds"]
    # the online estimate is not the smoothed one: the comparison is with the filtered poses
    assert not np.array_equal(est.online, est.poses)


def test_the_stepper_refuses_lm_and_a_hold_it_cannot_end() -> None:
    q0 = np.zeros(3)
    with pytest.raises(ValueError, match="no online pose"):
        IncrementalGraph(q0, P0, OdometryNoise(), GraphOptions("lm"))
    o = GraphOptions("isam2", update_every=2, online_marginals=False)
    with pytest.raises(ValueError, match="update_every"):
        IncrementalGraph(q0, P0, OdometryNoise(), o)
    g = IncrementalGraph(q0, P0, OdometryNoise(), GraphOptions("isam2", "oracle"))
    with pytest.raises(ValueError, match="oracle"):
        g.step(Epoch(0.0, (), ()))
