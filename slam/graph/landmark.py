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
from dataclasses import dataclass
from typing import Literal

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

from ..association import Gating, association_notes
from ..estimate import Array, Epoch, Estimate, Ids, check_ids, epoch_error
from ..motion import OdometryNoise
from ..tentative import TentativeMap
from .chain import _Chain, _GraphBuilder
from .common import Solver, _isam2, _q, body_to_world
from .frontend import DEFAULT_GATING, Association, _Frontend


def _landmarks(values: gtsam.Values, keys: Sequence[int], marg) -> tuple[Array, Array]:
    """Each landmark's current variable: its estimate (M, 2) and marginal (M, 2, 2)."""
    xy = np.array([values.atPoint2(key) for key in keys]).reshape(-1, 2)
    cov = np.array([marg(key) for key in keys]).reshape(-1, 2, 2)
    return xy, cov


def _isam2_solve(run: _Chain, lm_init: str, t0: float):
    """iSAM2's estimate; returns it, the run time [s] since ``t0`` (less the online
    marginals'), the landmarks (xy, cov) and the time [s] in their marginals."""
    result = run.isam.calculateEstimate()  # type: ignore[union-attr]
    runtime = time.perf_counter() - t0 - run.marg_s
    tm = time.perf_counter()
    lxy, lcov = _landmarks(result, run.fe.keys, run.isam.marginalCovariance)  # type: ignore[union-attr]
    return result, runtime, lxy, lcov, time.perf_counter() - tm


def _lm_solve(run: _Chain, lm_init: str, t0: float):
    """LM over the whole graph from dead reckoning or from iSAM2's solution; returns the
    result, the run time [s] since ``t0``, the landmarks (xy, cov) and the time [s] in the
    marginals (the online arrays of ``run`` get the smoothed poses and marginals)."""
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-6)
    params.setMaxIterations(100)
    params.setLinearSolverType("MULTIFRONTAL_QR")  # see _isam2
    init = run.isam.calculateEstimate() if lm_init == "isam2" else run.dr_values  # type: ignore[union-attr]
    result = gtsam.LevenbergMarquardtOptimizer(run.full_graph, init, params).optimize()
    runtime = time.perf_counter() - t0
    tm = time.perf_counter()
    # gtsam.Marginals factorises by Cholesky only (in Python): take the marginals from a QR
    # iSAM2 loaded with the graph at the optimum instead
    mp = gtsam.ISAM2Params()
    mp.setFactorization("QR")
    marg = gtsam.ISAM2(mp)
    marg.update(run.full_graph, result)
    for k in range(len(run.epochs)):
        run.online[k] = _q(result.atPose2(X(k)))
        if run.online_marginals:
            run.online_cov[k] = body_to_world(marg.marginalCovariance(X(k)), run.online[k, 2])
    lxy, lcov = _landmarks(result, run.fe.keys, marg.marginalCovariance)
    return result, runtime, lxy, lcov, time.perf_counter() - tm


def run_graph(
    epochs: Sequence[Epoch],
    q0: Array,
    P0: Array,
    noise: OdometryNoise,
    solver: Solver = "isam2",
    name: str | None = None,
    online_marginals: bool = True,
    *,
    association: Association = "jcbb",
    gating: Gating = DEFAULT_GATING,
    ids: Ids | None = None,
    candidate_margin_m: float = 10.0,
    lm_init: Literal["dead-reckoning", "isam2"] = "dead-reckoning",
    update_every: int = 1,
    relinearize_skip: int = 1,
    landmark_walk_m: float = 0.0,
) -> Estimate:
    """iSAM2 or LM over every epoch (module doc). ``lm_init``: LM starts from dead
    reckoning, or from the iSAM2 solution of the same graph (for long runs, where dead
    reckoning is too far off for LM's local convergence).

    ``ids`` (per epoch, per observation: the true landmark id, None for clutter) is required
    for, and only read by, ``association == "oracle"``.

    Speed (chain.py, "Batching"): ``update_every`` epochs per iSAM2 update (1: every
    epoch), ``relinearize_skip``: iSAM2's relinearisation check every that many updates.
    """
    opts = _Options(
        association, gating, candidate_margin_m, lm_init, landmark_walk_m, update_every,
        relinearize_skip,
    )  # fmt: skip
    run, front_s = _pass(epochs, q0, P0, noise, solver, online_marginals, ids, opts)
    return _estimate(run, solver, name or solver, opts, time.perf_counter() - front_s)


def run_isam2_and_lm(
    epochs: Sequence[Epoch],
    q0: Array,
    P0: Array,
    noise: OdometryNoise,
    online_marginals: bool = True,
    *,
    association: Association = "jcbb",
    gating: Gating = DEFAULT_GATING,
    ids: Ids | None = None,
    candidate_margin_m: float = 10.0,
    lm_init: Literal["dead-reckoning", "isam2"] = "dead-reckoning",
    landmark_walk_m: float = 0.0,
) -> tuple[Estimate, Estimate]:
    """``run_graph``'s iSAM2 and LM estimates from one pass of the iSAM2 front end: the LM
    variant associates with that same front end (frontend.py), so one pass builds both graphs
    and gives both estimates, each what its own ``run_graph`` call gives. The run times: the
    pass (less iSAM2's online marginals for LM) plus each solver's own."""
    opts = _Options(association, gating, candidate_margin_m, lm_init, landmark_walk_m)
    run, front_s = _pass(epochs, q0, P0, noise, "isam2", online_marginals, ids, opts, True)
    isam2 = _estimate(run, "isam2", "isam2", opts, time.perf_counter() - front_s)
    online_marg_s = isam2.notes["online_s"]  # iSAM2's online marginals, in the pass
    run.marg_s = 0.0  # LM has none of its own
    lm = _estimate(run, "lm", "lm", opts, time.perf_counter() - (front_s - online_marg_s))
    return isam2, lm


@dataclass(frozen=True)
class _Options:
    """The keyword options of ``run_graph`` that the pass and the estimate read."""

    association: str
    gating: Gating
    candidate_margin_m: float
    lm_init: str
    landmark_walk_m: float
    update_every: int = 1  # run_isam2_and_lm: one update per epoch
    relinearize_skip: int = 1


def _pass(
    epochs, q0, P0, noise, solver, online_marginals, ids, o: _Options, mirror_lm: bool = False
) -> tuple[_Chain, float]:
    """The pass over the epochs (LM's graph mirrored with ``mirror_lm``); returns the chain
    and its time [s]."""
    update_every, relinearize_skip = o.update_every, o.relinearize_skip
    if update_every < 1 or relinearize_skip < 1:
        raise ValueError("update_every and relinearize_skip must be >= 1")
    if not o.landmark_walk_m >= 0.0:
        raise ValueError(f"landmark_walk_m must be >= 0, got {o.landmark_walk_m}")
    check_ids(ids, epochs, o.association)
    oracle = o.association == "oracle"
    t0 = time.perf_counter()
    q0, P0 = np.asarray(q0, float), np.asarray(P0, float)
    g = o.gating
    tentatives = TentativeMap(g.confirm_hits, g.confirm_window, g.gate_prob)
    fe = _Frontend(o.association, g, o.candidate_margin_m, tentatives)
    incremental = solver == "isam2" or not oracle or o.lm_init == "isam2"
    isam = _isam2(relinearize_skip) if incremental else None
    b = _GraphBuilder(q0, P0, noise)
    run = _Chain(
        epochs, q0, b, fe, isam, solver, oracle, update_every, online_marginals,
        o.landmark_walk_m, mirror_lm,
    )  # fmt: skip
    for k, ep in enumerate(epochs):
        try:
            run.epoch(k, ids[k] if oracle else None)  # type: ignore[index]
        except (RuntimeError, np.linalg.LinAlgError) as e:
            raise epoch_error(f"singular or indeterminate system ({e})", k, ep.t) from e
    return run, time.perf_counter() - t0


def _estimate(run: _Chain, solver: Solver, name: str, o: _Options, t0: float) -> Estimate:
    """Solve ``run``'s graph with ``solver``; the Estimate (run time since ``t0``)."""
    epochs, fe, isam = run.epochs, run.fe, run.isam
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
        covs[-1] = body_to_world(isam.marginalCovariance(X(N - 1)), poses[-1, 2])  # type: ignore[union-attr]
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
        },
    )
