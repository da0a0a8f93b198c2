"""The landmark graphs' pass over the epochs (``run_graph`` in landmark.py): the factors of
each epoch (``_GraphBuilder``) and their way into iSAM2 and the LM graph (``_Chain``), with
the front end's association (frontend.py) in between.

The odometry: a PriorFactorPose2 from the initial pose and P0, a BetweenFactorPose2 per epoch
from the odometry samples composed with Eqs. (6)-(7) (``motion.compose_odometry``). In
``"absolute"`` IMU yaw mode the between factors carry the composed translation with an
uninformative rotation (sigma 10 rad) and each pose gets a heading prior from the IMU yaw
(sigma_psi): an approximation that ignores the correlation of consecutive headings' noise.
An odometry sample with dt == 0 (the IMU's reference reading at t = 0) moves nothing and sets
the yaw the increments are taken from (``motion.odometry_inputs``).

Landmark walk (``landmark_walk_m``, as the EKF's: slam/ekf.py). An extracted rock's fitted
centre moves with the side the LIDAR sees, so part of its error repeats from scan to scan. With
a walk, each re-observation of a landmark goes on a new Point2 W(n), joined to the landmark's
previous variable by a BetweenFactorPoint2 of zero mean and sigma_w per axis: the apparent
centre's random walk, the smoothing counterpart of the EKF's sigma_w^2 I added to a re-observed
landmark's covariance (a stabilising process noise, Bar-Shalom, Li & Kirubarajan 2001,
Sec. 6.2). The landmark's current variable is its latest; association gates on it and the map
reports it. Zero (the default): one L(id) per landmark.

Cost (``GraphOptions.gate_reorder``, ``partial_relinearization``, ``wildfire``; the
measurements in docs/design/graph_walk.md). A rock's current variable can sit deep in the
Bayes tree (behind its walk chain, or under the poses that saw it), where the gate's joint
marginal is slow: with ``gate_reorder`` each epoch's update re-eliminates the rocks within the
gate's reach last and the new pose at the root (iSAM2's ``constrainedKeys`` and
``extraReelimKeys``), so that the next gate's joint marginal of that pose and those rocks, and
the pose's own online marginal, come from the top of the tree. The gate of epoch k then needs
no update of its own: X(k), added with its between factor alone, would have the previous
pose's marginal propagated through that factor (``frontend._propagated``, the factor
linearised where iSAM2 linearises it), at the predicted pose, with the landmarks' estimates
of the last update; the pose, odometry and landmark factors of the epoch go in one update
after the association. (Without ``gate_reorder``, or after a held chain, or with a heading
prior on the pose, the gate follows an update with the pose alone, as before.) The
relinearisation check descends only into the cliques an update touched (Kaess et
al. 2012, Sec. 4.3), and the back-substitution stops where a variable changes by less than
``wildfire`` (Alg. 7): both trade exactness of the online estimate below those thresholds
for time, as iSAM2's relinearisation threshold already does.

Factorization (``GraphOptions.factorization``; docs/design/graph_walk.md, "Elimination").
iSAM2 eliminates each clique by Cholesky of its factors' summed information by default
(GTSAM's ``EliminatePreferCholesky``), or by Householder QR of their stacked rows. The two give
the same estimate to round-off; QR's cost grows with the rows stacked on a clique, and where
many rocks are in reach the top clique gathers hundreds of cached factors, each as wide as
its separator. Cholesky of this system (a 5 m start prior against millimetre-level odometry)
can be declared indeterminate where QR is not: such an update (``_Chain.update``), or the
guard's re-seed, puts every factor into a fresh iSAM2 at the linearisation point (a batch
step, reordered), by Cholesky in the update's constrained ordering; should that fail too, by
Cholesky in COLAMD's own ordering (on dense_rocks the constrained one failed where this did
not, near the new pose, which it eliminates last, after every rock in reach), and else by
QR, which the run keeps (``notes["refactored"]``: the epochs and the factorization taken).

Re-elimination (``GraphOptions.refresh_every``, ``refresh_min_obs``; docs/design/graph_walk.md,
"Re-elimination"). Each incremental update re-eliminates only the top of the Bayes tree, in an
ordering of its own (the rocks in reach last with ``gate_reorder``); where a scan re-observes
many rocks, each update leaves below the root many one-variable walk cliques whose separators
hold most of the root's rocks, and iSAM2 keeps for each a cached factor as wide as its
separator (with Cholesky a dense square): the tree's memory grows faster than the variables.
After every ``refresh_every``-th update that brings at least ``refresh_min_obs`` landmark
factors, iSAM2 is rebuilt from its factors at its linearisation point with one ordering of the
whole graph (``_refresh``, ``_fresh``; this update's constrained ordering kept, so the gate's
rocks stay at the root): the periodic variable reordering of the original iSAM (Kaess,
Ranganathan & Dellaert 2008, Sec. V-B), without its relinearisation. The rebuilt iSAM2 takes
the whole Gauss-Newton step where the incremental one stopped below ``wildfire``; the
epochs are ``notes["refreshed"]``. Below ``refresh_min_obs`` factors an update counts for
nothing: a sparser traverse never rebuilds and is the run without it, bit for bit. A fresh
iSAM2 (a rebuild, or "Factorization"'s) hands the C heap's free pages back to the system
before its build and at the end of its epoch (``common.release_freed_memory``): glibc keeps
a freed tree's tens of thousands of blocks resident, and the fresh tree, of other sizes,
took new pages beside them. A run with a dense update (``dense``) takes its final landmark
marginals (and LM's) from a tree in COLAMD's ordering, a marginal per key (landmark.py),
not from a root of every landmark.

Run-off guard (``GraphOptions.runoff_guard_m``, ``runoff_guard_rad``, ``runoff_optimizer``;
docs/design/graph_walk.md, "long_1km"). Where the rock field is sparse (one rock in view, long
dead-reckoning stretches) the graph keeps a weak, curved direction (a rotation of the recent
trajectory about the part that fixes it) along which iSAM2's undamped Gauss-Newton step of an
update can land metres past the optimum and then diverge. After each update the newest pose's
estimate is compared with its value before the update (its prediction for a new pose); a move
past either bound is taken as a run-off: batch Levenberg-Marquardt over every factor, started
from the lower-error of iSAM2's estimate and its linearisation point, and a fresh iSAM2 loaded
with the factors at LM's solution, the periodic batch step of the original iSAM (Kaess,
Ranganathan & Dellaert 2008, "iSAM: Incremental Smoothing and Mapping", IEEE T-RO 24(6)),
which relinearises every variable and reorders. The fresh iSAM2 takes ``runoff_optimizer``'s
steps: Powell's dogleg by default (a trust region, Rosen, Kaess & Leonard 2012, RISE), as the
graph that ran off once runs off again under Gauss-Newton, so the guard's work is then done; with
Gauss-Newton it keeps checking and re-solves at each run-off. A run where the guard fired ends
with one more batch step (``landmark._pass``), so that its smoothed estimate is LM's optimum of
the whole graph, not the last update's. An update within the bounds
leaves everything as it was: a run where the guard never fires is the unguarded run, bit for
bit. The guard reads only the estimates, never the truth.

Batching (``update_every``, ``relinearize_skip``; both 1 by default, one update and one
relinearisation check per epoch). With ``update_every`` > 1 an epoch that brings no landmark
factor holds its pose and odometry factor back for the next update (its pose's estimate is the
previous one composed with the odometry, which is how it is initialised, so waiting changes
only when relinearisation happens), and with the oracle the factors of up to ``update_every``
epochs go in one update (the oracle needs no estimate to associate; new poses and landmarks
are initialised from the latest estimate composed with the odometry since). The gated front
end updates once an epoch with ``gate_reorder`` ("Cost"), twice without it (the pose before
its gate, the landmark factors after). Online marginals need an update per
epoch and turn holding off. ``relinearize_skip`` k checks the linearisation point every k-th
update instead of at each (Kaess et al. 2012, Alg. 6: the fluid relinearisation's check,
skipped in between).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import gtsam
import numpy as np
from gtsam.symbol_shorthand import L, W, X

from ..estimate import Array, Epoch, finite_observations
from ..motion import (
    OdometryNoise,
    compose_odometry,
    insert,
    slip_odometry_inputs,
)
from ..tentative import increment_noise
from .common import (
    Solver,
    _bearing_range,
    _isam2,
    _lm_params,
    _pose,
    _q,
    body_to_world,
    release_freed_memory,
    world_to_body,
)
from .frontend import _Frontend
from .options import GraphOptions

ODOMETRY_FLOOR = np.diag([1e-3, 1e-3, 1e-5]) ** 2  # added to each between factor's covariance
REACH_SLACK_M = 5.0  # [m] beyond the gate's candidate radius: the pose moves in the update


def factors_and_point(isam: gtsam.ISAM2) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """Copies of iSAM2's factors and linearisation point (the factors shared, not copied).
    GTSAM's Python binding returns ``getFactorsUnsafe()`` and ``getLinearizationPoint()`` as
    references that keep the iSAM2, and its Bayes tree, alive while they live: a rebuild that
    held them built the fresh tree beside the old one."""
    graph = gtsam.NonlinearFactorGraph(isam.getFactorsUnsafe())
    return graph, gtsam.Values(isam.getLinearizationPoint())


class _GraphBuilder:
    """Turns epochs into factors; shared by both solvers."""

    def __init__(self, q0: Array, P0: Array, noise: OdometryNoise) -> None:
        self.noise = noise
        self.prev_yaw = float(q0[2])  # replaced by the IMU's reference sample when there is one
        self.prev_pitch = float("nan")  # the IMU's pitch before the next sample (slip table)
        floor = np.diag([1e-12, 1e-12, 1e-14])
        self.prior = gtsam.PriorFactorPose2(
            X(0), _pose(q0), gtsam.noiseModel.Gaussian.Covariance(world_to_body(P0, q0[2]) + floor)
        )
        # the last between factor's relative pose and covariance (X(k-1)'s body frame), for a
        # gate on the propagated marginal; None at the prior or with a heading prior
        self.step: tuple[gtsam.Pose2, Array] | None = None

    def odometry(self, k: int, ep: Epoch) -> tuple[list, Array, Array]:
        """Factors linking X(k-1) to X(k), the relative motion (3,) and its covariance (3, 3)
        in X(k-1)'s frame (for the tentative landmarks)."""
        mode = self.noise.yaw_mode
        # the expected slip: the constant, or the slip table at the IMU's pitch
        us, sigmas, self.prev_yaw, self.prev_pitch = slip_odometry_inputs(
            ep.odometry, self.prev_yaw, self.prev_pitch, "increment", self.noise
        )
        rel, C_start = compose_odometry(us, self.noise, sigmas)
        C_tent = (
            C_start
            if mode == "increment"
            else compose_odometry(us, increment_noise(self.noise), sigmas)[1]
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
        # the step as the gate propagates it (``_Chain._associate``): none with a heading prior
        self.step = None if mode == "absolute" else (_pose(rel), C)
        return factors, rel, C_tent

    def pose(self, k: int, ep: Epoch, q_prev: Array, graph, values) -> tuple[Array, Array, Array]:
        """Add X(k) (initialised from ``q_prev`` composed with the odometry) with its prior or
        odometry factors; returns its initial value, the relative motion and its covariance."""
        if k == 0:
            self.step = None
            graph.add(self.prior)
            q_now, rel, C_tent = q_prev, np.zeros(3), np.zeros((3, 3))
            # the IMU's reference sample, if any, sets the yaw the next increments start from
            _, _, self.prev_yaw, self.prev_pitch = slip_odometry_inputs(
                ep.odometry, self.prev_yaw, self.prev_pitch, "increment", self.noise
            )
        else:
            fs, rel, C_tent = self.odometry(k, ep)
            for f in fs:
                graph.add(f)
            q_now = _q(_pose(q_prev).compose(_pose(rel)))
        values.insert(X(k), _pose(q_now))
        return q_now, rel, C_tent


class _Chain:
    """``run_graph``'s pass over the epochs: the factor builder and front end, the iSAM2 solver
    (None for LM from dead reckoning with the oracle), the LM graph and its dead-reckoning
    start, the factors held back for a later update (module doc, "Batching"), and the online
    poses and marginals. ``epochs`` may grow between calls of ``epoch`` (the stepper of
    incremental.py appends one per step; the online arrays grow with it), and ``epoch`` holds
    nothing back at the last epoch of ``epochs`` as it stands."""

    def __init__(
        self,
        epochs: Sequence[Epoch],
        q0: Array,
        b: _GraphBuilder,
        fe: _Frontend,
        isam: gtsam.ISAM2 | None,
        solver: Solver,
        o: GraphOptions,
        mirror_lm: bool = False,
    ) -> None:
        self.epochs, self.b, self.fe, self.isam, self.solver = epochs, b, fe, isam, solver
        walk_m = o.landmark_walk_m
        self.walk_m, self.walks = walk_m, 0  # the landmark walk [m] and its variables so far
        self.walk_model = gtsam.noiseModel.Isotropic.Sigma(2, max(walk_m, 1e-9))
        self.oracle = o.association == "oracle"
        self.update_every, self.online_marginals = o.update_every, o.online_marginals
        self.gate_reorder = o.gate_reorder
        self.o = o  # for a re-seeded iSAM2 (``_reseed``)
        self.guard_m, self.guard_rad = o.runoff_guard_m, o.runoff_guard_rad
        self.reseeds: list[int] = []  # the epochs whose update the guard re-solved
        self.reseed_s = 0.0  # [s] in the guard's LM and re-seeding
        self.factors = 0  # in iSAM2 (``update``)
        self._step = o.optimizer  # iSAM2's (a re-seed's ``runoff_optimizer``)
        self._reach: list[int] = []  # the rocks the single update eliminated last
        self.refactored: list[tuple[int, str]] = []  # (epoch, factorization): ``update``
        self.refresh_every, self.refresh_min_obs = o.refresh_every, o.refresh_min_obs
        self.dense_updates = 0  # updates of at least refresh_min_obs factors since a refresh
        self.dense = False  # an update has brought refresh_min_obs landmark factors (``_update``)
        self.built = False  # a fresh iSAM2 was built this epoch (``_fresh``)
        self.refreshed: list[int] = []  # the epochs after whose update iSAM2 was rebuilt
        self.refresh_s = 0.0  # [s] in those rebuilds
        self.lm = solver == "lm" or mirror_lm  # the LM graph and its dead-reckoning start
        N = len(epochs)
        self.online = np.zeros((N, 3))
        self.online_cov = np.full((N, 3, 3), np.nan)
        self.marg_s = 0.0  # [s] in the online marginals
        self.full_graph, self.dr_values = gtsam.NonlinearFactorGraph(), gtsam.Values()  # for LM
        self.q_prev = self.q_dr = q0
        # update_every > 1: the factors of an epoch may wait for a later update (module doc)
        self.held, self.held_values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        self.merged = self.single = False  # this epoch: a held chain merged; one update
        self.estimate: gtsam.Values | None = None  # iSAM2's at the end (landmark._isam2_solve)

    def epoch(self, k: int, ids_k) -> None:
        """Add epoch ``k``: its pose and odometry, its associated observations, an update."""
        ep = self.epochs[k]
        if k >= len(self.online):  # epochs appended since (incremental.py): room to double
            n = max(k + 1 - len(self.online), len(self.online))
            self.online = np.concatenate([self.online, np.zeros((n, 3))])
            self.online_cov = np.concatenate([self.online_cov, np.full((n, 3, 3), np.nan)])
        graph, values, q_pred = self._extend(k, ep)
        before = self.fe.landmarks
        graph, values, q_now, facs = self._associate(k, ep, ids_k, graph, values, q_pred)
        self._observe(k, ep, facs, before, graph, values, q_now)
        self._update(k, facs, graph, values, q_now, q_pred)
        if self.built:  # a fresh tree this epoch: the heap's free pages back (``_fresh``)
            self.built = False
            release_freed_memory()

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
        self.merged = bool(self.held.size())  # a held chain: the gate needs X(k) in iSAM2
        if self.held.size():  # the held-back chain goes in with this epoch's factors
            self.held.push_back(graph)
            self.held_values.insert(values)
            graph, values = self.held, self.held_values
            self.held, self.held_values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        return graph, values, q_pred

    def _associate(self, k: int, ep: Epoch, ids_k, graph, values, q_pred: Array):
        """(graph, values, q_now, facs): the observations' (epoch, index, landmark) factors to
        add, and the pose they are gated from; without the single update ("Cost") the gated
        front end first updates with the new pose (then graph and values come back empty)."""
        fe, isam = self.fe, self.isam
        self.single = False
        if self.oracle:
            return graph, values, q_pred, fe.oracle(k, ep, ids_k)
        if self.update_every > 1 and len(finite_observations(ep.observations)) == 0:
            return graph, values, q_pred, fe.gated(k, ep, isam, q_pred)  # type: ignore[arg-type]
        step = self.b.step
        self.single = self.gate_reorder and step is not None and not self.merged
        if self.single:
            # one update per epoch (module doc, "Cost"): the gate's marginal is the previous
            # pose's propagated through the odometry; this epoch's factors wait for _update
            facs = fe.gated(k, ep, isam, q_pred, (X(k - 1), *step))  # type: ignore[misc, arg-type]
            return graph, values, q_pred, facs
        keep = finite_observations(ep.observations)
        if self.gate_reorder and fe.landmarks and len(keep):
            # a rock's current variable may sit deep in the Bayes tree (behind its walk chain,
            # or under many poses), where the gate's joint marginal is slow: re-eliminate the
            # rocks in reach last (module doc, "Cost")
            reach = max(ep.observations[i].range for i in keep) + fe.margin_m + REACH_SLACK_M
            last, again = gtsam.KeyGroupMap(), gtsam.KeyList()
            for j in fe.in_reach(isam, q_pred, reach)[1]:  # type: ignore[arg-type]
                last.insert2(fe.keys[j], 1)
                again.push_back(fe.keys[j])
            last.insert2(X(k), 1)
            self.update(k, graph, values, last, again)
        else:
            self.update(k, graph, values)
        # batched: the new pose's estimate is the prediction (a chain extension moves nothing
        # else but for relinearisation), without another back-substitution
        if self.update_every > 1:
            q_now = q_pred
        else:
            q_now = self._guard(k, q_pred)
        facs = fe.gated(k, ep, self.isam, q_now)  # type: ignore[arg-type]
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
        xy = fe.reach_xy  # this epoch's gate read every landmark's estimate: the same values
        if values.exists(last):
            start = values.atPoint2(last)
        elif xy is not None and j < len(xy):
            start = xy[j]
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
        N = len(self.epochs)
        has_isam = self.isam is not None  # no local reference: a rebuild frees the old tree
        online_isam2 = self.online_marginals and self.solver == "isam2"
        hold = self.update_every > 1 and k < N - 1 and not online_isam2
        hold = hold and (not facs or (self.oracle and (k + 1) % self.update_every != 0))
        if self.refresh_every > 0 and len(facs) >= self.refresh_min_obs:
            self.dense = True  # a dense rock field (module doc, "Re-elimination"), with or
            # without iSAM2 (LM from dead reckoning with the oracle: landmark._lm_solve)
        if has_isam and hold:
            self.held, self.held_values = graph, values
            self.q_prev = self.online[k] = q_now
        elif has_isam:
            last = again = None
            if self.single:
                last, _, again = self._gate_order(k, q_now)
            self.update(k, graph, values, last, again)
            self._refresh(k, len(facs), last)
            self.q_prev = self._guard(k, q_now)
            self.online[k] = self.q_prev
            if online_isam2:
                tm = time.perf_counter()
                self.online_cov[k] = body_to_world(self._online_marginal(k), self.q_prev[2])
                self.marg_s += time.perf_counter() - tm
        else:
            self.q_prev = q_pred

    def update(self, k: int, graph, values, last=None, again=None) -> None:
        """iSAM2's update of epoch ``k`` with ``graph`` and ``values``, ``last`` and ``again``
        iSAM2's constrainedKeys and extraReelimKeys. Where a Cholesky iSAM2 declares the
        system indeterminate (module doc, "Factorization"), its factors are eliminated anew in
        a fresh iSAM2 at its linearisation point (a batch step, the variables reordered), by
        Cholesky and, should that fail too, by QR, which goes on from there."""
        isam, self.fe.joint = self.isam, None  # the next gate's joint is of the tree before
        try:
            isam.update(graph, values, [], last, None, again)  # type: ignore[union-attr]
            self.factors += graph.size()
            return
        except RuntimeError:
            if isam.params().getFactorization() != "CHOLESKY":  # type: ignore[union-attr]
                raise
        factors, lin = factors_and_point(isam)
        if factors.size() == self.factors:  # the failed update had not added them yet
            factors.push_back(graph)
        for key in values.keys():
            if not lin.exists(key):  # a pose X(k) or a rock's Point2
                pose = gtsam.Symbol(key).chr() == ord("x")
                lin.insert(key, values.atPose2(key) if pose else values.atPoint2(key))
        isam = self.isam = None  # the old Bayes tree freed before the fresh one is built
        self.isam, f = self._fresh(factors, lin, self._step, last)
        self.refactored.append((k, f))

    def _refresh(self, k: int, n_obs: int, last) -> None:
        """After the ``refresh_every``-th update since the last rebuild that brought at least
        ``refresh_min_obs`` landmark factors (``n_obs``, this update's), iSAM2 rebuilt from
        its factors at its linearisation point (``_fresh``, with this update's constrained
        ordering ``last``): module doc, "Re-elimination"."""
        if self.refresh_every <= 0 or n_obs < self.refresh_min_obs:
            return
        self.dense_updates += 1
        if self.dense_updates < self.refresh_every:
            return
        t0 = time.perf_counter()
        factors, lin = factors_and_point(self.isam)
        self.isam = None  # the old Bayes tree freed before the fresh one is built
        self.isam, f = self._fresh(factors, lin, self._step, last)
        if f != self.o.factorization:
            self.refactored.append((k, f))
        self.dense_updates = 0
        self.refreshed.append(k)
        self.refresh_s += time.perf_counter() - t0

    def _fresh(self, factors, values, step, last=None) -> tuple[gtsam.ISAM2, str]:
        """A fresh iSAM2 of ``step``'s optimizer loaded with ``factors`` at ``values``, and the
        factorization it took: the run's factorization in the constrained ordering ``last``,
        where that is declared indeterminate the same in COLAMD's own ordering (module doc,
        "Factorization"), and else QR in ``last``; the C heap's free pages returned to the
        system before each (``release_freed_memory``: the callers free the old tree first)
        and at the end of the epoch (``epoch``: the pages the epoch's marginals freed too).
        Raises GTSAM's RuntimeError where QR fails too."""
        o = self.o
        tries = [(o.factorization, last)]
        if last is not None:
            tries.append((o.factorization, None))
        if o.factorization != "QR":
            tries.append(("QR", last))
        for n, (f, order) in enumerate(tries):
            release_freed_memory()  # the old tree's, or a failed try's (common.py)
            fresh = _isam2(o.relinearize_skip, o.partial_relinearization, o.wildfire, step, f)
            try:
                fresh.update(factors, values, [], order)
                break
            except RuntimeError:
                if n == len(tries) - 1:
                    raise
                del fresh  # the failed try's tree freed before the next is built
        self.built = True  # and once more at the end of the epoch (``epoch``)
        self.factors = factors.size()
        return fresh, f

    def _online_marginal(self, k: int) -> Array:
        """X(k)'s marginal (3, 3) after epoch ``k``'s update. After the single update (module
        doc, "Cost") it is the pose's block of one joint marginal of X(k) and the rocks that
        update eliminated last (``_gate_order``), kept for the next gate (``_Frontend.joint``):
        both are marginals of the same root clique, which each query marginalises anew."""
        isam, reach = self.isam, self._reach if self.single else []
        if not reach:
            return isam.marginalCovariance(X(k))  # type: ignore[union-attr]
        keys = [X(k), *reach]
        P = isam.jointMarginalCovariance(gtsam.KeyVector(keys)).fullMatrix()  # type: ignore[union-attr]
        self.fe.joint = (keys, P)
        return P[:3, :3]

    def _gate_order(self, k: int, q_now: Array):
        """The single update's ordering (module doc, "Cost"): the current variables of the
        landmarks within the gate's reach of ``q_now`` re-eliminated and eliminated last, then
        X(k) at the root, so that the next gate's joint marginal of X(k) and those landmarks
        and X(k)'s own marginal come from the top of the Bayes tree. Returns iSAM2's
        (constrainedKeys, noRelinKeys, extraReelimKeys)."""
        fe, ep = self.fe, self.epochs[k]
        last, again = gtsam.KeyGroupMap(), gtsam.KeyList()
        xy, self._reach = fe.reach_xy, []
        if xy is not None and len(xy):
            keep = fe.keep  # this epoch's, from its gate
            reach = max(ep.observations[i].range for i in keep) + fe.margin_m + REACH_SLACK_M
            near = np.flatnonzero(np.hypot(*(xy - q_now[:2]).T) <= reach)
            self._reach = [fe.keys[j] for j in [*near.tolist(), *range(len(xy), fe.landmarks)]]
            for key in self._reach:
                last.insert2(key, 1)
                again.push_back(key)
        # the groups must run from 1 without a gap: GTSAM's constrained COLAMD orders a lone
        # group 2 into a wrong ordering ("given ordering contains variables that are not
        # involved"), which an epoch with no landmark in reach would ask for
        last.insert2(X(k), 2 if again.size() else 1)
        return last, None, again

    def _guard(self, k: int, q_before: Array) -> Array:
        """The newest pose's estimate after an iSAM2 update; where the update moved it from
        ``q_before`` (its estimate before the update, or its prediction) by more than
        ``runoff_guard_m`` in position or ``runoff_guard_rad`` in heading, the update's
        Gauss-Newton step is taken to have run off (module doc, "Run-off guard") and is
        replaced by ``_reseed``'s damped batch solve."""
        isam = self.isam
        q = _q(isam.calculateEstimatePose2(X(k)))  # type: ignore[union-attr]
        if self.guard_m <= 0.0 and self.guard_rad <= 0.0:
            return q
        d = q - q_before
        d_psi = abs(np.arctan2(np.sin(d[2]), np.cos(d[2])))
        far_m = self.guard_m > 0.0 and np.hypot(d[0], d[1]) > self.guard_m
        far_rad = self.guard_rad > 0.0 and d_psi > self.guard_rad
        if not (far_m or far_rad):
            return q
        self._reseed(k)
        return _q(self.isam.calculateEstimatePose2(X(k)))  # type: ignore[union-attr]

    def _reseed(self, k: int) -> None:
        """Batch Levenberg-Marquardt over every factor in iSAM2, started from its estimate,
        and a fresh iSAM2 loaded with those factors at LM's solution: the periodic batch step
        of the original iSAM (Kaess, Ranganathan & Dellaert 2008, Sec. V-B), which
        relinearises every variable and reorders, with LM's damping in place of the undamped
        step (module doc, "Run-off guard")."""
        t0 = time.perf_counter()
        old = self.isam
        factors = old.getFactorsUnsafe()  # type: ignore[union-attr]
        # LM starts from the lower-error of iSAM2's estimate and its linearisation point (the
        # values before the step, new variables at their prediction): after a run-off the
        # latter is near the optimum and LM needs fewer iterations from it
        starts = (old.calculateEstimate(), old.getLinearizationPoint())  # type: ignore[union-attr]
        start = min(starts, key=factors.error)
        o = self.o
        params = _lm_params(o.factorization)
        result = gtsam.LevenbergMarquardtOptimizer(factors, start, params).optimize()
        step = self._step = o.runoff_optimizer
        fresh, f = self._fresh(factors, result, step)
        if f != o.factorization:
            self.refactored.append((k, f))
        if step == "dogleg":  # a trust region bounds every step from here on: no more checks
            self.guard_m = self.guard_rad = 0.0
        self.isam = fresh
        self.reseeds.append(k)
        self.reseed_s += time.perf_counter() - t0
