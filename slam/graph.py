"""Factor-graph SLAM with GTSAM (the only module that imports gtsam).

One Pose2 variable X(k) per LIDAR epoch and a Point2 L(id) per landmark (borglab/gtsam
``PlanarSLAMExample``): a PriorFactorPose2 from the initial pose and P0, a BetweenFactorPose2
per epoch from the odometry samples composed with Eqs. (6)-(7) (``motion.compose_odometry``),
a BearingRangeFactor2D per observation. Two solvers:

- ``"isam2"``: incremental (Kaess et al. 2012); each new pose is initialised from the current
  estimate of the previous one composed with the odometry, each new landmark from the current
  pose and its first observation (Eq. 8); the filtered pose and its marginal are kept per epoch;
- ``"lm"``: Levenberg-Marquardt over the whole graph, initialised from dead reckoning.

Covariances: GTSAM's Pose2 tangent space is the body frame (retraction x * Exp(xi)), so a
marginal Sigma_body becomes J Sigma_body J^T in the world frame with J = diag(R(psi), 1); the
prior's P0 and each odometry covariance (given in the start pose's frame) go the other way.

In ``"absolute"`` IMU yaw mode the between factors carry the composed translation with an
uninformative rotation (sigma 10 rad) and each pose gets a heading prior from the IMU yaw
(sigma_psi): an approximation that ignores the correlation of consecutive headings' noise.
Association is by landmark id (oracle); observations without an id are not used.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Literal

import gtsam
import numpy as np
from gtsam.symbol_shorthand import L, X

from .estimate import Array, Epoch, Estimate
from .motion import OdometryNoise, compose_odometry, insert, odometry_input

Solver = Literal["isam2", "lm"]
ODOMETRY_FLOOR = np.diag([1e-3, 1e-3, 1e-5]) ** 2  # added to each between factor's covariance


def _J(psi: float) -> Array:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def body_to_world(cov_body: Array, psi: float) -> Array:
    """Pose2 marginal (3, 3) from GTSAM's body frame into the world frame."""
    J = _J(psi)
    return J @ cov_body @ J.T


def world_to_body(cov_world: Array, psi: float) -> Array:
    J = _J(psi)
    return J.T @ cov_world @ J


def _pose(q: Array) -> gtsam.Pose2:
    return gtsam.Pose2(float(q[0]), float(q[1]), float(q[2]))


def _q(p: gtsam.Pose2) -> Array:
    return np.array([p.x(), p.y(), p.theta()])


class _GraphBuilder:
    """Turns epochs into factors; shared by both solvers."""

    def __init__(self, q0: Array, P0: Array, noise: OdometryNoise) -> None:
        self.noise = noise
        self.prev_yaw = float(q0[2])
        self.seen: set[int] = set()
        self.order: list[int] = []  # landmark ids in order of first sight
        floor = np.diag([1e-12, 1e-12, 1e-14])
        self.prior = gtsam.PriorFactorPose2(
            X(0), _pose(q0), gtsam.noiseModel.Gaussian.Covariance(world_to_body(P0, q0[2]) + floor)
        )

    def odometry(self, k: int, ep: Epoch) -> tuple[list, Array]:
        """Factors linking X(k-1) to X(k), and the relative motion (3,)."""
        mode = self.noise.yaw_mode
        us = []
        for s in ep.odometry:
            u = odometry_input(s.distance, s.yaw, self.prev_yaw, "increment")
            self.prev_yaw = s.yaw
            us.append(u)
        rel, C = compose_odometry(us, self.noise)
        # one sample's covariance has rank 2 (two noise sources, three coordinates): a floor of
        # 1 mm and 1e-5 rad keeps the information matrix well conditioned
        C = world_to_body(C, rel[2]) + ODOMETRY_FLOOR
        factors = []
        if mode == "absolute":
            C[2, :2] = C[:2, 2] = 0.0
            C[2, 2] = 100.0
            if ep.odometry:
                sig = gtsam.noiseModel.Diagonal.Sigmas(
                    np.array([1e4, 1e4, max(self.noise.sigma_yaw_rad, 1e-6)])
                )
                factors.append(
                    gtsam.PriorFactorPose2(X(k), gtsam.Pose2(0.0, 0.0, ep.odometry[-1].yaw), sig)
                )
        model = gtsam.noiseModel.Gaussian.Covariance(C)
        factors.append(gtsam.BetweenFactorPose2(X(k - 1), X(k), _pose(rel), model))
        return factors, rel

    def observations(self, k: int, ep: Epoch, q_now: Array, values: gtsam.Values) -> list:
        """Bearing-range factors of epoch k; new landmarks get initial values in ``values``."""
        factors = []
        for o in ep.observations:
            if o.landmark_id is None:
                continue
            lid = int(o.landmark_id)
            # GTSAM's BearingRange measurement is ordered (bearing, range)
            model = gtsam.noiseModel.Gaussian.Covariance(
                np.asarray(o.covariance)[::-1, ::-1].copy()
            )
            factors.append(
                gtsam.BearingRangeFactor2D(
                    X(k), L(lid), gtsam.Rot2.fromAngle(o.bearing), o.range, model
                )
            )
            if lid not in self.seen:
                self.seen.add(lid)
                self.order.append(lid)
                values.insert(L(lid), insert(q_now, np.array([o.range, o.bearing])))
        return factors

    def epoch(
        self,
        k: int,
        ep: Epoch,
        q_prev: Array,
        graph: gtsam.NonlinearFactorGraph,
        values: gtsam.Values,
    ) -> Array:
        """Add epoch k's factors to ``graph`` and its new variables to ``values``; the pose
        X(k) is initialised from ``q_prev`` composed with the epoch's odometry (returned)."""
        if k == 0:
            graph.add(self.prior)
            q_now = q_prev
        else:
            fs, rel = self.odometry(k, ep)
            for f in fs:
                graph.add(f)
            q_now = _q(_pose(q_prev).compose(_pose(rel)))
        values.insert(X(k), _pose(q_now))
        for f in self.observations(k, ep, q_now, values):
            graph.add(f)
        return q_now


def _landmarks(values: gtsam.Values, ids: list[int], marg) -> tuple[Array, Array]:
    xy = np.array([values.atPoint2(L(i)) for i in ids]).reshape(-1, 2)
    cov = np.array([marg(L(i)) for i in ids]).reshape(-1, 2, 2)
    return xy, cov


def run_graph(
    epochs: Sequence[Epoch],
    q0: Array,
    P0: Array,
    noise: OdometryNoise,
    solver: Solver = "isam2",
    name: str | None = None,
    online_marginals: bool = True,
) -> Estimate:
    """iSAM2 or LM over every epoch (see module doc)."""
    t0 = time.perf_counter()
    b = _GraphBuilder(np.asarray(q0, float), np.asarray(P0, float), noise)
    N = len(epochs)
    times = np.array([e.t for e in epochs])
    online = np.zeros((N, 3))
    online_cov = np.full((N, 3, 3), np.nan)
    marg_s = 0.0
    order = b.order
    if solver == "isam2":
        params = gtsam.ISAM2Params()
        # QR: Cholesky of this information matrix (5 m prior against mm-level relative
        # constraints and a 1e-5 rad heading prior) is declared indeterminate
        params.setFactorization("QR")
        params.setRelinearizeThreshold(0.1)  # 0.01 costs 3x the time for the same estimate
        params.relinearizeSkip = 1
        isam = gtsam.ISAM2(params)
        q_prev = np.asarray(q0, float)
        for k, ep in enumerate(epochs):
            graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
            b.epoch(k, ep, q_prev, graph, values)
            isam.update(graph, values)
            q_prev = _q(isam.calculateEstimatePose2(X(k)))
            online[k] = q_prev
            if online_marginals:
                tm = time.perf_counter()
                online_cov[k] = body_to_world(isam.marginalCovariance(X(k)), q_prev[2])
                marg_s += time.perf_counter() - tm
        result = isam.calculateEstimate()
        runtime = time.perf_counter() - t0 - marg_s
        tm = time.perf_counter()
        lxy, lcov = _landmarks(result, order, isam.marginalCovariance)
        marg_s += time.perf_counter() - tm
    else:
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        q_now = np.asarray(q0, float)
        for k, ep in enumerate(epochs):
            q_now = b.epoch(k, ep, q_now, graph, values)
        params = gtsam.LevenbergMarquardtParams()
        params.setRelativeErrorTol(1e-6)
        params.setMaxIterations(100)
        params.setLinearSolverType("MULTIFRONTAL_QR")  # see the iSAM2 branch
        result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
        runtime = time.perf_counter() - t0
        tm = time.perf_counter()
        # gtsam.Marginals factorises by Cholesky only (in Python): take the marginals from a
        # QR iSAM2 loaded with the graph at the optimum instead
        mp = gtsam.ISAM2Params()
        mp.setFactorization("QR")
        marg = gtsam.ISAM2(mp)
        marg.update(graph, result)
        for k in range(N):
            online[k] = _q(result.atPose2(X(k)))
            if online_marginals:
                online_cov[k] = body_to_world(marg.marginalCovariance(X(k)), online[k, 2])
        lxy, lcov = _landmarks(result, order, marg.marginalCovariance)
        marg_s += time.perf_counter() - tm
    poses = np.array([_q(result.atPose2(X(k))) for k in range(N)])
    covs = online_cov.copy()
    if solver == "isam2":  # the smoothed last pose's marginal (the rest: the filtered ones)
        covs[-1] = body_to_world(isam.marginalCovariance(X(N - 1)), poses[-1, 2])
    return Estimate(
        name=name or solver,
        times=times,
        poses=poses,
        covariances=covs if online_marginals else None,
        online=online,
        online_covariances=online_cov if online_marginals else None,
        landmark_xy=lxy,
        landmark_cov=lcov,
        landmark_source=np.array(order, dtype=np.int64),
        runtime_s=runtime,
        n_steps=N,
        notes={
            "solver": solver,
            "marginals_s": marg_s,
            "factors": "prior+between+bearing-range",
            "association": "oracle (landmark ids)",
            "landmarks": len(order),
        },
    )
