"""Factor-graph SLAM with GTSAM (the only module that imports gtsam).

One Pose2 variable X(k) per LIDAR epoch and a Point2 L(id) per landmark (borglab/gtsam
``PlanarSLAMExample``): a PriorFactorPose2 from the initial pose and P0, a BetweenFactorPose2
per epoch from the odometry samples composed with Eqs. (6)-(7) (``motion.compose_odometry``),
a BearingRangeFactor2D per observation. Two solvers:

- ``"isam2"``: incremental (Kaess et al. 2012); each new pose is initialised from the current
  estimate of the previous one composed with the odometry, each new landmark from the current
  pose and its first observation (Eq. 8); the filtered pose and its marginal are kept per epoch;
- ``"lm"``: Levenberg-Marquardt over the whole graph, initialised from dead reckoning.

Landmark walk (``landmark_walk_m``, as the EKF's: slam/ekf.py). An extracted rock's fitted
centre moves with the side the LIDAR sees, so part of its error repeats from scan to scan. With
a walk, each re-observation of a landmark goes on a new Point2 W(n), joined to the landmark's
previous variable by a BetweenFactorPoint2 of zero mean and sigma_w per axis: the apparent
centre's random walk, the smoothing counterpart of the EKF's sigma_w^2 I added to a re-observed
landmark's covariance (a stabilising process noise, Bar-Shalom, Li & Kirubarajan 2001,
Sec. 6.2). The landmark's current variable is its latest; association gates on it and the map
reports it. The chains leave a rock's current variable deep in the Bayes tree, where the
gate's joint marginal is slow (seed 0 of the benchmark: 6.6 s of a 12.5 s run): before each
gate, the rocks within reach and the new pose are re-eliminated last (iSAM2's
``constrainedKeys`` and ``extraReelimKeys``), so their marginal comes from the root (0.26 s
of 2.9 s). Zero (the default): one L(id) per landmark, as above.

Covariances: GTSAM's Pose2 tangent space is the body frame (retraction x * Exp(xi)), so a
marginal Sigma_body becomes J Sigma_body J^T in the world frame with J = diag(R(psi), 1); the
prior's P0 and each odometry covariance (given in the start pose's frame) go the other way.

In ``"absolute"`` IMU yaw mode the between factors carry the composed translation with an
uninformative rotation (sigma 10 rad) and each pose gets a heading prior from the IMU yaw
(sigma_psi): an approximation that ignores the correlation of consecutive headings' noise.
An odometry sample with dt == 0 (the IMU's reference reading at t = 0) moves nothing and sets
the yaw the increments are taken from (``motion.odometry_inputs``).

Association (``association=``):

- ``"oracle"``: true landmark ids passed in by the caller (``ids=``, from the truth stream);
  a landmark is inserted at first sight, a None id (clutter) is rejected;
- ``"nn"`` / ``"jcbb"`` (association.py; Neira & Tardos 2001 for JCBB), gated on iSAM2's own
  covariance: after the epoch's odometry is added (a first ``update`` with the new pose only),
  the joint marginal of the new pose and the candidate landmarks,
  ``isam.jointMarginalCovariance([X(k), L(j), ...])`` (Kaess et al. 2012, Sec. 5: marginals
  recovered from the Bayes tree), rotated into the world frame. Candidates are the landmarks
  whose estimate lies within the epoch's largest range plus ``candidate_margin_m`` of the
  predicted pose. (Candidates within the margin of an observed point instead halved the
  marginals' time on Victoria Park but changed its association: at a loop closure the
  marginal spreads metres, heading sigma times range, and a landmark 10 m from every point
  can still pass the gate, or be the rival the ambiguity rule needs.) The cost is one extra
  iSAM2 update and one joint marginal per epoch; ``notes["association_s"]`` reports the wall time
  spent in the marginals, the front end's dominant cost.
- New detections start tentative landmarks (tentative.py, shared with the EKF). On
  confirmation the landmark enters the graph with a bearing-range factor for every one of its
  hits, the earlier ones included (their poses are in the graph), initialised from the
  confirming detection and the current pose (Eq. 8).
- ``"lm"`` with NN/JCBB: association needs a running estimate and its covariance, which batch
  LM does not have epoch by epoch, so the iSAM2 front end above associates incrementally and LM
  then solves the whole graph it built, from dead reckoning (as in the oracle case): the same
  factors as iSAM2's, a batch solution.

Batching (``update_every``, ``relinearize_skip``; both 1 by default, one update and one
relinearisation check per epoch). With ``update_every`` > 1 an epoch that brings no landmark
factor holds its pose and odometry factor back for the next update (its pose's estimate is the
previous one composed with the odometry, which is how it is initialised, so waiting changes
only when relinearisation happens), and with the oracle the factors of up to ``update_every``
epochs go in one update (the oracle needs no estimate to associate; new poses and landmarks
are initialised from the latest estimate composed with the odometry since). The gated front
end still updates twice at every epoch with observations (the pose before its gate, the
landmark factors after; folding the second into the next epoch's first cost as much, the
update's cost being the re-elimination, not the call). Online marginals need an update per
epoch and turn holding off. ``relinearize_skip`` k checks the linearisation point every k-th
update instead of at each (Kaess et al. 2012, Alg. 6: the fluid relinearisation's check,
skipped in between).

Bad input: observations with non-finite range, bearing or covariance are dropped (counted), an
epoch without observations adds its odometry only, and a singular covariance (in the gate, or
GTSAM's indeterminate system) raises ``EstimationError`` naming the epoch.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import gtsam
import numpy as np
from gtsam.symbol_shorthand import L, W, X
from numpy.typing import NDArray

from .association import (
    NEW,
    REJECT,
    Gating,
    associate_jcbb,
    associate_nn,
    associate_oracle,
    association_notes,
    mahalanobis_table,
    predicted_landmarks,
)
from .estimate import (
    Array,
    Epoch,
    Estimate,
    EstimationError,
    Ids,
    check_ids,
    epoch_error,
    finite_observations,
)
from .motion import OdometryNoise, compose_odometry, insert, odometry_inputs
from .tentative import TentativeMap, increment_noise

Solver = Literal["isam2", "lm"]
Association = Literal["oracle", "nn", "jcbb"]
DEFAULT_GATING = Gating()  # frozen: safe as a default
ODOMETRY_FLOOR = np.diag([1e-3, 1e-3, 1e-5]) ** 2  # added to each between factor's covariance
REACH_SLACK_M = 5.0  # [m] beyond the gate's candidate radius: the pose moves in the update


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
        self.prev_yaw = float(q0[2])  # replaced by the IMU's reference sample when there is one
        floor = np.diag([1e-12, 1e-12, 1e-14])
        self.prior = gtsam.PriorFactorPose2(
            X(0), _pose(q0), gtsam.noiseModel.Gaussian.Covariance(world_to_body(P0, q0[2]) + floor)
        )

    def odometry(self, k: int, ep: Epoch) -> tuple[list, Array, Array]:
        """Factors linking X(k-1) to X(k), the relative motion (3,) and its covariance (3, 3)
        in X(k-1)'s frame (for the tentative landmarks)."""
        mode = self.noise.yaw_mode
        us, self.prev_yaw = odometry_inputs(
            ep.odometry, self.prev_yaw, "increment", self.noise.slip_mean
        )
        rel, C_start = compose_odometry(us, self.noise)
        C_tent = (
            C_start if mode == "increment" else compose_odometry(us, increment_noise(self.noise))[1]
        )
        # one sample's covariance has rank 2 (two noise sources, three coordinates): a floor of
        # 1 mm and 1e-5 rad keeps the information matrix well conditioned
        C = world_to_body(C_start, rel[2]) + ODOMETRY_FLOOR
        factors = []
        if mode == "absolute":
            C[2, :2] = C[:2, 2] = 0.0
            C[2, 2] = 100.0
            moving = [s for s in ep.odometry if s.dt != 0.0]
            if moving:
                sig = gtsam.noiseModel.Diagonal.Sigmas(
                    np.array([1e4, 1e4, max(self.noise.sigma_yaw_rad, 1e-6)])
                )
                factors.append(
                    gtsam.PriorFactorPose2(X(k), gtsam.Pose2(0.0, 0.0, moving[-1].yaw), sig)
                )
        model = gtsam.noiseModel.Gaussian.Covariance(C)
        factors.append(gtsam.BetweenFactorPose2(X(k - 1), X(k), _pose(rel), model))
        return factors, rel, C_tent

    def pose(self, k: int, ep: Epoch, q_prev: Array, graph, values) -> tuple[Array, Array, Array]:
        """Add X(k) (initialised from ``q_prev`` composed with the odometry) with its prior or
        odometry factors; returns its initial value, the relative motion and its covariance."""
        if k == 0:
            graph.add(self.prior)
            q_now, rel, C_tent = q_prev, np.zeros(3), np.zeros((3, 3))
            # the IMU's reference sample, if any, sets the yaw the next increments start from
            self.prev_yaw = odometry_inputs(ep.odometry, self.prev_yaw, "increment")[1]
        else:
            fs, rel, C_tent = self.odometry(k, ep)
            for f in fs:
                graph.add(f)
            q_now = _q(_pose(q_prev).compose(_pose(rel)))
        values.insert(X(k), _pose(q_now))
        return q_now, rel, C_tent


def _bearing_range(k: int, key: int, o) -> gtsam.BearingRangeFactor2D:
    # GTSAM's BearingRange measurement is ordered (bearing, range)
    model = gtsam.noiseModel.Gaussian.Covariance(np.asarray(o.covariance)[::-1, ::-1].copy())
    return gtsam.BearingRangeFactor2D(X(k), key, gtsam.Rot2.fromAngle(o.bearing), o.range, model)


@dataclass
class _Frontend:
    """Association and landmark bookkeeping for the graphs (see module doc)."""

    association: str
    gating: Gating
    margin_m: float
    tentatives: TentativeMap
    associations: list = field(default_factory=list)  # per epoch (m_k,) int64
    landmarks: int = 0
    keys: list = field(default_factory=list)  # per landmark: its current variable (module doc)
    seen: list = field(default_factory=list)  # per landmark: the epoch of its latest factor
    id_to_index: dict = field(default_factory=dict)
    counts: dict = field(
        default_factory=lambda: {
            "paired": 0,
            "rejected": 0,
            "dropped_nonfinite": 0,
            "jcbb_fallbacks": 0,
            "jcbb_max_nodes": 0,
        }
    )
    marginal_s: float = 0.0

    def oracle(self, k: int, ep: Epoch, ids: Sequence[int | None]) -> list[tuple[int, int, int]]:
        """(epoch, observation index, landmark index) of the factors to add; new landmarks
        are the entries with landmark index >= the count before the call."""
        out, keep = self._start(ep)
        a = associate_oracle([ids[i] for i in keep], self.id_to_index)
        factors = []
        used: set[int] = set()  # one observation per landmark and epoch (as JCBB pairs)
        for r, i in enumerate(keep):
            lid = ids[i]
            if lid is not None and int(lid) in used:
                a[r] = REJECT
                continue
            if lid is not None:
                used.add(int(lid))
            if a[r] == NEW and lid not in self.id_to_index:
                self.id_to_index[int(lid)] = self.landmarks  # type: ignore[arg-type]
                self.landmarks += 1
                self.tentatives.counts["confirmed"] += 1  # inserted at first sight
                a[r] = self.id_to_index[int(lid)]  # type: ignore[arg-type]
            elif a[r] == NEW:  # the same id twice in one epoch
                a[r] = REJECT
            if a[r] >= 0:
                out[i] = a[r]
                factors.append((k, int(i), int(a[r])))
        self.counts["rejected"] += int(np.sum(a == REJECT))
        self.counts["paired"] += len(factors)
        return factors

    def _start(self, ep: Epoch) -> tuple[Array, Array]:
        out = np.full(len(ep.observations), -1, dtype=np.int64)
        self.associations.append(out)
        keep = finite_observations(ep.observations)
        self.counts["dropped_nonfinite"] += len(ep.observations) - len(keep)
        return out, keep

    def in_reach(self, isam: gtsam.ISAM2, q: Array, radius: float) -> tuple[Array, list[int]]:
        """The landmarks' current estimates (M, 2) and the indices of those within ``radius``
        of the pose ``q``."""
        if not self.landmarks:
            return np.zeros((0, 2)), []
        xy = np.array([isam.calculateEstimatePoint2(key) for key in self.keys])
        return xy, [int(j) for j in np.flatnonzero(np.hypot(*(xy - q[:2]).T) <= radius)]

    def gated(self, k: int, ep: Epoch, isam: gtsam.ISAM2, q_k: Array) -> list[tuple[int, int, int]]:
        """NN or JCBB on iSAM2's joint marginal of X(k) and the candidate landmarks, then the
        tentatives; returns the factors to add as in ``oracle``."""
        out, keep = self._start(ep)
        if len(keep) == 0:
            return []
        obs = ep.observations
        Z = np.array([[obs[i].range, obs[i].bearing] for i in keep])
        R = np.array([obs[i].covariance for i in keep])
        xy, cand = self.in_reach(isam, q_k, Z[:, 0].max() + self.margin_m)
        a = np.full(len(keep), NEW, dtype=np.int64)
        if cand:
            tm = time.perf_counter()
            keys = gtsam.KeyVector([X(k), *(self.keys[j] for j in cand)])
            P = isam.jointMarginalCovariance(keys).fullMatrix()
            self.marginal_s += time.perf_counter() - tm
            T = np.eye(len(P))
            T[:3, :3] = _J(q_k[2])
            P = T @ P @ T.T  # Pose2's body-frame tangent into the world frame
            P = 0.5 * (P + P.T)
            x = np.r_[q_k, xy[cand].ravel()]
            if self.association == "jcbb":
                a, nodes, fell_back = associate_jcbb(x, P, len(cand), Z, R, self.gating)
                self.counts["jcbb_fallbacks"] += int(fell_back)
                self.counts["jcbb_max_nodes"] = max(self.counts["jcbb_max_nodes"], nodes)
            else:
                z_hat, _, _, S0 = predicted_landmarks(x, P, len(cand))
                a = associate_nn(mahalanobis_table(Z, R, z_hat, S0)[0], self.gating)
            a = np.array([cand[j] if j >= 0 else j for j in a], dtype=np.int64)
        factors = [(k, int(i), int(j)) for i, j in zip(keep, a, strict=True) if j >= 0]
        out[keep[a >= 0]] = a[a >= 0]
        self.counts["paired"] += len(factors)
        self.counts["rejected"] += int(np.sum(a == REJECT))
        is_new = a == NEW
        for hits in self.tentatives.observe(
            k, [int(i) for i in keep[is_new]], Z[is_new], R[is_new]
        ):
            j = self.landmarks
            self.landmarks += 1
            for kk, i in hits:
                self.associations[kk][i] = j
                factors.append((kk, i, j))
        return factors


def _landmarks(values: gtsam.Values, keys: Sequence[int], marg) -> tuple[Array, Array]:
    """Each landmark's current variable: its estimate (M, 2) and marginal (M, 2, 2)."""
    xy = np.array([values.atPoint2(key) for key in keys]).reshape(-1, 2)
    cov = np.array([marg(key) for key in keys]).reshape(-1, 2, 2)
    return xy, cov


def _isam2(relinearize_skip: int = 1) -> gtsam.ISAM2:
    params = gtsam.ISAM2Params()
    # QR: Cholesky of this information matrix (5 m prior against mm-level relative
    # constraints and a 1e-5 rad heading prior) is declared indeterminate
    params.setFactorization("QR")
    params.setRelinearizeThreshold(0.1)  # 0.01 costs 3x the time for the same estimate
    params.relinearizeSkip = relinearize_skip
    return gtsam.ISAM2(params)


class _Chain:
    """``run_graph``'s pass over the epochs: the factor builder and front end, the iSAM2 solver
    (None for LM from dead reckoning with the oracle), the LM graph and its dead-reckoning
    start, the factors held back for a later update (module doc, "Batching"), and the online
    poses and marginals."""

    def __init__(
        self,
        epochs: Sequence[Epoch],
        q0: Array,
        b: _GraphBuilder,
        fe: _Frontend,
        isam: gtsam.ISAM2 | None,
        solver: Solver,
        oracle: bool,
        update_every: int,
        online_marginals: bool,
        walk_m: float = 0.0,
        mirror_lm: bool = False,
    ) -> None:
        self.epochs, self.b, self.fe, self.isam, self.solver = epochs, b, fe, isam, solver
        self.walk_m, self.walks = walk_m, 0  # the landmark walk [m] and its variables so far
        self.walk_model = gtsam.noiseModel.Isotropic.Sigma(2, max(walk_m, 1e-9))
        self.oracle, self.update_every, self.online_marginals = (
            oracle,
            update_every,
            online_marginals,
        )
        self.lm = solver == "lm" or mirror_lm  # the LM graph and its dead-reckoning start
        N = len(epochs)
        self.online = np.zeros((N, 3))
        self.online_cov = np.full((N, 3, 3), np.nan)
        self.marg_s = 0.0  # [s] in the online marginals
        self.full_graph, self.dr_values = gtsam.NonlinearFactorGraph(), gtsam.Values()  # for LM
        self.q_prev = self.q_dr = q0
        # update_every > 1: the factors of an epoch may wait for a later update (module doc)
        self.held, self.held_values = gtsam.NonlinearFactorGraph(), gtsam.Values()

    def epoch(self, k: int, ids_k) -> None:
        """Add epoch ``k``: its pose and odometry, its associated observations, an update."""
        ep = self.epochs[k]
        graph, values, q_pred = self._extend(k, ep)
        before = self.fe.landmarks
        graph, values, q_now, facs = self._associate(k, ep, ids_k, graph, values, q_pred)
        self._observe(k, ep, facs, before, graph, values, q_now)
        self._update(k, facs, graph, values, q_now, q_pred)

    def _extend(self, k: int, ep: Epoch):
        """The new pose and its odometry factors (mirrored into the LM graph), with the
        held-back chain in front; the tentative landmarks moved by the odometry."""
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        q_pred, rel, C_tent = self.b.pose(k, ep, self.q_prev, graph, values)
        if self.lm:
            self.q_dr = q_pred if k == 0 else _q(_pose(self.q_dr).compose(_pose(rel)))
            self.dr_values.insert(X(k), _pose(self.q_dr))
            for f in range(graph.size()):
                self.full_graph.add(graph.at(f))
        if k and self.fe.tentatives.items:
            self.fe.tentatives.move(rel, C_tent)
        if self.held.size():  # the held-back chain goes in with this epoch's factors
            self.held.push_back(graph)
            self.held_values.insert(values)
            graph, values = self.held, self.held_values
            self.held, self.held_values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        return graph, values, q_pred

    def _associate(self, k: int, ep: Epoch, ids_k, graph, values, q_pred: Array):
        """(graph, values, q_now, facs): the observations' (epoch, index, landmark) factors to
        add, and the pose they are gated from; the gated front end first updates with the new
        pose (then graph and values come back empty)."""
        fe, isam = self.fe, self.isam
        if self.oracle:
            return graph, values, q_pred, fe.oracle(k, ep, ids_k)
        if self.update_every > 1 and len(finite_observations(ep.observations)) == 0:
            return graph, values, q_pred, fe.gated(k, ep, isam, q_pred)  # type: ignore[arg-type]
        keep = finite_observations(ep.observations)
        if self.walk_m > 0.0 and fe.landmarks and len(keep):
            # the walk's chains leave a rock's current variable deep in the Bayes tree, where
            # the gate's joint marginal is slow: re-eliminate the rocks in reach last
            reach = max(ep.observations[i].range for i in keep) + fe.margin_m + REACH_SLACK_M
            last, again = gtsam.KeyGroupMap(), gtsam.KeyList()
            for j in fe.in_reach(isam, q_pred, reach)[1]:  # type: ignore[arg-type]
                last.insert2(fe.keys[j], 1)
                again.push_back(fe.keys[j])
            last.insert2(X(k), 1)
            isam.update(graph, values, [], last, None, again)  # type: ignore[union-attr]
        else:
            isam.update(graph, values)  # type: ignore[union-attr]
        # batched: the new pose's estimate is the prediction (a chain extension moves nothing
        # else but for relinearisation), without another back-substitution
        q_now = q_pred if self.update_every > 1 else _q(isam.calculateEstimatePose2(X(k)))  # type: ignore[union-attr]
        facs = fe.gated(k, ep, isam, q_now)  # type: ignore[arg-type]
        return gtsam.NonlinearFactorGraph(), gtsam.Values(), q_now, facs

    def _observe(self, k: int, ep: Epoch, facs, before: int, graph, values, q_now: Array) -> None:
        """Bearing-range factors of ``facs``, in time order; each landmark confirmed this epoch
        initialised from its confirming detection (Eq. 8); a re-observation of a walking
        landmark on its next variable (``_walk``)."""
        obs = ep.observations
        for j in range(before, self.fe.landmarks):  # new: from the confirming detection
            i = next(i for kk, i, jj in reversed(facs) if jj == j and kk == k)
            z = np.array([obs[i].range, obs[i].bearing])
            self.fe.keys.append(L(j))
            self.fe.seen.append(-1)
            values.insert(L(j), insert(q_now, z))
            if self.lm:
                self.dr_values.insert(L(j), insert(self.q_dr, z))
        for kk, i, j in sorted(facs):  # a confirmed landmark's earlier hits first
            key = self._walk(j, kk, graph, values)
            f = _bearing_range(kk, key, self.epochs[kk].observations[i])
            graph.add(f)
            if self.lm:
                self.full_graph.add(f)

    def _walk(self, j: int, k: int, graph, values) -> int:
        """The variable that landmark ``j``'s factor of epoch ``k`` goes on: with a walk, a
        re-observation starts the landmark's next variable, joined to the last by a
        BetweenFactorPoint2 of zero mean and ``walk_m`` per axis, initialised at its value."""
        fe = self.fe
        last = fe.keys[j]
        if self.walk_m <= 0.0 or fe.seen[j] < 0 or fe.seen[j] == k:
            fe.seen[j] = k
            return last
        key = W(self.walks)
        self.walks += 1
        if values.exists(last):
            start = values.atPoint2(last)
        elif self.isam is not None:
            start = self.isam.calculateEstimatePoint2(last)
        else:  # LM from dead reckoning with the oracle: no incremental estimate
            start = self.dr_values.atPoint2(last)
        values.insert(key, start)
        f = gtsam.BetweenFactorPoint2(last, key, gtsam.Point2(0.0, 0.0), self.walk_model)
        graph.add(f)
        if self.lm:
            self.full_graph.add(f)
            self.dr_values.insert(key, self.dr_values.atPoint2(last))
        fe.keys[j], fe.seen[j] = key, k
        return key

    def _update(self, k: int, facs, graph, values, q_now: Array, q_pred: Array) -> None:
        """iSAM2's update with the epoch's factors, or their hold for a later one; the online
        pose (and its marginal)."""
        isam, N = self.isam, len(self.epochs)
        online_isam2 = self.online_marginals and self.solver == "isam2"
        hold = self.update_every > 1 and k < N - 1 and not online_isam2
        hold = hold and (not facs or (self.oracle and (k + 1) % self.update_every != 0))
        if isam is not None and hold:
            self.held, self.held_values = graph, values
            self.q_prev = self.online[k] = q_now
        elif isam is not None:
            isam.update(graph, values)
            self.q_prev = _q(isam.calculateEstimatePose2(X(k)))
            self.online[k] = self.q_prev
            if online_isam2:
                tm = time.perf_counter()
                self.online_cov[k] = body_to_world(isam.marginalCovariance(X(k)), self.q_prev[2])
                self.marg_s += time.perf_counter() - tm
        else:
            self.q_prev = q_pred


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
    """iSAM2 or LM over every epoch (see module doc). ``lm_init``: LM starts from dead
    reckoning, or from the iSAM2 solution of the same graph (for long runs, where dead
    reckoning is too far off for LM's local convergence).

    ``ids`` (per epoch, per observation: the true landmark id, None for clutter) is required
    for, and only read by, ``association == "oracle"``.

    Speed (module doc, "Batching"): ``update_every`` epochs per iSAM2 update (1: every
    epoch), ``relinearize_skip``: iSAM2's relinearisation check every that many updates.
    """
    opts = _Options(association, gating, candidate_margin_m, lm_init, landmark_walk_m)
    run, front_s = _pass(
        epochs, q0, P0, noise, solver, online_marginals, ids, opts, update_every,
        relinearize_skip, mirror_lm=False,
    )  # fmt: skip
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
    variant associates with that same front end (module doc), so one pass builds both graphs
    and gives both estimates, each what its own ``run_graph`` call gives. The run times: the
    pass (less iSAM2's online marginals for LM) plus each solver's own."""
    opts = _Options(association, gating, candidate_margin_m, lm_init, landmark_walk_m)
    run, front_s = _pass(
        epochs, q0, P0, noise, "isam2", online_marginals, ids, opts, 1, 1, mirror_lm=True
    )
    isam2 = _estimate(run, "isam2", "isam2", opts, time.perf_counter() - front_s)
    online_marg_s = isam2.notes["online_s"]  # iSAM2's online marginals, in the pass
    run.marg_s = 0.0  # LM has none of its own
    lm = _estimate(run, "lm", "lm", opts, time.perf_counter() - (front_s - online_marg_s))
    return isam2, lm


@dataclass(frozen=True)
class _Options:
    association: str
    gating: Gating
    candidate_margin_m: float
    lm_init: str
    landmark_walk_m: float


def _pass(
    epochs, q0, P0, noise, solver, online_marginals, ids, o: _Options, update_every: int,
    relinearize_skip: int, mirror_lm: bool,
) -> tuple[_Chain, float]:  # fmt: skip
    """The pass over the epochs; returns the chain and its time [s]."""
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


# --- range-only SLAM (the CMU Plaza sets) ------------------------------------------------------

RANGE_ODOMETRY_SIGMAS = np.array([0.05, 0.01, 0.2])  # per odometry row: x, y [m], heading [rad]
RANGE_SIGMA_M = 100.0  # and a Tukey loss at 15 sigma (both as RangeISAMExample_plaza2.cpp)
RANGE_TUKEY = 15.0


def run_range_only(
    odometry: Array,
    ranges: Array,
    beacon_ids: NDArray[np.int64],
    start: Array,
    *,
    solver: Solver = "isam2",
    min_ranges: int = 150,
    ranges_per_update: int = 25,
    seed: int = 0,
    range_sigma_m: float = RANGE_SIGMA_M,
    odometry_sigmas: Array = RANGE_ODOMETRY_SIGMAS,
    range_tukey: float = RANGE_TUKEY,
    beacon_grid_m: float | None = None,
) -> Estimate:
    """Range-only SLAM with iSAM2 after GTSAM's ``RangeISAMExample_plaza2.cpp`` (Kaess et al.
    2012 on the Plaza data of Djugash et al. 2006): pose X(i) after odometry row i (a
    BetweenFactorPose2 of (distance, 0, heading increment), sigmas RANGE_ODOMETRY_SIGMAS), a
    RangeFactor2D from X(i) to beacon L(id) for each range stamped up to row i's time (Tukey
    loss at ``range_tukey`` sigma), a tight prior at ``start``. The beacons start at seeded
    N(0, 1 m) points about the frame's origin (the example's initialisation); the first
    ``min_ranges`` ranges are solved by batch LM, then iSAM2 updates once ``ranges_per_update``
    more have come. With ``beacon_grid_m`` each beacon starts instead at the best cell of a
    grid of that pitch (``_grid_start``): with a range sigma of metres rather than the
    example's 100 m, a beacon started tens of metres from where it is has every range beyond
    Tukey's cut-off (no weight: an indeterminate system), and a bootstrap on ranges from a
    short stretch of path can settle a beacon on its mirror side. ``solver="lm"`` then
    polishes the whole graph by LM from iSAM2's solution. ``range_sigma_m``,
    ``odometry_sigmas`` (distance, lateral [m], heading [rad] per row) and ``range_tukey``
    default to the example's values.

    ``odometry`` (N, 3) rows (t, distance, heading increment); ``ranges`` (K, 2) rows (t,
    range) sorted by time, ``beacon_ids`` (K,) the beacon of each (sensor data: the radio's
    id). Returns the N + 1 poses and the beacons in increasing id order (``notes["beacons"]``).
    """
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    odo_model = gtsam.noiseModel.Diagonal.Sigmas(np.asarray(odometry_sigmas, dtype=float))
    gauss = gtsam.noiseModel.Isotropic.Sigma(1, range_sigma_m)
    range_model = gtsam.noiseModel.Robust.Create(
        gtsam.noiseModel.mEstimator.Tukey.Create(range_tukey), gauss
    )
    ids = sorted({int(b) for b in beacon_ids})
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    prior = gtsam.noiseModel.Diagonal.Sigmas(np.array([1e-3, 1e-3, 1e-4]))
    graph.add(gtsam.PriorFactorPose2(X(0), _pose(start), prior))
    values.insert(X(0), _pose(start))
    for b in ids:
        values.insert(L(b), gtsam.Point2(*rng.normal(0.0, 1.0, 2)))
    full = gtsam.NonlinearFactorGraph()
    full.push_back(graph)
    N = len(odometry)
    try:
        result = _range_only_loop(
            odometry,
            ranges,
            beacon_ids,
            graph,
            values,
            full,
            odo_model,
            range_model,
            min_ranges,
            ranges_per_update,
            start,
            beacon_grid_m,
            (range_sigma_m, range_tukey),
        )
        if solver == "lm":
            result = gtsam.LevenbergMarquardtOptimizer(full, result).optimize()
    except RuntimeError as e:
        raise EstimationError(f"range-only graph: indeterminate system ({e})") from e
    poses = np.array([_q(result.atPose2(X(i))) for i in range(N + 1)])
    beacons = np.array([result.atPoint2(L(b)) for b in ids]).reshape(-1, 2)
    return Estimate(
        name=f"{solver}-range",
        times=np.r_[odometry[0, 0], odometry[:, 0]],
        poses=poses,
        landmark_xy=beacons,
        runtime_s=time.perf_counter() - t0,
        n_steps=N + 1,
        notes={"beacons": ids, "range_sigma_m": range_sigma_m},
    )


def _grid_start(
    graph: gtsam.NonlinearFactorGraph,
    values: gtsam.Values,
    pitch_m: float,
    sigma_m: float,
    tukey: float,
) -> None:
    """Each beacon's start in ``values`` replaced by the cell of a ``pitch_m`` grid with the
    least robust range cost over the graph's ranges, taken from the poses in ``values`` (dead
    reckoning at the bootstrap): a global search per beacon, as the voting over candidate
    positions of Olson, Leonard & Teller (2006, "Robust range-only beacon localization", IEEE
    J. Oceanic Eng.), so that LM starts in the right basin rather than from the example's
    N(0, 1 m) points. The grid spans the poses' box widened by the longest range; a beacon
    first ranged after the bootstrap keeps its start."""
    rows: dict[int, list[tuple[float, float, float]]] = {}
    for n in range(graph.size()):
        f = graph.at(n)
        if isinstance(f, gtsam.RangeFactor2D):
            kx, kl = f.keys()
            p = values.atPose2(kx)
            rows.setdefault(kl, []).append((p.x(), p.y(), f.measured()))
    for kl, r in rows.items():
        a = np.asarray(r)
        reach = a[:, 2].max() + pitch_m
        xs = np.arange(a[:, 0].min() - reach, a[:, 0].max() + reach, pitch_m)
        ys = np.arange(a[:, 1].min() - reach, a[:, 1].max() + reach, pitch_m)
        gx, gy = np.meshgrid(xs, ys)
        cell = np.column_stack([gx.ravel(), gy.ravel()])
        cost = np.zeros(len(cell))
        for x, y, rho in a:  # one range at a time: (cells,) memory, not (cells, ranges)
            u = np.minimum(np.abs(np.hypot(cell[:, 0] - x, cell[:, 1] - y) - rho) / sigma_m, tukey)
            cost += 1.0 - (1.0 - (u / tukey) ** 2) ** 3  # Tukey's loss / (c^2 / 6)
        values.update(kl, gtsam.Point2(*cell[int(np.argmin(cost))]))


def _range_only_loop(
    odometry,
    ranges,
    beacon_ids,
    graph,
    values,
    full,
    odo_model,
    range_model,
    min_ranges,
    per,
    start,
    grid_m,
    grid_noise,
) -> gtsam.Values:
    """The incremental loop of ``run_range_only``; returns iSAM2's final estimate."""
    isam, started = _isam2(), False
    last, k, since = _pose(start), 0, 0
    N = len(odometry)
    for i in range(1, N + 1):
        t, d, dpsi = odometry[i - 1]
        step = gtsam.Pose2(float(d), 0.0, float(dpsi))
        f = gtsam.BetweenFactorPose2(X(i - 1), X(i), step, odo_model)
        graph.add(f)
        full.add(f)
        last = last.compose(step)
        values.insert(X(i), last)
        while k < len(ranges) and ranges[k, 0] <= t:
            r = gtsam.RangeFactor2D(X(i), L(int(beacon_ids[k])), float(ranges[k, 1]), range_model)
            graph.add(r)
            full.add(r)
            k, since = k + 1, since + 1
        if (k > min_ranges and since > per) or i == N:
            if not started:  # batch LM over the first min_ranges ranges (the example's)
                if grid_m is not None:
                    _grid_start(graph, values, grid_m, *grid_noise)
                values = gtsam.LevenbergMarquardtOptimizer(graph, values).optimize()
                started = True
            isam.update(graph, values)
            last = isam.calculateEstimatePose2(X(i))
            graph, values, since = gtsam.NonlinearFactorGraph(), gtsam.Values(), 0
    return isam.calculateEstimate()


# --- the file's own graph (GTSAM's load2D) and its best known optimum --------------------------
#
# ``roverslam.datasets.gtsam_data.PlanarGraph`` holds a GTSAM planar text file's factors as
# ``gtsam.load2D`` reads them; ``file_graph`` builds that graph (plus a tight prior on the first
# pose, which load2D leaves out) and ``graph_error`` evaluates any trajectory on it, so that
# estimates of different graphs (the paper's odometry model, the EKF) are compared on one cost.
# ``best_reference`` solves it by several strategies and keeps the lowest error: a single
# incremental run can settle in a worse local minimum, and LM polishing a solution finds the
# minimum of its basin only (``REFERENCE_STRATEGIES``).

FILE_PRIOR_SIGMAS = np.array([1e-3, 1e-3, 1e-4])  # [m, m, rad] on the first pose, at the origin
TIE_REL = 1e-9  # best_reference: a later strategy must beat the best by this much (relative)
FINAL_REL_TOL = 1e-6  # iSAM2's final updates stop below this relative decrease of the error


def file_graph(
    g, prior_sigmas: Array = FILE_PRIOR_SIGMAS
) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """The graph ``gtsam.load2D`` reads from the file of ``g`` (a ``PlanarGraph``), keyed X(k)
    for the k-th pose of the chain and L(id) for the file's landmark ``id``, with a
    PriorFactorPose2 of ``prior_sigmas`` (x, y [m], theta [rad]) at the origin on X(0), and the
    values the file's odometry gives: poses composed from the origin, each landmark placed from
    the pose of its first measurement. Factors as GTSAM's ``dataset.cpp``: a BetweenFactorPose2
    per ODOMETRY line with its covariance (Pose2 tangent), a BearingRangeFactor2D per
    measurement with load2D's sigmas (``meas_gtsam_sigmas``)."""
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    graph.add(
        gtsam.PriorFactorPose2(
            X(0), gtsam.Pose2(), gtsam.noiseModel.Diagonal.Sigmas(np.asarray(prior_sigmas, float))
        )
    )
    for k, (d, C) in enumerate(zip(g.odometry, g.odometry_cov, strict=True)):
        model = gtsam.noiseModel.Gaussian.Covariance(np.asarray(C, float))
        graph.add(gtsam.BetweenFactorPose2(X(k), X(k + 1), _pose(d), model))
    for k, lid, (b, r), (sb, sr) in zip(
        g.meas_pose, g.meas_landmark, g.meas_bearing_range, g.meas_gtsam_sigmas, strict=True
    ):
        model = gtsam.noiseModel.Diagonal.Sigmas(np.array([sb, sr], dtype=float))
        graph.add(
            gtsam.BearingRangeFactor2D(
                X(int(k)), L(int(lid)), gtsam.Rot2.fromAngle(float(b)), float(r), model
            )
        )
    q = _compose_steps(g.odometry)
    for k in range(len(q)):
        values.insert(X(k), _pose(q[k]))
    for k, lid, (b, r) in zip(g.meas_pose, g.meas_landmark, g.meas_bearing_range, strict=True):
        if not values.exists(L(int(lid))):
            values.insert(L(int(lid)), gtsam.Point2(*insert(q[int(k)], np.array([r, b]))))
    return graph, values


def _compose_steps(steps: Array) -> Array:
    """(N + 1, 3) poses from the origin composing Pose2 steps (N, 3)."""
    q = np.zeros((len(steps) + 1, 3))
    p = gtsam.Pose2()
    for k, d in enumerate(steps):
        p = p.compose(_pose(d))
        q[k + 1] = _q(p)
    return q


def solve_landmarks(
    g, poses: Array, start: dict[int, Array] | None = None, iterations: int = 50
) -> dict[int, Array]:
    """Each file landmark's position (2,) [m] minimising its bearing-range factors of ``g``
    (load2D's sigmas) with the ``poses`` (N, 3) held: the landmarks are independent given the
    poses, so each is a two-parameter Gauss-Newton problem (step halved until its cost falls;
    stops when no landmark's cost falls). Starts from ``start`` (id -> (2,)) where given, else
    the mean of its measurements placed from their poses."""
    poses = np.asarray(poses, float)
    ids, lab = np.unique(g.meas_landmark, return_inverse=True)
    q = poses[g.meas_pose]
    b, r = g.meas_bearing_range[:, 0], g.meas_bearing_range[:, 1]
    w = 1.0 / g.meas_gtsam_sigmas  # (K, 2): bearing, range
    guess = np.column_stack([q[:, 0] + r * np.cos(q[:, 2] + b), q[:, 1] + r * np.sin(q[:, 2] + b)])
    M = len(ids)
    xy = np.zeros((M, 2))
    np.add.at(xy, lab, guess)
    xy /= np.bincount(lab, minlength=M)[:, None]
    if start:
        for j, i in enumerate(ids):
            if int(i) in start:
                xy[j] = start[int(i)]

    def residuals(p: Array) -> tuple[Array, Array]:
        d = p[lab] - q[:, :2]
        rho2 = np.maximum(np.sum(d * d, axis=1), 1e-12)
        e_b = (np.arctan2(d[:, 1], d[:, 0]) - q[:, 2] - b + np.pi) % (2 * np.pi) - np.pi
        e = np.column_stack([e_b * w[:, 0], (np.sqrt(rho2) - r) * w[:, 1]])
        J = np.empty((len(d), 2, 2))  # d(e)/d(landmark xy), whitened
        J[:, 0, 0], J[:, 0, 1] = -d[:, 1] / rho2, d[:, 0] / rho2
        J[:, 1] = d / np.sqrt(rho2)[:, None]
        J[:, 0] *= w[:, :1]
        J[:, 1] *= w[:, 1:]
        return e, J

    def costs(p: Array) -> Array:
        return np.bincount(lab, np.sum(residuals(p)[0] ** 2, axis=1), minlength=M)

    cost = costs(xy)
    for _ in range(iterations):
        e, J = residuals(xy)
        H = np.zeros((M, 2, 2))
        gr = np.zeros((M, 2))
        np.add.at(H, lab, np.swapaxes(J, 1, 2) @ J)
        np.add.at(gr, lab, np.einsum("kji,kj->ki", J, e))
        step = -np.linalg.solve(H + 1e-12 * np.eye(2), gr[..., None])[..., 0]
        improved = np.zeros(M, dtype=bool)
        alpha = np.ones(M)
        for _ in range(10):
            trial = xy + alpha[:, None] * step
            c = costs(trial)
            better = (c < cost) & ~improved
            xy[better], cost[better] = trial[better], c[better]
            improved |= better
            alpha[~improved] *= 0.5
        if not improved.any():
            break
    return {int(i): xy[j] for j, i in enumerate(ids)}


def _file_values(g, poses: Array, landmarks: dict[int, Array]) -> gtsam.Values:
    values = gtsam.Values()
    for k, p in enumerate(np.asarray(poses, float)):
        values.insert(X(k), _pose(p))
    for lid in np.unique(g.meas_landmark):
        values.insert(L(int(lid)), gtsam.Point2(*np.asarray(landmarks[int(lid)], float)))
    return values


def graph_error(
    g,
    poses: Array,
    landmarks: dict[int, Array] | None = None,
    *,
    prior_sigmas: Array = FILE_PRIOR_SIGMAS,
) -> float:
    """The total error (GTSAM's ``NonlinearFactorGraph.error``: half the sum of the factors'
    squared whitened residuals, dimensionless) of the ``poses`` (N, 3) [m, m, rad], the file's
    first pose at the origin, on the file's graph (``file_graph``). ``landmarks`` (file id ->
    (2,) [m]) are used as given; None re-solves them with the poses held (``solve_landmarks``),
    which scores any estimate by its trajectory alone: the lowest error those poses allow."""
    if len(poses) != len(g.pose_ids):
        raise ValueError(f"{len(poses)} poses for a graph of {len(g.pose_ids)}")
    graph, _ = file_graph(g, prior_sigmas)
    if landmarks is None:
        landmarks = solve_landmarks(g, poses)
    return float(graph.error(_file_values(g, poses, landmarks)))


@dataclass(frozen=True)
class IncrementalSetting:
    """One incremental iSAM2 run over the file in pose order (``isam2_file_graph``): an update
    every ``update_every`` poses, GTSAM's relinearisation threshold (Pose2/Point2 tangent
    units) and skip (a check every that many updates; GTSAM's defaults 0.1 and 10); then up to
    ``final_updates`` updates with no new factors and a forced relinearisation check (iSAM2
    iterated at the end, as batch Gauss-Newton would be), stopping once the graph's error
    falls by less than ``FINAL_REL_TOL`` of itself."""

    update_every: int = 1
    relinearize_threshold: float = 0.1
    relinearize_skip: int = 10
    final_updates: int = 0

    @property
    def name(self) -> str:
        final = f", final {self.final_updates}" if self.final_updates else ""
        return (
            f"isam2(every {self.update_every}, threshold {self.relinearize_threshold:g}, "
            f"skip {self.relinearize_skip}{final})"
        )


def isam2_file_graph(
    g, setting: IncrementalSetting = IncrementalSetting(), prior_sigmas: Array = FILE_PRIOR_SIGMAS
) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """Incremental iSAM2 (QR, as ``_isam2``) over the file's graph in pose order: pose k + 1
    initialised from the current estimate of pose k composed with the file's odometry, a
    landmark from its first measurement and its pose's current estimate; the factors of
    ``setting.update_every`` poses per update. Returns the full graph and iSAM2's estimate."""
    if setting.update_every < 1 or setting.relinearize_skip < 1:
        raise ValueError("update_every and relinearize_skip must be >= 1")
    full, _ = file_graph(g, prior_sigmas)
    params = gtsam.ISAM2Params()
    params.setFactorization("QR")
    params.setRelinearizeThreshold(setting.relinearize_threshold)
    params.relinearizeSkip = setting.relinearize_skip
    isam = gtsam.ISAM2(params)
    # factors of full in file order: the prior, N - 1 odometry lines, then K measurements
    N = len(g.pose_ids)
    by_pose = np.searchsorted(g.meas_pose, np.arange(N + 1))  # measurements sorted by pose
    if np.any(np.diff(g.meas_pose) < 0):
        raise ValueError("measurements must follow their pose (PlanarGraph order)")
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    known: set[int] = set()
    last = gtsam.Pose2()
    pending: list[int] = []
    for k in range(N):
        graph.add(full.at(0 if k == 0 else k))  # the prior, or odometry k-1 -> k
        p = last if k == 0 else last.compose(_pose(g.odometry[k - 1]))
        values.insert(X(k), p)
        pending.append(k)
        q = _q(p)
        for m in range(by_pose[k], by_pose[k + 1]):
            lid = int(g.meas_landmark[m])
            graph.add(full.at(N + m))
            if lid not in known:
                known.add(lid)
                b, r = g.meas_bearing_range[m]
                values.insert(L(lid), gtsam.Point2(*insert(q, np.array([r, b]))))
        last = p
        if len(pending) == setting.update_every or k == N - 1:
            isam.update(graph, values)
            last = isam.calculateEstimatePose2(X(k))
            graph, values, pending = gtsam.NonlinearFactorGraph(), gtsam.Values(), []
    estimate = isam.calculateEstimate()
    error = full.error(estimate)
    for _ in range(setting.final_updates):
        isam.update(gtsam.NonlinearFactorGraph(), gtsam.Values(), force_relinearize=True)
        estimate, before = isam.calculateEstimate(), error
        error = full.error(estimate)
        if before - error < FINAL_REL_TOL * before:
            break
    return full, estimate


def _polish(
    graph: gtsam.NonlinearFactorGraph, start: gtsam.Values, method: str, max_iterations: int
) -> gtsam.Values:
    if method == "lm":
        params = gtsam.LevenbergMarquardtParams()
        params.setLinearSolverType("MULTIFRONTAL_QR")
        params.setRelativeErrorTol(1e-9)
        params.setAbsoluteErrorTol(1e-9)
        params.setMaxIterations(max_iterations)
        return gtsam.LevenbergMarquardtOptimizer(graph, start, params).optimize()
    params = gtsam.DoglegParams()
    params.setLinearSolverType("MULTIFRONTAL_QR")
    params.setRelativeErrorTol(1e-9)
    params.setAbsoluteErrorTol(1e-9)
    params.setMaxIterations(max_iterations)
    return gtsam.DoglegOptimizer(graph, start, params).optimize()


# The reference's strategies (``best_reference``): the incremental runs, each then polished by
# LM and by Dogleg; GTSAM's defaults first
REFERENCE_STRATEGIES = (
    IncrementalSetting(1, 0.1, 10),
    IncrementalSetting(10, 0.1, 10),
    IncrementalSetting(1, 0.01, 1),
    IncrementalSetting(5, 0.1, 1),
)


@dataclass
class FileOptimum:
    """``best_reference``'s result: the lowest-error solution found, the strategy that found
    it, and every strategy's total error on the file's graph (``graph_error``'s units)."""

    poses: Array  # (N, 3) [m, m, rad], the file's first pose at the origin
    landmarks: dict[int, Array]  # file id -> (2,) [m]
    error: float
    strategy: str
    errors: dict[str, float]  # strategy -> total error
    runtimes_s: dict[str, float]  # strategy -> wall time [s] (a polish: its own time)


def best_reference(
    g,
    settings: Sequence[IncrementalSetting] = REFERENCE_STRATEGIES,
    starts: dict[str, Array] | None = None,
    *,
    prior_sigmas: Array = FILE_PRIOR_SIGMAS,
    max_iterations: int = 200,
) -> FileOptimum:
    """The lowest-error solution of the file's graph (``file_graph``) found by these
    strategies: each incremental setting (``isam2_file_graph``) as it ends, then batch LM and
    Dogleg started from it (``"<setting> + lm"``, ``"... + dogleg"``); LM and Dogleg from the
    file's odometry (``"odometry + lm"``, ...); and LM and Dogleg from each of ``starts`` (name
    -> poses (N, 3), landmarks re-solved with the poses held: ``solve_landmarks``). All errors
    are ``graph_error``'s, on the same graph; of solutions within ``TIE_REL`` of each other the
    first found is kept (the settings in the order given). LM and Dogleg stop at a relative
    decrease of 1e-9 or ``max_iterations``. Raises ``EstimationError`` when GTSAM finds the system
    indeterminate."""
    graph, odo_values = file_graph(g, prior_sigmas)
    errors: dict[str, float] = {}
    times: dict[str, float] = {}
    best: tuple[float, str, gtsam.Values] | None = None

    def keep(name: str, values: gtsam.Values, t0: float) -> None:
        nonlocal best
        times[name] = time.perf_counter() - t0
        errors[name] = float(graph.error(values))
        if best is None or errors[name] < best[0] * (1.0 - TIE_REL):  # ties: the first
            best = (errors[name], name, values)

    seeds: list[tuple[str, gtsam.Values]] = [("odometry", odo_values)]
    try:
        for s in settings:
            t0 = time.perf_counter()
            _, values = isam2_file_graph(g, s, prior_sigmas)
            keep(s.name, values, t0)
            seeds.append((s.name, values))
        for name, poses in (starts or {}).items():
            seeds.append((name, _file_values(g, poses, solve_landmarks(g, poses))))
        for name, start in seeds:
            for method in ("lm", "dogleg"):
                t0 = time.perf_counter()
                keep(f"{name} + {method}", _polish(graph, start, method, max_iterations), t0)
    except RuntimeError as e:
        raise EstimationError(f"the file's graph: indeterminate system ({e})") from e
    assert best is not None
    err, name, values = best
    N = len(g.pose_ids)
    poses = np.array([_q(values.atPose2(X(k))) for k in range(N)])
    lms = {int(i): np.asarray(values.atPoint2(L(int(i)))) for i in np.unique(g.meas_landmark)}
    return FileOptimum(poses, lms, err, name, errors, times)


def file_estimate(
    g,
    poses: Array,
    landmarks: dict[int, Array],
    name: str,
    runtime_s: float = 0.0,
    notes: dict | None = None,
) -> Estimate:
    """An ``Estimate`` of the file's graph: ``poses`` (N, 3) at t = k s (gtsam_data's nominal
    steps), the landmarks in the order of their first measurement, and each measurement
    associated with its file id's landmark (the oracle's association, per pose, in file
    order: the frames' observation order)."""
    order = list(dict.fromkeys(int(i) for i in g.meas_landmark))
    index = {lid: j for j, lid in enumerate(order)}
    N = len(g.pose_ids)
    by_pose = np.searchsorted(g.meas_pose, np.arange(N + 1))
    lab = np.array([index[int(i)] for i in g.meas_landmark], dtype=np.int64)
    return Estimate(
        name=name,
        times=np.arange(N, dtype=float),
        poses=np.asarray(poses, float),
        landmark_xy=np.array([landmarks[i] for i in order], dtype=float).reshape(-1, 2),
        landmark_cov=np.full((len(order), 2, 2), np.nan),
        associations=[lab[by_pose[k] : by_pose[k + 1]] for k in range(N)],
        runtime_s=runtime_s,
        n_steps=N,
        notes=dict(notes or {}),
    )


def run_file_graph(
    g,
    solver: Solver = "isam2",
    setting: IncrementalSetting = IncrementalSetting(),
    *,
    name: str | None = None,
    lm_init: Literal["dead-reckoning", "isam2"] = "isam2",
    prior_sigmas: Array = FILE_PRIOR_SIGMAS,
) -> Estimate:
    """The file's own graph (``file_graph``: GTSAM's load2D factors, the file's association)
    solved by incremental iSAM2 (``isam2_file_graph`` with ``setting``) or by batch LM started
    from that iSAM2 solution or from the file's odometry (``lm_init="dead-reckoning"``). An
    oracle: ``g`` holds the file's landmark ids, which are its association. ``notes`` carry
    the total error (``graph_error``'s units) and the setting."""
    t0 = time.perf_counter()
    try:
        if solver == "lm" and lm_init == "dead-reckoning":
            graph, values = file_graph(g, prior_sigmas)
        else:
            graph, values = isam2_file_graph(g, setting, prior_sigmas)
        if solver == "lm":
            values = _polish(graph, values, "lm", 200)
    except RuntimeError as e:
        raise EstimationError(f"the file's graph: indeterminate system ({e})") from e
    runtime = time.perf_counter() - t0
    N = len(g.pose_ids)
    poses = np.array([_q(values.atPose2(X(k))) for k in range(N)])
    lms = {int(i): np.asarray(values.atPoint2(L(int(i)))) for i in np.unique(g.meas_landmark)}
    notes = {
        "solver": solver,
        "graph": "the file's (load2D)",
        "graph_error": float(graph.error(values)),
        "setting": setting.name,
        "lm_init": lm_init if solver == "lm" else None,
        "landmarks": len(lms),
    }
    return file_estimate(g, poses, lms, name or solver, runtime, notes)
