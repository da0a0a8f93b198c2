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


def test_isam2_cost_settings_move_the_estimate_less_than_their_thresholds(short_traverse) -> None:
    """The partial relinearisation check and the 1 cm wildfire (GraphOptions, chain.py
    "Cost") give the online and smoothed poses of the exact settings (full check, GTSAM's
    1 mm wildfire) within a few times the wildfire threshold, with the walk and JCBB."""
    import dataclasses

    ds, epochs, _ = short_traverse
    q0 = ds.groundtruth.planar[0]
    fast = GraphOptions("isam2", "jcbb", landmark_walk_m=0.005)
    exact = dataclasses.replace(fast, partial_relinearization=False, wildfire=0.001)
    a = run_graph(epochs, q0, P0, OdometryNoise(), fast)
    b = run_graph(epochs, q0, P0, OdometryNoise(), exact)
    assert all(map(np.array_equal, a.associations, b.associations))
    atol_m = 0.03  # 3x the 1 cm wildfire threshold
    assert np.max(np.hypot(*(a.poses[:, :2] - b.poses[:, :2]).T)) < atol_m
    assert np.max(np.hypot(*(a.online[:, :2] - b.online[:, :2]).T)) < atol_m


@pytest.mark.parametrize("field", ["update_every", "relinearize_skip", "wildfire"])
def test_graph_options_refuse_values_out_of_range(field: str) -> None:
    with pytest.raises(ValueError, match=field):
        GraphOptions(**{field: 0 if field != "wildfire" else -1.0})


def test_dogleg_step_is_the_isam2_optimizer_and_reaches_gauss_newtons_estimate(
    short_traverse, monkeypatch
) -> None:
    """``optimizer="dogleg"`` builds iSAM2 with Powell's dogleg (common._isam2) and, on a
    well-posed traverse where Gauss-Newton converges, gives its associations and poses within
    the 1 cm wildfire's few times (graph_walk.md, "long_1km": where the two part ways)."""
    import dataclasses

    from roverslam.slam.graph import landmark
    from roverslam.slam.graph.common import _isam2

    assert "ISAM2DoglegParams" in repr(_isam2(optimizer="dogleg").params())
    built: list[str] = []  # the optimizer run_graph builds its iSAM2 with
    monkeypatch.setattr(landmark, "_isam2", lambda *a: built.append(a[3]) or _isam2(*a))
    assert "ISAM2GaussNewtonParams" in repr(_isam2().params())
    ds, epochs, _ = short_traverse
    q0 = ds.groundtruth.planar[0]
    gn = GraphOptions("isam2", "jcbb", landmark_walk_m=0.005)
    a = run_graph(epochs, q0, P0, OdometryNoise(), gn)
    b = run_graph(epochs, q0, P0, OdometryNoise(), dataclasses.replace(gn, optimizer="dogleg"))
    assert built == ["gauss-newton", "dogleg"]
    assert all(map(np.array_equal, a.associations, b.associations))
    assert np.max(np.hypot(*(a.poses[:, :2] - b.poses[:, :2]).T)) < 0.03


def test_graph_options_refuse_an_unknown_optimizer() -> None:
    with pytest.raises(ValueError, match="optimizer"):
        GraphOptions(optimizer="newton")  # type: ignore[arg-type]
