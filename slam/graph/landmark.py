"""Landmark SLAM as a factor graph with GTSAM: ``run_graph`` and ``run_isam2_and_lm``.

One Pose2 variable X(k) per LIDAR epoch and a Point2 L(id) per landmark (borglab/gtsam
``PlanarSLAMExample``): a PriorFactorPose2 from the initial pose and P0, a BetweenFactorPose2
per epoch from the odometry samples composed with Eqs. (6)-(7) (``motion.compose_odometry``),
a BearingRangeFactor2D per observation. Two solvers:

- ``"isam2"``: incremental (Kaess et al. 2012); each new pose is initialised from the current
  estimate of the previous one composed with the odometry, each new landmark from the current
  pose and its first observation (Eq. 8); the filtered pose and its marginal are kept per epoch;
- ``"lm"``: Levenberg-Marquardt over the whole graph, initialised from dead reckoning.

The factors of an epoch, the landmark walk (``landmark_walk_m``) and the batching of updates
(``update_every``, ``relinearize_skip``): chain.py; the association (``association=``, and
LM's with NN/JCBB): frontend.py; the covariances' frames: common.py.

Bad input: observations with non-finite range, bearing or covariance are dropped (counted), an
epoch without observations adds its odometry only, and a singular covariance (in the gate, or
GTSAM's indeterminate system) raises ``EstimationError`` naming the epoch.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

from ..association import association_notes
from ..estimate import Array, Epoch, Estimate, Ids, check_ids, epoch_error
from ..motion import OdometryNoise
from ..tentative import TentativeMap
from .chain import _Chain, _GraphBuilder, factors_and_point
from .common import (
    Solver,
    _isam2,
    _lm_params,
    _q,
    body_to_world,
    marginal_blocks,
    release_freed_memory,
)
from .frontend import _Frontend
from .options import GraphOptions

DEFAULT_OPTIONS = GraphOptions()  # frozen: safe as a default
# the largest joint (its dimension) whose marginals come from one dense inverse (_lm_solve)
JOINT_MARGINAL_MAX_DIM = 4000


def _isam2_solve(run: _Chain, lm_init: str, t0: float):
    """iSAM2's estimate; returns it, the run time [s] since ``t0`` (less the online
    marginals'), the landmarks (xy, cov) and the time [s] in their marginals (with
    ``gate_reorder``, after an update without new factors that eliminates the landmarks last:
    the estimate is taken before it). On a dense rock field (``_Chain.dense``: an update
    brought ``refresh_min_obs`` landmark factors, chain.py "Re-elimination") that update would
    hang every walk chain's subtree off a root of all the landmarks, each with a cached factor
    as wide as its part of it (GBs by the end of dense_rocks): iSAM2 is rebuilt at its
    linearisation point in COLAMD's ordering instead (``_Chain._fresh``, the old tree freed
    first), and each landmark's marginal is taken from that tree."""
    isam = run.isam
    result = run.estimate = isam.calculateEstimate()  # type: ignore[union-attr]
    runtime = time.perf_counter() - t0 - run.marg_s
    tm = time.perf_counter()
    keys = run.fe.keys
    joint = run.gate_reorder and not run.dense
    if run.gate_reorder and keys and isam is not None and joint:
        # the landmarks' current variables re-eliminated last (chain.py, "Cost"): each marginal
        # then comes from the top of the Bayes tree, not from a walk chain's far end
        last, again = gtsam.KeyGroupMap(), gtsam.KeyList()
        for key in keys:
            last.insert2(key, 1)
            again.push_back(key)
        last.insert2(X(len(run.epochs) - 1), 1)  # and the last pose (``_estimate``)
        run.update(len(run.epochs) - 1, gtsam.NonlinearFactorGraph(), gtsam.Values(), last, again)
        isam = run.isam
    elif run.gate_reorder and keys and isam is not None:
        factors, lin = factors_and_point(isam)
        isam = run.isam = None  # no reference left: the old tree freed before the fresh one
        run.isam, f = run._fresh(factors, lin, run._step)
        if f != run.o.factorization:
            run.refactored.append((len(run.epochs) - 1, f))
        isam = run.isam
    lxy = np.array([result.atPoint2(key) for key in keys]).reshape(-1, 2)
    if joint:  # one joint of the root's landmarks, not a marginal of it per key
        lcov = np.array(marginal_blocks(isam, keys, [2] * len(keys))).reshape(-1, 2, 2)  # type: ignore[arg-type]
    else:
        lcov = np.array([isam.marginalCovariance(k) for k in keys]).reshape(-1, 2, 2)  # type: ignore[union-attr]
    return result, runtime, lxy, lcov, time.perf_counter() - tm


def _lm_solve(run: _Chain, lm_init: str, t0: float):
    """LM over the whole graph from dead reckoning or from iSAM2's solution; returns the
    result, the run time [s] since ``t0``, the landmarks (xy, cov) and the time [s] in the
    marginals (the online arrays of ``run`` get the smoothed poses and marginals)."""
    params = _lm_params(run.o.factorization)
    init = run.dr_values
    if lm_init == "isam2":  # iSAM2's estimate before _isam2_solve's update, if it ran
        init = run.estimate if run.estimate is not None else run.isam.calculateEstimate()  # type: ignore[union-attr]
    if run.isam is not None:  # the pass's Bayes tree is not needed past here: freed
        run.isam = None
        release_freed_memory()
    result = gtsam.LevenbergMarquardtOptimizer(run.full_graph, init, params).optimize()
    runtime = time.perf_counter() - t0
    tm = time.perf_counter()
    # the marginals from an iSAM2 loaded with the graph at the optimum (with the run's
    # factorization: gtsam.Marginals in Python factorises by Cholesky only), the poses and the
    # landmarks' current variables eliminated last: every marginal from one joint of the root
    # (``marginal_blocks``), not a marginal per key from deep in the tree. Past
    # JOINT_MARGINAL_MAX_DIM that joint's dense square-root information and its inverse grow
    # with the square of the traverse (n dimensions, 8 n^2 bytes a matrix: 1.8 GB for the
    # 5,000 poses of a few kilometres): each key's marginal from the tree as GTSAM orders it.
    # So too on a dense rock field (``_Chain.dense``): with every pose and landmark last, each
    # walk chain's cliques gather every pose that saw the rock into their separators (about a
    # hundred rocks in view, dozens of walk variables each: GBs of cached factors)
    N, lkeys = len(run.epochs), run.fe.keys
    pkeys = [X(k) for k in range(N)] if run.online_marginals else []
    keys, dims = [*pkeys, *lkeys], [3] * len(pkeys) + [2] * len(lkeys)
    joint = sum(dims) <= JOINT_MARGINAL_MAX_DIM and not run.dense
    last = gtsam.KeyGroupMap()
    for key in keys if joint else []:
        last.insert2(key, 1)
    for f in dict.fromkeys([run.o.factorization, "QR"]):  # QR where Cholesky is indeterminate
        mp = gtsam.ISAM2Params()
        mp.setFactorization(f)
        marg = gtsam.ISAM2(mp)
        try:
            marg.update(run.full_graph, result, [], last)
            break
        except RuntimeError:
            if f == "QR":
                raise
    if joint:
        blocks = marginal_blocks(marg, keys, dims)
    else:
        blocks = [marg.marginalCovariance(key) for key in keys]
    for k in range(N):
        run.online[k] = _q(result.atPose2(X(k)))
        if run.online_marginals:
            run.online_cov[k] = body_to_world(blocks[k], run.online[k, 2])
    lxy = np.array([result.atPoint2(key) for key in lkeys]).reshape(-1, 2)
    lcov = np.array(blocks[len(pkeys) :]).reshape(-1, 2, 2)
    return result, runtime, lxy, lcov, time.perf_counter() - tm


def run_graph(
    epochs: Sequence[Epoch],
    q0: Array,
    P0: Array,
    noise: OdometryNoise,
    options: GraphOptions = DEFAULT_OPTIONS,
    name: str | None = None,
    ids: Ids | None = None,
) -> Estimate:
    """iSAM2 or LM (``options.solver``) over every epoch (module doc), started at ``q0``
    (x [m], y [m], yaw [rad], world frame) with covariance ``P0`` (3, 3).

    ``ids`` (per epoch, per observation: the true landmark id, None for clutter) is required
    for, and only read by, ``options.association == "oracle"``.
    """
    run, front_s = _pass(epochs, q0, P0, noise, options.solver, ids, options)
    name = name or options.solver
    return _estimate(run, options.solver, name, options, time.perf_counter() - front_s)


def run_isam2_and_lm(
    epochs: Sequence[Epoch],
    q0: Array,
    P0: Array,
    noise: OdometryNoise,
    options: GraphOptions = DEFAULT_OPTIONS,
    ids: Ids | None = None,
) -> tuple[Estimate, Estimate]:
    """``run_graph``'s iSAM2 and LM estimates from one pass of the iSAM2 front end: the LM
    variant associates with that same front end (frontend.py), so one pass builds both graphs
    and gives both estimates (``options.solver`` is not read). With an update per epoch
    (``update_every`` 1), each is what its own ``run_graph`` call with these options gives.
    The run times: the pass (less iSAM2's online marginals for LM) plus each solver's own."""
    o = options
    run, front_s = _pass(epochs, q0, P0, noise, "isam2", ids, o, True)
    isam2 = _estimate(run, "isam2", "isam2", o, time.perf_counter() - front_s)
    online_marg_s = isam2.notes["online_s"]  # iSAM2's online marginals, in the pass
    run.marg_s = 0.0  # LM has none of its own
    lm = _estimate(run, "lm", "lm", o, time.perf_counter() - (front_s - online_marg_s))
    return isam2, lm


def _pass(
    epochs, q0, P0, noise, solver, ids, o: GraphOptions, mirror_lm: bool = False
) -> tuple[_Chain, float]:
    """The pass over the epochs with ``solver`` (LM's graph mirrored with ``mirror_lm``);
    returns the chain and its time [s]."""
    check_ids(ids, epochs, o.association)
    oracle = o.association == "oracle"
    t0 = time.perf_counter()
    run = _start(epochs, q0, P0, noise, solver, o, mirror_lm)
    for k, ep in enumerate(epochs):
        _epoch(run, k, ep, ids[k] if oracle else None)  # type: ignore[index]
    if run.reseeds and run.isam is not None:  # the guard fired: end on a batch step too
        try:
            run._reseed(len(epochs) - 1)
        except RuntimeError as e:
            raise epoch_error(f"indeterminate system ({e})", len(epochs) - 1, epochs[-1].t) from e
    return run, time.perf_counter() - t0


def _epoch(run: _Chain, k: int, ep: Epoch, ids_k) -> None:
    """``run.epoch(k, ids_k)``, its singular or indeterminate system an EstimationError naming
    epoch ``k`` (shared by ``_pass`` and incremental.py's stepper)."""
    try:
        run.epoch(k, ids_k)
    except (RuntimeError, np.linalg.LinAlgError) as e:
        raise epoch_error(f"singular or indeterminate system ({e})", k, ep.t) from e


def _start(epochs, q0, P0, noise, solver, o: GraphOptions, mirror_lm: bool = False) -> _Chain:
    """The chain before its first epoch: the front end, iSAM2 (none for LM from dead
    reckoning with the oracle), the factor builder from ``q0`` and ``P0`` (shared by
    ``_pass`` and incremental.py's stepper)."""
    q0, P0 = np.asarray(q0, float), np.asarray(P0, float)
    g = o.gating
    tentatives = TentativeMap(g.confirm_hits, g.confirm_window, g.gate_prob)
    fe = _Frontend(o.association, g, o.candidate_margin_m, tentatives)
    incremental = solver == "isam2" or o.association != "oracle" or o.lm_init == "isam2"
    isam = (
        _isam2(
            o.relinearize_skip, o.partial_relinearization, o.wildfire, o.optimizer, o.factorization
        )
        if incremental
        else None
    )
    b = _GraphBuilder(q0, P0, noise)
    return _Chain(epochs, q0, b, fe, isam, solver, o, mirror_lm)


def _estimate(run: _Chain, solver: Solver, name: str, o: GraphOptions, t0: float) -> Estimate:
    """Solve ``run``'s graph with ``solver``; the Estimate (run time since ``t0``)."""
    epochs, fe = run.epochs, run.fe
    online_marginals = run.online_marginals
    N, M, times = len(epochs), fe.landmarks, np.array([e.t for e in epochs])
    online_s = run.marg_s
    try:
        solve = _isam2_solve if solver == "isam2" else _lm_solve
        result, runtime, lxy, lcov, solve_marg_s = solve(run, o.lm_init, t0)
    except RuntimeError as e:
        raise epoch_error(f"indeterminate system ({e})", N - 1, float(times[-1])) from e
    poses = np.array([_q(result.atPose2(X(k))) for k in range(N)])
    online, online_cov = run.online.copy(), run.online_cov.copy()
    covs = online_cov.copy()
    if solver == "isam2" and online_marginals:  # the smoothed last pose's marginal
        covs[-1] = body_to_world(run.isam.marginalCovariance(X(N - 1)), poses[-1, 2])  # type: ignore[union-attr]
    return Estimate(
        name=name,
        times=times,
        poses=poses,
        covariances=covs if online_marginals else None,
        online=online,
        online_covariances=online_cov if online_marginals else None,
        landmark_xy=lxy,
        landmark_cov=lcov,
        associations=fe.associations,
        runtime_s=runtime,
        n_steps=N,
        notes={
            "solver": solver,
            "marginals_s": online_s + solve_marg_s,
            "online_s": online_s,
            "association_s": fe.marginal_s,
            "factors": "prior+between+bearing-range",
            **association_notes(o.association, o.gating, fe.counts, fe.tentatives.counts),
            "candidate_margin_m": o.candidate_margin_m,
            "lm_init": o.lm_init if solver == "lm" else None,
            "landmarks": M,
            "landmark_walk_m": o.landmark_walk_m,
            "walk_variables": run.walks,
            "guard_reseeds": len(run.reseeds),
            "guard_epochs": list(run.reseeds),
            "guard_s": run.reseed_s,
            "refactored": [list(r) for r in run.refactored],
            "refreshed": list(run.refreshed),
            "refresh_s": run.refresh_s,
        },
    )
