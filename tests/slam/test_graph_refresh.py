"""The batch re-elimination of the landmark graphs' iSAM2 on dense rock fields (GraphOptions
``refresh_every``, ``refresh_min_obs``; chain.py "Re-elimination"): it fires only after the
updates that bring that many landmark factors, keeps the associations and the estimate within
the wildfire threshold, and rebuilds a smaller Bayes tree than the incremental one."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from roverslam.slam.estimate import epochs_from_frames
from roverslam.slam.graph import GraphOptions, run_graph
from roverslam.slam.graph.landmark import _pass
from roverslam.slam.motion import OdometryNoise

from roverslam.synthetic import synthetic_dataset
from tests.slam.scoring import truth_ids

P0 = np.diag([0.1**2, 0.1**2, np.deg2rad(0.1) ** 2])
JCBB = GraphOptions("isam2", "jcbb", landmark_walk_m=0.005)


@pytest.fixture(scope="module")
def short_traverse():
    ds = synthetic_dataset(seed=3, n_epochs=25)
    return ds, epochs_from_frames(ds), truth_ids(ds)


def _run(short_traverse, o: GraphOptions, oracle: bool = False):
    ds, epochs, ids = short_traverse
    return run_graph(
        epochs, ds.groundtruth.planar[0], P0, OdometryNoise(), o, ids=ids if oracle else None
    )


def test_the_default_does_not_fire_below_refresh_min_obs(short_traverse) -> None:
    """The synthetic traverse's updates bring fewer landmark factors than the default
    ``refresh_min_obs``: the run is the one without re-elimination, bit for bit."""
    _, epochs, _ = short_traverse
    assert max(len(e.observations) for e in epochs) < JCBB.refresh_min_obs
    a = _run(short_traverse, JCBB)
    b = _run(short_traverse, dataclasses.replace(JCBB, refresh_every=0))
    assert a.notes["refreshed"] == [] and b.notes["refreshed"] == []
    assert np.array_equal(a.poses, b.poses) and np.array_equal(a.online, b.online)
    assert np.array_equal(a.covariances, b.covariances)


@pytest.mark.parametrize("oracle", [False, True])
def test_re_elimination_fires_every_nth_dense_update_and_keeps_the_estimate(
    short_traverse, oracle: bool
) -> None:
    """With ``refresh_min_obs`` 1 every update with a landmark factor counts: iSAM2 is
    rebuilt after every 4th, the associations stay, and the online and smoothed poses stay
    within a few times the 1 cm wildfire threshold (the rebuilt iSAM2's step is the whole
    Gauss-Newton step, the incremental one's stops below the threshold)."""
    o = dataclasses.replace(JCBB, association="oracle") if oracle else JCBB
    a = _run(short_traverse, dataclasses.replace(o, refresh_every=4, refresh_min_obs=1), oracle)
    b = _run(short_traverse, dataclasses.replace(o, refresh_every=0), oracle)
    fired = a.notes["refreshed"]
    assert len(fired) >= 4 and np.all(np.diff(fired) >= 4)
    assert b.notes["refreshed"] == []
    assert all(map(np.array_equal, a.associations, b.associations))
    atol_m = 0.03
    assert np.max(np.hypot(*(a.poses[:, :2] - b.poses[:, :2]).T)) < atol_m
    assert np.max(np.hypot(*(a.online[:, :2] - b.online[:, :2]).T)) < atol_m
    diag = [np.diagonal(e.covariances, axis1=1, axis2=2) for e in (a, b)]
    np.testing.assert_allclose(*diag, rtol=0.02)  # the marginals at the linearisation points


def _cached_doubles(isam) -> int:
    """The doubles of the Bayes tree's cliques, a conditional and a dense cached factor of
    its separator each (Cholesky), read from ``ISAM2.dot()``'s clique labels."""
    total = 0
    for m in re.finditer(r'label="([^"]*)"', isam.dot()):
        front, _, sep = m.group(1).partition(":")
        dim = [
            sum(3 if k.strip().startswith("x") else 2 for k in part.split(",") if k.strip())
            for part in (front, sep)
        ]
        total += (dim[1] + 1) ** 2 + dim[0] * (dim[0] + dim[1])
    return total


def test_the_rebuilt_bayes_tree_is_smaller_than_the_incremental_one(short_traverse) -> None:
    """After the last epoch's rebuild the Bayes tree holds fewer doubles than the incremental
    tree of the same factors (docs/design/graph_walk.md, "Re-elimination")."""
    ds, epochs, _ = short_traverse
    n = 24  # the rebuild after every update from epoch 1 on with refresh_every 1
    args = (epochs[:n], ds.groundtruth.planar[0], P0, OdometryNoise(), "isam2", None)
    on, _ = _pass(*args, dataclasses.replace(JCBB, refresh_every=1, refresh_min_obs=1))
    off, _ = _pass(*args, dataclasses.replace(JCBB, refresh_every=0))
    assert on.refreshed[-1] == n - 1
    assert _cached_doubles(on.isam) < _cached_doubles(off.isam)


@pytest.mark.parametrize("kw", [{"refresh_every": -1}, {"refresh_min_obs": 0}])
def test_graph_options_refuse_a_bad_refresh(kw) -> None:
    with pytest.raises(ValueError, match="refresh"):
        GraphOptions(**kw)


def test_a_fresh_isam2_tries_cholesky_in_colamds_ordering_before_qr(monkeypatch) -> None:
    """Where Cholesky in the constrained ordering is declared indeterminate, the fresh iSAM2
    (chain.py ``_fresh``, module doc "Factorization") is Cholesky in COLAMD's own ordering,
    not QR; QR comes only where that fails too."""
    import types

    import gtsam
    from gtsam.symbol_shorthand import X
    from roverslam.slam.graph import chain

    made = []

    class Picky:  # an iSAM2 whose Cholesky refuses a constrained ordering (``fail_plain``)
        def __init__(self, isam, f: str, fail_plain: bool) -> None:
            self.isam, self.f, self.fail_plain = isam, f, fail_plain

        def update(self, graph, values, remove, last=None):
            made.append((self.f, last is not None))
            if self.f == "CHOLESKY" and (last is not None or self.fail_plain):
                raise RuntimeError("Indeterminate linear system")
            return self.isam.update(graph, values, remove, last)

    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    noise = gtsam.noiseModel.Isotropic.Sigma(3, 0.1)
    graph.add(gtsam.PriorFactorPose2(X(0), gtsam.Pose2(), noise))
    graph.add(gtsam.BetweenFactorPose2(X(0), X(1), gtsam.Pose2(1.0, 0.0, 0.0), noise))
    values.insert(X(0), gtsam.Pose2())
    values.insert(X(1), gtsam.Pose2(1.0, 0.0, 0.0))
    last = gtsam.KeyGroupMap()
    last.insert2(X(1), 1)
    run = types.SimpleNamespace(o=GraphOptions(), factors=0)
    for fail_plain, want in [(False, "CHOLESKY"), (True, "QR")]:
        made.clear()
        real = chain._isam2
        monkeypatch.setattr(
            chain, "_isam2", lambda *a, fp=fail_plain, real=real: Picky(real(*a), a[-1], fp)
        )
        fresh, f = chain._Chain._fresh(run, graph, values, "gauss-newton", last)  # type: ignore[arg-type]
        monkeypatch.undo()
        assert f == want
        tried = [("CHOLESKY", True), ("CHOLESKY", False)] + ([("QR", True)] if fail_plain else [])
        assert made == tried
        assert fresh.isam.calculateEstimatePose2(X(1)).x() == pytest.approx(1.0)


def test_dense_final_landmark_marginals_come_from_a_colamd_tree(short_traverse) -> None:
    """On a dense rock field (``_Chain.dense``) iSAM2's final landmark marginals come from a
    tree rebuilt in COLAMD's ordering, one per key (landmark.py ``_isam2_solve``), where the
    root joint of every landmark hangs each walk chain's subtree off that root: the same
    marginals (the same linear system) from a smaller tree, and the same estimate."""
    from roverslam.slam.graph.landmark import _estimate

    ds, epochs, _ = short_traverse
    args = (epochs, ds.groundtruth.planar[0], P0, OdometryNoise(), "isam2", None)
    o = dataclasses.replace(JCBB, refresh_every=4, refresh_min_obs=1)
    runs = [_pass(*args, o)[0] for _ in range(2)]
    assert all(r.dense for r in runs)
    runs[0].dense = False  # the root joint's path, as on a sparse traverse
    root, fresh = (_estimate(r, "isam2", "isam2", o, 0.0) for r in runs)
    assert len(root.landmark_xy) > 10
    assert np.array_equal(root.poses, fresh.poses)
    assert np.array_equal(root.landmark_xy, fresh.landmark_xy)
    np.testing.assert_allclose(fresh.landmark_cov, root.landmark_cov, rtol=1e-6, atol=1e-12)
    assert _cached_doubles(runs[1].isam) < _cached_doubles(runs[0].isam)


def test_dense_lm_marginals_are_taken_per_key_and_free_the_pass_tree(
    short_traverse, monkeypatch
) -> None:
    """On a dense rock field LM's marginals come one per key from a tree of COLAMD's
    ordering (landmark.py ``_lm_solve``), not from one joint of every pose and landmark: the
    same marginals, the same estimate; the pass's iSAM2 is freed before LM."""
    from roverslam.slam.graph import landmark
    from roverslam.slam.graph.landmark import _estimate

    joints = []
    real = landmark.marginal_blocks
    monkeypatch.setattr(
        landmark, "marginal_blocks", lambda *a: joints.append(len(a[1])) or real(*a)
    )

    ds, epochs, _ = short_traverse
    args = (epochs, ds.groundtruth.planar[0], P0, OdometryNoise(), "lm", None)
    o = dataclasses.replace(JCBB, solver="lm", refresh_every=4, refresh_min_obs=1)
    runs = [_pass(*args, o)[0] for _ in range(2)]
    assert all(r.dense and r.isam is not None for r in runs)
    runs[0].dense = False  # one joint, as on a sparse traverse
    joint, per_key = (_estimate(r, "lm", "lm", o, 0.0) for r in runs)
    assert len(joints) == 1 and runs[1].isam is None  # the joint for the first run only
    assert np.array_equal(joint.poses, per_key.poses)
    np.testing.assert_allclose(per_key.landmark_cov, joint.landmark_cov, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(per_key.covariances, joint.covariances, rtol=1e-6, atol=1e-12)


def test_lm_from_dead_reckoning_marks_a_dense_run_too(short_traverse) -> None:
    """LM with the oracle from dead reckoning has no iSAM2 in its pass; a dense update still
    marks the run dense, so its marginals take the per-key path."""
    ds, epochs, ids = short_traverse
    o = dataclasses.replace(JCBB, solver="lm", association="oracle", refresh_min_obs=1)
    run, _ = _pass(epochs, ds.groundtruth.planar[0], P0, OdometryNoise(), "lm", ids, o)
    assert run.isam is None and run.dense


def test_a_fresh_isam2_returns_the_freed_heap_around_its_build(monkeypatch) -> None:
    """``_fresh`` hands the C heap's free pages back before each try (common.py
    ``release_freed_memory``, a no-op without glibc) and marks the epoch for another at its
    end (``built``); the call itself is harmless."""
    import types

    import gtsam
    from gtsam.symbol_shorthand import X
    from roverslam.slam.graph import chain, common

    common.release_freed_memory()
    calls = []
    monkeypatch.setattr(chain, "release_freed_memory", lambda: calls.append(1))
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    graph.add(gtsam.PriorFactorPose2(X(0), gtsam.Pose2(), gtsam.noiseModel.Isotropic.Sigma(3, 1)))
    values.insert(X(0), gtsam.Pose2())
    run = types.SimpleNamespace(o=GraphOptions(), factors=0)
    fresh, f = chain._Chain._fresh(run, graph, values, "gauss-newton")  # type: ignore[arg-type]
    assert calls == [1] and run.built and f == "CHOLESKY" and fresh.size() == 1


def test_the_copied_factors_do_not_keep_the_old_isam2_alive() -> None:
    """``factors_and_point`` copies iSAM2's factors and linearisation point: the binding's own
    references keep the iSAM2 (its Bayes tree) alive, so a rebuild holding them built the
    fresh tree beside the old one."""
    import sys

    import gtsam
    from gtsam.symbol_shorthand import X
    from roverslam.slam.graph.chain import factors_and_point

    isam = gtsam.ISAM2()
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    graph.add(gtsam.PriorFactorPose2(X(0), gtsam.Pose2(), gtsam.noiseModel.Isotropic.Sigma(3, 1)))
    values.insert(X(0), gtsam.Pose2(1.0, 2.0, 0.3))
    isam.update(graph, values)
    refs = sys.getrefcount(isam)
    factors, lin = factors_and_point(isam)
    assert sys.getrefcount(isam) == refs
    assert factors.size() == 1 and lin.atPose2(X(0)).x() == 1.0
    held = isam.getFactorsUnsafe()  # the binding's reference, for contrast
    assert sys.getrefcount(isam) == refs + 1 and held.size() == 1
