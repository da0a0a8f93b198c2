"""The landmark graphs' elimination (GraphOptions ``factorization``, chain.py "Factorization"):
Cholesky and QR give the same estimate, an indeterminate Cholesky update is eliminated anew,
and the marginals taken from one joint of the root (common.marginal_blocks) are GTSAM's."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from gtsam.symbol_shorthand import X
from roverslam.slam.estimate import EstimationError, epochs_from_frames
from roverslam.slam.graph import GraphOptions, run_graph
from roverslam.slam.motion import OdometryNoise

from roverslam.synthetic import synthetic_dataset

P0 = np.diag([0.1**2, 0.1**2, np.deg2rad(0.1) ** 2])
JCBB = GraphOptions("isam2", "jcbb", landmark_walk_m=0.005)


@pytest.fixture(scope="module")
def short_traverse():
    ds = synthetic_dataset(seed=3, n_epochs=25)
    return ds, epochs_from_frames(ds)


def _run(short_traverse, o: GraphOptions):
    ds, epochs = short_traverse
    return run_graph(epochs, ds.groundtruth.planar[0], P0, OdometryNoise(), o)


def test_cholesky_is_the_default_and_gives_qrs_estimate(short_traverse) -> None:
    """The same associations, poses and marginals as QR within round-off (the two differ in
    the order of their sums only), for iSAM2 and for LM's marginals."""
    assert JCBB.factorization == "CHOLESKY"
    for solver in ("isam2", "lm"):
        chol = dataclasses.replace(JCBB, solver=solver)
        a = _run(short_traverse, chol)
        b = _run(short_traverse, dataclasses.replace(chol, factorization="QR"))
        assert all(map(np.array_equal, a.associations, b.associations))
        assert np.allclose(a.poses, b.poses, rtol=0.0, atol=1e-6)
        assert np.allclose(a.covariances, b.covariances, rtol=1e-5, atol=1e-12)
        assert np.allclose(a.landmark_cov, b.landmark_cov, rtol=1e-5, atol=1e-12)
        assert a.notes["refactored"] == []


def test_graph_options_refuse_an_unknown_factorization() -> None:
    with pytest.raises(ValueError, match="factorization"):
        GraphOptions(factorization="LU")  # type: ignore[arg-type]


class _FailsOnce:
    """An iSAM2 whose ``update`` number ``at`` raises as GTSAM's indeterminate Cholesky does,
    before or after it has taken the new factors (``added``)."""

    def __init__(self, isam, at: int, added: bool) -> None:
        self._isam, self._at, self._added, self._n = isam, at, added, 0

    def update(self, *args):
        self._n += 1
        if self._n == self._at:
            if self._added:
                self._isam.update(*args)
            raise RuntimeError("Indeterminate linear system detected (test)")
        return self._isam.update(*args)

    def __getattr__(self, name):
        return getattr(self._isam, name)


@pytest.mark.parametrize("added", [False, True])
def test_an_indeterminate_cholesky_update_is_eliminated_anew(
    short_traverse, monkeypatch, added: bool
) -> None:
    """``_Chain.update``: the failed update's factors (whether or not the failed iSAM2 took
    them) go into a fresh iSAM2 with every earlier factor, at the linearisation point; the run
    goes on to the end, notes the epoch, and ends near the run that never failed."""
    from roverslam.slam.graph import landmark

    clean = _run(short_traverse, JCBB)
    real = landmark._isam2
    monkeypatch.setattr(landmark, "_isam2", lambda *a: _FailsOnce(real(*a), 12, added))
    est = _run(short_traverse, JCBB)
    assert est.notes["refactored"] == [[10, "CHOLESKY"]]  # epoch 0 updates twice: epoch 10
    assert np.all(np.isfinite(est.poses))
    assert np.max(np.hypot(*(est.poses[:, :2] - clean.poses[:, :2]).T)) < 0.03
    # QR raises as before: nothing to fall back on
    qr = dataclasses.replace(JCBB, factorization="QR")
    with pytest.raises(EstimationError, match="indeterminate"):
        _run(short_traverse, qr)


def test_marginal_blocks_are_gtsams_marginals(short_traverse) -> None:
    """``common.marginal_blocks`` over poses and landmarks at once: each block is
    ``ISAM2.marginalCovariance`` of its key."""
    from gtsam.symbol_shorthand import X
    from roverslam.slam.graph.common import marginal_blocks
    from roverslam.slam.graph.landmark import _pass

    ds, epochs = short_traverse
    run, _ = _pass(epochs, ds.groundtruth.planar[0], P0, OdometryNoise(), "isam2", None, JCBB)
    keys = [X(len(epochs) - 1), *run.fe.keys[:6], X(len(epochs) - 2)]
    dims = [3] + [2] * 6 + [3]
    assert len(run.fe.keys) >= 6
    for key, block in zip(keys, marginal_blocks(run.isam, keys, dims), strict=True):
        ref = run.isam.marginalCovariance(key)
        assert np.allclose(block, ref, rtol=1e-8, atol=1e-14)


def test_the_gates_joint_from_the_online_marginals_is_isam2s(short_traverse) -> None:
    """chain.py ``_online_marginal``: the joint of the last pose and the rocks in reach taken
    after the update serves the next gate (frontend ``_sub_joint``) as iSAM2's own joint
    marginal of the candidates would, and holds nothing it was not given."""
    import gtsam
    from gtsam.symbol_shorthand import X
    from roverslam.slam.graph.frontend import _sub_joint
    from roverslam.slam.graph.landmark import _pass

    ds, epochs = short_traverse
    run, _ = _pass(epochs, ds.groundtruth.planar[0], P0, OdometryNoise(), "isam2", None, JCBB)
    keys, P = run.fe.joint
    assert keys[0] == X(len(epochs) - 1) and len(keys) >= 4
    ask = [keys[0], keys[3], keys[1]]  # a subset, out of order
    ref = run.isam.jointMarginalCovariance(gtsam.KeyVector(ask)).fullMatrix()
    assert np.allclose(_sub_joint(run.fe.joint, ask), ref, rtol=1e-8, atol=1e-14)
    assert _sub_joint(run.fe.joint, [X(0), keys[1]]) is None  # another pose
    missing = [k for k in run.fe.keys if k not in keys]
    if missing:
        assert _sub_joint(run.fe.joint, [keys[0], missing[0]]) is None


def test_lm_marginals_past_the_joint_limit_are_taken_per_key(short_traverse, monkeypatch) -> None:
    """Past ``JOINT_MARGINAL_MAX_DIM`` LM's marginals come from GTSAM per key (memory that
    grows with the graph, not with its square): the same covariances as the joint's."""
    from roverslam.slam.graph import landmark

    lm = dataclasses.replace(JCBB, solver="lm")
    joint = _run(short_traverse, lm)
    monkeypatch.setattr(landmark, "JOINT_MARGINAL_MAX_DIM", 10)
    calls = []
    real = landmark.marginal_blocks
    monkeypatch.setattr(landmark, "marginal_blocks", lambda *a: calls.append(a) or real(*a))
    each = _run(short_traverse, lm)
    assert not [c for c in calls if X(0) in c[1]]  # LM's joint of the poses not taken
    assert np.array_equal(joint.poses, each.poses)
    assert np.allclose(joint.covariances, each.covariances, rtol=1e-6, atol=1e-12)
    assert np.allclose(joint.landmark_cov, each.landmark_cov, rtol=1e-6, atol=1e-12)
