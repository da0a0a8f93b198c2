"""The seed paper's EKF-SLAM (Eqs. 6-13), after Bailey & Durrant-Whyte (2006) [25].

State q' = (x, y, psi, x_1, y_1, ..., x_M, y_M) and its covariance P. Each epoch reads as
predict (Eqs. 6-7, from every odometry sample) / associate / update (Eqs. 11-13) / augment
(Eqs. 8-10, a landmark inserted at first sight with the insertion Jacobian Y).

Options (``EkfOptions``):
- ``update="random"`` (the paper: one randomly selected re-observed landmark per LIDAR epoch,
  seeded) or ``"all"`` (every re-observed landmark of the epoch in one batch update);
- ``joseph``: the Joseph form (I-KH) P (I-KH)^T + K W K^T, evaluated in O(n^2 k) as
  P - K(HP) - (K(HP))^T + K S K^T; otherwise Eq. (12) as P - K S K^T (equal for the optimal
  gain, and symmetric);
- ``order="insert-first"`` (the default, the paper's order): insert the new landmarks, then
  update with a re-observed one. ``"update-first"``: update with the re-observed landmarks,
  then insert the new ones from the corrected pose. In a re-run with large odometry noise only
  update-first stayed consistent (an insertion from the uncorrected pose carries the pose error
  into the new landmark as if it were independent); on the paper's scenario both are
  consistent (benchmarks/bench_slam.py) and insert-first is kept as the paper's EKF;
- ``association``: ``"jcbb"`` (the default), ``"nn"`` (association.py, gated on this P) or
  ``"oracle"`` (true ids passed to ``run_ekf(..., ids=...)`` by the caller; the paper's insert
  at first sight). With NN and JCBB a new detection enters the state at once as a
  *provisional* landmark (Eqs. 8-10, so it stays correlated with the pose it was seen from) but
  updates nothing until it is confirmed: associated (with this filter's P, like every
  landmark) ``gating.confirm_hits`` times within ``gating.confirm_window`` epochs of its first
  sighting (the M-of-N rule of tentative.py). The confirming observation is the first update
  it takes part in; a provisional landmark that is not confirmed in time is marginalised out
  (its rows and columns dropped, exact for a Gaussian). Inserting only at confirmation instead
  would anchor the map to the pose of the confirming epoch, whose heading error (two epochs of
  IMU drift, sigma_psi sqrt(2)) no later observation can remove: on the paper's traverse that
  costs metres of final error (Bailey & Durrant-Whyte 2006, part II, on provisional features).
  ``Estimate.associations`` maps every sighting of a confirmed landmark to it; sightings of
  landmarks never confirmed are -1 and those landmarks are not in the output map.

- ``fej``: first-estimates Jacobians (Huang, Mourikis & Roumeliotis 2010, "Observability-based
  rules for designing consistent EKF SLAM estimators", IJRR 29(5)): H at the predicted pose
  and each landmark's first estimate, and the propagation Jacobian Phi(k+1, k) from the prior
  estimates p_{k+1|k} - p_{k|k-1} (the update's position correction joins the next
  displacement), so the filter's unobservable directions (global x, y, heading) stay
  unobservable. The standard EKF gains spurious heading information with every re-observation
  of the same landmarks; with sparse landmarks updated every epoch (``update="all"`` on
  extracted observations) that made its NEES reach the hundreds. Increment yaw mode only.

- ``landmark_walk_m``: before each update, every re-observed landmark's covariance grows by
  sigma_w^2 I: its apparent centre has walked since it was last seen. An extracted rock's
  centre is fitted to the side the LIDAR sees, so part of its error repeats from scan to scan
  and changes only with the viewpoint; white observation noise lets the filter average that
  part away, and updating with every landmark of an epoch then made it overconfident. The
  walk bounds how well a landmark can be known (scalar steady state
  P = (-Q + sqrt(Q^2 + 4 Q R)) / 2 after the update, Q = sigma_w^2, for a rock seen again and
  again from a known pose), a stabilising process noise (Bar-Shalom, Li & Kirubarajan 2001,
  Sec. 6.2 and 8.2). Set from the scenario (``estimation.landmark_walk_m``) on extracted
  observations; zero on the ideal sensor.

Bad input: observations with a non-finite range, bearing or covariance are dropped (counted),
an epoch without observations only predicts, and a singular innovation covariance raises
``EstimationError`` naming the epoch.

Only the vehicle blocks move in the prediction: P_rr = F_q P_rr F_q^T + F_v V F_v^T and
P_rm = F_q P_rm, O(n) per sample; an update touches P in O(n^2).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.geometry import wrap_angle
from roverslam.datasets.records import OdometryStep, RangeBearing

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
    Ids,
    check_ids,
    epoch_error,
    finite_observations,
)
from .increment import compose, compose_jacobians
from .lo_pose import (
    LoPose,
    innovation_to_error,
    offset_jump_jacobian,
    pose_in_frame,
    pose_in_frame_jacobians,
)
from .motion import (
    OdometryNoise,
    insert,
    insertion_jacobians,
    lateral_covariance,
    motion,
    motion_covariance,
    motion_jacobians,
    motion_slip,
    motion_slip_jacobians,
    observation_jacobians,
    observe,
    odometry_inputs,
)


@dataclass(frozen=True, slots=True)
class EkfOptions:
    update: Literal["random", "all"] = "random"
    joseph: bool = False
    order: Literal["update-first", "insert-first"] = "insert-first"
    association: Literal["oracle", "nn", "jcbb"] = "jcbb"
    gating: Gating = Gating()  # gates, JCBB budget, confirm_hits / confirm_window
    fej: bool = False  # first-estimates Jacobians (Huang, Mourikis & Roumeliotis 2010)
    slip_state: bool = False  # the slip ratio in the state (ekf-slip)
    slip_prior_sigma: float = 0.05  # its initial sigma around the noise model's slip_mean
    lo_frame: bool = False  # the LIDAR odometry's map frame in the state (ekf-lo, lo_pose.py)
    landmark_walk_m: float = 0.0  # [m] random walk of a landmark per re-observation (see notes)


class EkfSlam:
    """EKF-SLAM with a growing state; storage doubles as landmarks are added."""

    def __init__(
        self,
        q0: Array,
        P0: Array,
        noise: OdometryNoise,
        options: EkfOptions = EkfOptions(),
        rng: np.random.Generator | None = None,
    ) -> None:
        self.noise, self.opt = noise, options
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.nm = 4 if options.slip_state else 3  # moving state: (x, y, psi[, s])
        # vehicle block: the moving state, then the LIDAR map frame o (``lo_pose``): it starts
        # as the first pose, error and all (the map's origin is the first base pose)
        self.io = self.nm if options.lo_frame else -1
        self.nr = self.nm + 3 * options.lo_frame
        cap = self.nr + 2 * 64
        self._x, self._P = np.zeros(cap), np.zeros((cap, cap))
        self._x[:3], self._P[:3, :3] = q0, P0
        if options.lo_frame:
            o = slice(self.io, self.io + 3)
            self._x[o] = q0
            self._P[o, o] = self._P[:3, o] = self._P[o, :3] = P0
        self.lo_nis: list[float] = []  # NIS of the LIDAR pose updates
        self.lo_dof = 0  # their degrees of freedom (the measured components)
        self.lo_counts = {"updates": 0, "frame_jumps": 0, "gated": 0}
        if options.slip_state:  # the slip starts at the expected slip, with its own sigma
            self._x[3], self._P[3, 3] = noise.slip_mean, options.slip_prior_sigma**2
        self.n = self.nr
        self.prev_yaw = float(q0[2])  # replaced by the IMU's reference sample when there is one
        self.id_to_index: dict[int, int] = {}  # oracle association only
        self.nis: list[float] = []
        self.nis_epoch: list[int] = []  # the epoch of each NIS
        self.associations: list[NDArray[np.int64]] = []  # per epoch: the landmarks' uids
        # per landmark in the state, in state order: a stable uid, confirmed or provisional,
        # the epoch of its first sighting and how often it was associated
        self.uid: list[int] = []
        self.confirmed: list[bool] = []
        self.first: list[int] = []
        self.hits: list[int] = []
        self.l_fe: list[Array] = []  # each landmark's first estimate (FEJ linearisation point)
        self._dp = np.zeros(2)  # position correction of the updates since the last sample
        self._next_uid = 0
        self.tentative_counts = {"tentative_started": 0, "confirmed": 0, "expired": 0}
        self.counts = {
            "paired": 0,
            "rejected": 0,
            "dropped_nonfinite": 0,
            "jcbb_fallbacks": 0,
            "jcbb_max_nodes": 0,
        }

    @property
    def x(self) -> Array:
        return self._x[: self.n]

    @property
    def P(self) -> Array:
        return self._P[: self.n, : self.n]

    @property
    def M(self) -> int:
        return (self.n - self.nr) // 2

    def predict(self, steps: Sequence[OdometryStep]) -> None:
        """Eqs. (6)-(7) for each odometry sample; only the vehicle rows and columns change."""
        n, mode, nr = self.n, self.noise.yaw_mode, self.nm
        P = self._P
        # with a slip state the state carries the slip; else the noise model's expected slip
        s_bar = 0.0 if self.opt.slip_state else self.noise.slip_mean
        us, self.prev_yaw = odometry_inputs(steps, self.prev_yaw, mode, s_bar)
        for u in us:
            q = self._x[:nr]
            if self.opt.slip_state:
                F_q, F_v = motion_slip_jacobians(q, u)
                V = np.diag([*np.diag(self.noise.V), self.noise.slip_walk**2 * abs(u[0])])
                Q = F_v @ V @ F_v.T
                Q[:3, :3] += lateral_covariance(q[:3], u, self.noise, "increment")
                x_new = motion_slip(q, u)
            else:
                F_q, F_v = motion_jacobians(q, u, mode)
                Q = motion_covariance(q, u, self.noise, mode, F_v)
                x_new = motion(q, u, mode)
            if self.opt.fej and mode == "increment":
                # FEJ: Phi from the propagated (prior) estimates, p_{k+1|k} - p_{k|k-1}, so the
                # update's correction joins the displacement and the products of Phi telescope
                F_q[0, 2] -= self._dp[1]
                F_q[1, 2] += self._dp[0]
                self._dp[:] = 0.0
            self._x[:nr] = x_new
            P[:nr, :nr] = F_q @ P[:nr, :nr] @ F_q.T + Q
            if n > nr:
                P[:nr, nr:n] = F_q @ P[:nr, nr:n]
                P[nr:n, :nr] = P[:nr, nr:n].T

    def predict_increment(self, u: Array, C: Array, steps: Sequence[OdometryStep] = ()) -> None:
        """The vehicle moved by a measured increment u = (dx, dy, dpsi) in its own frame with
        covariance C (3, 3), LIDAR odometry (increment.py), in place of Eqs. (6)-(7);
        ``steps`` (the epoch's odometry samples) only move the IMU's yaw reference on."""
        if self.nm != 3:
            raise ValueError("an increment motion input needs the (x, y, psi) vehicle state")
        _, self.prev_yaw = odometry_inputs(steps, self.prev_yaw, self.noise.yaw_mode)
        n, P = self.n, self._P
        F_q, F_u = compose_jacobians(self._x[:3], u)
        if self.opt.fej:  # as in ``predict``: Phi from the prior estimates
            F_q[0, 2] -= self._dp[1]
            F_q[1, 2] += self._dp[0]
            self._dp[:] = 0.0
        self._x[:3] = compose(self._x[:3], u)
        P[:3, :3] = F_q @ P[:3, :3] @ F_q.T + F_u @ C @ F_u.T
        if n > 3:
            P[:3, 3:n] = F_q @ P[:3, 3:n]
            P[3:n, :3] = P[:3, 3:n].T

    def lidar_pose(self, inp: LoPose) -> None:
        """The LIDAR odometry's epoch (``lo_pose``): its map frame o walks by J_e C_e J_e^T,
        then, where there is a pose y in that frame, the update on y = o^-1 (+) q."""
        if not self.opt.lo_frame:
            raise ValueError("a LIDAR pose input needs EkfOptions(lo_frame=True)")
        n, x, P, io = self.n, self._x, self._P, self.io
        o = slice(io, io + 3)
        J = offset_jump_jacobian(x[:3], x[o])  # a frame jump by a base-frame error C_e
        if np.any(inp.C_e):
            P[o, o] += J @ inp.C_e @ J.T
            self.lo_counts["frame_jumps"] += int(inp.y is None)
        if inp.y is None or inp.R is None:
            return
        H_q, H_o = pose_in_frame_jacobians(x[:3], x[o])
        H = np.zeros((3, n))
        H[:, :3], H[:, o] = H_q, H_o
        nu = np.asarray(inp.y, dtype=np.float64) - pose_in_frame(x[:3], x[o])
        nu[2] = wrap_angle(nu[2])
        rows = list(inp.rows)  # the measured components
        H, nu = H[rows], nu[rows]
        PHt = P[:n, :n] @ H.T
        S = H @ PHt + np.asarray(inp.R)[np.ix_(rows, rows)]
        d2 = float(nu @ np.linalg.solve(S, nu))
        if d2 > inp.gate_d2:  # the registration jumped: the frame takes the innovation
            M = np.zeros((3, 3))  # its covariance, the disagreement's outer product plus S
            M[np.ix_(rows, rows)] = np.outer(nu, nu) + S
            T = innovation_to_error(inp.y)
            P[o, o] += J @ T @ M @ T.T @ J.T
            self.lo_counts["gated"] += 1
            self.lo_counts["frame_jumps"] += 1
            return
        K = np.linalg.solve(S, PHt.T).T
        self.lo_nis.append(d2)
        self.lo_dof = len(rows)
        self.lo_counts["updates"] += 1
        p_prior = x[:2].copy()
        x[:n] += K @ nu
        self._dp += x[:2] - p_prior
        x[2] = wrap_angle(x[2])
        x[io + 2] = wrap_angle(x[io + 2])
        P[:n, :n] -= K @ S @ K.T
        P[:n, :n] = 0.5 * (P[:n, :n] + P[:n, :n].T)

    def _pose_and_map(self) -> tuple[Array, Array]:
        """The state and covariance without the slip entry (what observations see)."""
        if self.nr == 3:
            return self.x, self.P
        keep = np.r_[0, 1, 2, np.arange(self.nr, self.n)]  # without the slip and the frame
        return self.x[keep], self.P[np.ix_(keep, keep)]

    def associate(self, Z: Array, R: Array) -> Array:
        """NN or JCBB on this filter's P: map index, ``NEW`` or ``REJECT`` per row of Z."""
        x, P = self._pose_and_map()
        if self.opt.association == "jcbb":
            a, nodes, fell_back = associate_jcbb(x, P, self.M, Z, R, self.opt.gating)
            self.counts["jcbb_fallbacks"] += int(fell_back)
            self.counts["jcbb_max_nodes"] = max(self.counts["jcbb_max_nodes"], nodes)
            return a
        if self.M == 0:
            return np.full(len(Z), NEW, dtype=np.int64)
        z_hat, _, _, S0 = predicted_landmarks(x, P, self.M)
        D2, _ = mahalanobis_table(Z, R, z_hat, S0)
        return associate_nn(D2, self.opt.gating)

    def update(self, pairs: Sequence[tuple[RangeBearing, int]]) -> None:
        """Eqs. (11)-(13) for the (observation, landmark index) pairs in one batch."""
        if not pairs:
            return
        n, x, P, nr = self.n, self._x, self._P, self.nr
        lms = sorted({j for _, j in pairs})
        c = nr + 2 * np.asarray(lms, dtype=np.int64)
        if self.opt.landmark_walk_m > 0.0:  # each re-observed rock's apparent centre walked
            P[c, c] += self.opt.landmark_walk_m**2
            P[c + 1, c + 1] += self.opt.landmark_walk_m**2
        cols = np.concatenate([np.arange(nr), np.column_stack([c, c + 1]).ravel()])
        where = {j: nr + 2 * k for k, j in enumerate(lms)}
        k2 = 2 * len(pairs)
        H = np.zeros((k2, len(cols)))
        nu = np.zeros(k2)
        W = np.zeros((k2, k2))
        q = x[:3]
        for r, (o, j) in enumerate(pairs):
            l = x[nr + 2 * j : nr + 2 + 2 * j]
            # FEJ: H at the predicted pose and the landmark's first estimate
            H_q, H_l = observation_jacobians(q, self.l_fe[j] if self.opt.fej else l)
            H[2 * r : 2 * r + 2, :3] = H_q
            H[2 * r : 2 * r + 2, where[j] : where[j] + 2] = H_l
            z_hat = observe(q, l)
            nu[2 * r] = o.range - z_hat[0]
            nu[2 * r + 1] = (o.bearing - z_hat[1] + np.pi) % (2 * np.pi) - np.pi
            W[2 * r : 2 * r + 2, 2 * r : 2 * r + 2] = o.covariance
        PHt = P[:n, cols] @ H.T  # (n, 2k)
        S = H @ PHt[cols] + W  # Eq. (13): S = H P H^T + H_w W H_w^T, H_w = I
        np.linalg.cholesky(S)  # LinAlgError unless S is positive definite
        for r in range(len(pairs)):  # NIS of each observation (its own 2 x 2 block of S)
            b = slice(2 * r, 2 * r + 2)
            self.nis.append(float(nu[b] @ np.linalg.solve(S[b, b], nu[b])))
            self.nis_epoch.append(len(self.associations) - 1)
        K = np.linalg.solve(S, PHt.T).T  # Eq. (13): K = P H^T S^-1
        p_prior = x[:2].copy()
        x[:n] += K @ nu  # Eq. (11)
        self._dp += x[:2] - p_prior
        x[2] = (x[2] + np.pi) % (2 * np.pi) - np.pi
        if self.opt.slip_state:  # the slip ratio is bounded: [0, 1) in driving (Eq. 5)
            x[3] = min(max(x[3], 0.0), 0.95)
        KS = K @ S
        if self.opt.joseph:
            KHP = K @ PHt.T
            P[:n, :n] += -KHP - KHP.T + KS @ K.T
        else:
            P[:n, :n] -= KS @ K.T  # Eq. (12) for the optimal gain
        # round-off asymmetry grows without bound over hundreds of updates of this badly
        # conditioned P (5 m common mode against mm relative): keep it symmetric
        P[:n, :n] = 0.5 * (P[:n, :n] + P[:n, :n].T)

    def augment(self, obs: Sequence[RangeBearing]) -> None:
        """Eqs. (8)-(10): append each landmark with Y = [[I, 0], [G_x, G_z]]."""
        for o in obs:
            self._grow()
            n, x, P = self.n, self._x, self._P
            z = np.array([o.range, o.bearing])
            q = x[:3]
            G_q, G_z = insertion_jacobians(q, z)
            x[n : n + 2] = insert(q, z)
            P[n : n + 2, :n] = G_q @ P[:3, :n]  # G_x P (G_x has zeros beyond the vehicle)
            P[:n, n : n + 2] = P[n : n + 2, :n].T
            P[n : n + 2, n : n + 2] = G_q @ P[:3, :3] @ G_q.T + G_z @ o.covariance @ G_z.T
            self.n += 2

    def _grow(self) -> None:
        if self.n + 2 <= self._x.shape[0]:
            return
        cap = 2 * self._x.shape[0]
        x, P = np.zeros(cap), np.zeros((cap, cap))
        x[: self.n], P[: self.n, : self.n] = self.x, self.P
        self._x, self._P = x, P

    def step(
        self,
        epoch: Epoch,
        ids: Sequence[int | None] | None = None,
        increment: tuple[Array, Array] | None = None,
        lo_pose: LoPose | None = None,
    ) -> None:
        """predict / associate / update / augment for one LIDAR epoch (``ids``: the true
        landmark ids of its observations, oracle association only; ``increment``: a measured
        motion (u, C) replacing the odometry's, see ``predict_increment``; ``lo_pose``: the
        LIDAR odometry's pose in its map frame, see ``lidar_pose``, after the landmarks: the
        filter then knows its heading well enough to gate the registration's jumps)."""
        k = len(self.associations)
        if increment is None:
            self.predict(epoch.odometry)
        else:
            self.predict_increment(*increment, epoch.odometry)
        self._landmarks(k, epoch, ids)
        if lo_pose is not None:
            self.lidar_pose(lo_pose)

    def _landmarks(self, k: int, epoch: Epoch, ids: Sequence[int | None] | None) -> None:
        """associate / update / augment with the epoch's observations."""
        self._expire(k)
        obs = epoch.observations
        out = np.full(len(obs), -1, dtype=np.int64)  # uids, turned into indices at the end
        self.associations.append(out)
        keep = finite_observations(obs)
        self.counts["dropped_nonfinite"] += len(obs) - len(keep)
        if len(keep) == 0:
            return
        if self.opt.association == "oracle":
            if ids is None:
                raise ValueError("association='oracle' needs ids")
            a = associate_oracle([ids[i] for i in keep], self.id_to_index)
            first: dict[int, int] = {}
            for r, i in enumerate(keep):  # one observation per landmark and epoch, as JCBB's
                # one-to-one pairing: a rock the extractor split in two is not counted twice
                if a[r] != REJECT and first.setdefault(int(ids[i]), r) != r:  # type: ignore[arg-type]
                    a[r] = REJECT
            n_new = 0
            for r, i in enumerate(keep):  # ``augment`` appends them in this order
                if a[r] == NEW:
                    self.id_to_index[int(ids[i])] = self.M + n_new  # type: ignore[arg-type]
                    n_new += 1
        else:
            Z = np.array([[obs[i].range, obs[i].bearing] for i in keep])
            R = np.array([obs[i].covariance for i in keep])
            a = self.associate(Z, R)
        seen, new = [], []
        for r, i in enumerate(keep):
            j = int(a[r])
            if j == NEW:
                new.append(int(i))
            elif j >= 0:
                out[i] = self.uid[j]
                self.hits[j] += 1
                if not self.confirmed[j] and self.hits[j] >= self.opt.gating.confirm_hits:
                    self.confirmed[j] = True
                    self.tentative_counts["confirmed"] += 1
                if self.confirmed[j]:  # provisional landmarks update nothing
                    seen.append((obs[i], j))
        self.counts["paired"] += int(np.sum(a >= 0))
        self.counts["rejected"] += int(np.sum(a == REJECT))
        if self.opt.update == "random" and seen:
            seen = [seen[int(self.rng.integers(len(seen)))]]
        if self.opt.order == "insert-first":
            self._add(k, new, obs, out)
            self.update(seen)
        else:
            self.update(seen)
            self._add(k, new, obs, out)

    def _add(self, k: int, new: list[int], obs: Sequence[RangeBearing], out: Array) -> None:
        """Eqs. (8)-(10) for each new detection: confirmed at once with the oracle or with
        ``confirm_hits`` 1, else provisional."""
        at_once = self.opt.association == "oracle" or self.opt.gating.confirm_hits <= 1
        for i in new:
            self.augment([obs[i]])
            self.uid.append(self._next_uid)
            self.confirmed.append(at_once)
            self.first.append(k)
            self.hits.append(1)
            self.l_fe.append(self.x[-2:].copy())
            out[i] = self._next_uid
            self._next_uid += 1
            self.tentative_counts["tentative_started"] += int(not at_once)
            self.tentative_counts["confirmed"] += int(at_once)

    def _expire(self, k: int) -> None:
        """Marginalise out the provisional landmarks not confirmed within the window."""
        window = self.opt.gating.confirm_window
        gone = [j for j in range(self.M) if not self.confirmed[j] and k - self.first[j] >= window]
        if not gone:
            return
        self.tentative_counts["expired"] += len(gone)
        rows = np.ravel([[self.nr + 2 * j, self.nr + 1 + 2 * j] for j in gone])
        live = np.setdiff1d(np.arange(self.n), rows)
        x, P = self.x[live].copy(), self.P[np.ix_(live, live)].copy()
        self.n = len(live)
        self._x[: self.n], self._P[: self.n, : self.n] = x, P
        drop = set(gone)
        for lst in (self.uid, self.confirmed, self.first, self.hits, self.l_fe):
            lst[:] = [v for j, v in enumerate(lst) if j not in drop]

    def landmark_indices(self) -> tuple[NDArray[np.int64], list[NDArray[np.int64]]]:
        """The confirmed landmarks' state slots, and the associations as indices into them
        (-1 for sightings of landmarks never confirmed)."""
        slots = np.array([j for j in range(self.M) if self.confirmed[j]], dtype=np.int64)
        index = {self.uid[j]: n for n, j in enumerate(slots)}
        assoc = [
            np.array([index.get(int(u), -1) for u in a], dtype=np.int64) for a in self.associations
        ]
        return slots, assoc


def run_ekf(
    epochs: Sequence[Epoch],
    q0: Array,
    P0: Array,
    noise: OdometryNoise,
    options: EkfOptions = EkfOptions(),
    seed: int = 0,
    name: str = "ekf",
    ids: Ids | None = None,
    increments: Sequence[tuple[Array, Array] | None] | None = None,
    lo_poses: Sequence[LoPose] | None = None,
) -> Estimate:
    """The EKF over every epoch; the random landmark choice is seeded by ``seed``.

    ``ids`` (per epoch, per observation: the true landmark id, None for clutter) is required
    for, and only read by, ``options.association == "oracle"``. ``increments`` (per epoch: a
    measured motion (u, C), or None for the odometry's) replace the odometry prediction;
    ``lo_poses`` (per epoch, ``lo_pose.LoPose``) are LIDAR-odometry pose measurements in their
    map frame, which ``options.lo_frame`` puts in the state.
    """
    check_ids(ids, epochs, options.association)
    oracle = options.association == "oracle"
    t0 = time.perf_counter()
    ekf = EkfSlam(q0, P0, noise, options, np.random.default_rng(seed))
    poses = np.zeros((len(epochs), 3))
    covs = np.zeros((len(epochs), 3, 3))
    slip = np.zeros((len(epochs), 2)) if options.slip_state else None
    for k, ep in enumerate(epochs):
        try:
            inc = increments[k] if increments is not None else None
            lop = lo_poses[k] if lo_poses is not None else None
            ekf.step(ep, ids[k] if oracle and ids is not None else None, inc, lop)
        except np.linalg.LinAlgError as e:
            raise epoch_error("singular innovation covariance", k, ep.t) from e
        poses[k], covs[k] = ekf.x[:3], ekf.P[:3, :3]
        if slip is not None:
            slip[k] = ekf.x[3], np.sqrt(ekf.P[3, 3])
    runtime = time.perf_counter() - t0
    slots, associations = ekf.landmark_indices()
    M = len(slots)
    P, nr = ekf.P, ekf.nr
    xy = ekf.x[nr:].reshape(-1, 2)[slots]
    L = P[nr:, nr:].reshape(ekf.M, 2, ekf.M, 2) if ekf.M else np.zeros((0, 2, 0, 2))
    lcov = L[slots, :, slots, :] if M else np.zeros((0, 2, 2))
    g = options.gating
    return Estimate(
        name=name,
        times=np.array([e.t for e in epochs]),
        poses=poses,
        covariances=covs,
        online=poses,
        online_covariances=covs,
        landmark_xy=xy.copy(),
        landmark_cov=lcov.copy(),
        associations=associations,
        nis=np.array(ekf.nis),
        nis_dof=np.full(len(ekf.nis), 2, dtype=np.int64),
        nis_epoch=np.array(ekf.nis_epoch, dtype=np.int64),
        slip=slip,
        runtime_s=runtime,
        n_steps=len(epochs),
        notes={
            "options": {
                "update": options.update,
                "joseph": options.joseph,
                "order": options.order,
                "fej": options.fej,
                "slip_state": options.slip_state,
                "lo_frame": options.lo_frame,
                "landmark_walk_m": options.landmark_walk_m,
            },
            **association_notes(options.association, g, ekf.counts, ekf.tentative_counts),
            **_lo_notes(ekf),
            "landmarks": M,
        },
    )


def _lo_notes(ekf: EkfSlam) -> dict[str, object]:
    """What the LIDAR pose input did (``lidar_pose``): updates, frame jumps, their mean NIS."""
    if not ekf.opt.lo_frame:
        return {}
    nis = float(np.mean(ekf.lo_nis)) if ekf.lo_nis else None
    return {"lidar_pose": {**ekf.lo_counts, "nis_mean": nis, "nis_dof": ekf.lo_dof}}
