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
- ``association``: ``"oracle"`` (landmark ids), ``"nn"`` or ``"jcbb"`` (association.py).

Only the vehicle blocks move in the prediction: P_rr = F_q P_rr F_q^T + F_v V F_v^T and
P_rm = F_q P_rm, O(n) per sample; an update touches P in O(n^2).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from roverslam.datasets.records import OdometryStep, RangeBearing

from .association import (
    NEW,
    Gating,
    associate_jcbb,
    associate_nn,
    associate_oracle,
    mahalanobis_table,
    predicted_landmarks,
)
from .estimate import Array, Epoch, Estimate
from .motion import (
    OdometryNoise,
    insert,
    insertion_jacobians,
    motion,
    motion_jacobians,
    observation_jacobians,
    observe,
    odometry_input,
)


@dataclass(frozen=True, slots=True)
class EkfOptions:
    update: Literal["random", "all"] = "random"
    joseph: bool = False
    order: Literal["update-first", "insert-first"] = "insert-first"
    association: Literal["oracle", "nn", "jcbb"] = "oracle"
    gating: Gating = Gating()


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
        cap = 3 + 2 * 64
        self._x, self._P = np.zeros(cap), np.zeros((cap, cap))
        self._x[:3], self._P[:3, :3] = q0, P0
        self.n = 3
        self.prev_yaw = float(q0[2])
        self.source: list[int] = []  # landmark_id of the inserting observation (-1 unknown)
        self.id_to_index: dict[int, int] = {}  # oracle association only
        self.nis: list[float] = []
        self.counts = {"paired": 0, "new": 0, "rejected": 0}

    @property
    def x(self) -> Array:
        return self._x[: self.n]

    @property
    def P(self) -> Array:
        return self._P[: self.n, : self.n]

    @property
    def M(self) -> int:
        return (self.n - 3) // 2

    def predict(self, steps: Sequence[OdometryStep]) -> None:
        """Eqs. (6)-(7) for each odometry sample; only the vehicle rows and columns change."""
        n, V, mode = self.n, self.noise.V, self.noise.yaw_mode
        P = self._P
        for s in steps:
            u = odometry_input(s.distance, s.yaw, self.prev_yaw, mode)
            self.prev_yaw = s.yaw
            q = self._x[:3]
            F_q, F_v = motion_jacobians(q, u, mode)
            self._x[:3] = motion(q, u, mode)
            P[:3, :3] = F_q @ P[:3, :3] @ F_q.T + F_v @ V @ F_v.T
            if n > 3:
                P[:3, 3:n] = F_q @ P[:3, 3:n]
                P[3:n, :3] = P[:3, 3:n].T

    def associate(self, obs: Sequence[RangeBearing]) -> Array:
        if self.opt.association == "oracle":
            return associate_oracle([o.landmark_id for o in obs], self.id_to_index)
        Z = np.array([[o.range, o.bearing] for o in obs])
        R = np.array([o.covariance for o in obs])
        if self.opt.association == "jcbb":
            return associate_jcbb(self.x, self.P, self.M, Z, R, self.opt.gating)
        if self.M == 0:
            return np.full(len(obs), NEW, dtype=np.int64)
        z_hat, _, _, S0 = predicted_landmarks(self.x, self.P, self.M)
        D2, _ = mahalanobis_table(Z, R, z_hat, S0)
        return associate_nn(D2, self.opt.gating)

    def update(self, pairs: Sequence[tuple[RangeBearing, int]]) -> None:
        """Eqs. (11)-(13) for the (observation, landmark index) pairs in one batch."""
        if not pairs:
            return
        n, x, P = self.n, self._x, self._P
        lms = sorted({j for _, j in pairs})
        cols = np.r_[0, 1, 2, np.ravel([[3 + 2 * j, 4 + 2 * j] for j in lms])].astype(int)
        where = {j: 3 + 2 * k for k, j in enumerate(lms)}
        k2 = 2 * len(pairs)
        H = np.zeros((k2, len(cols)))
        nu = np.zeros(k2)
        W = np.zeros((k2, k2))
        q = x[:3]
        for r, (o, j) in enumerate(pairs):
            l = x[3 + 2 * j : 5 + 2 * j]
            H_q, H_l = observation_jacobians(q, l)
            H[2 * r : 2 * r + 2, :3] = H_q
            H[2 * r : 2 * r + 2, where[j] : where[j] + 2] = H_l
            z_hat = observe(q, l)
            nu[2 * r] = o.range - z_hat[0]
            nu[2 * r + 1] = (o.bearing - z_hat[1] + np.pi) % (2 * np.pi) - np.pi
            W[2 * r : 2 * r + 2, 2 * r : 2 * r + 2] = o.covariance
        PHt = P[:n, cols] @ H.T  # (n, 2k)
        S = H @ PHt[cols] + W  # Eq. (13): S = H P H^T + H_w W H_w^T, H_w = I
        for r in range(len(pairs)):  # NIS of each observation (its own 2 x 2 block of S)
            b = slice(2 * r, 2 * r + 2)
            self.nis.append(float(nu[b] @ np.linalg.solve(S[b, b], nu[b])))
        K = np.linalg.solve(S, PHt.T).T  # Eq. (13): K = P H^T S^-1
        x[:n] += K @ nu  # Eq. (11)
        x[2] = (x[2] + np.pi) % (2 * np.pi) - np.pi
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
            lid = -1 if o.landmark_id is None else int(o.landmark_id)
            if o.landmark_id is not None and self.opt.association == "oracle":
                self.id_to_index[lid] = self.M
            self.source.append(lid)
            self.n += 2

    def _grow(self) -> None:
        if self.n + 2 <= self._x.shape[0]:
            return
        cap = 2 * self._x.shape[0]
        x, P = np.zeros(cap), np.zeros((cap, cap))
        x[: self.n], P[: self.n, : self.n] = self.x, self.P
        self._x, self._P = x, P

    def step(self, epoch: Epoch) -> None:
        """predict / associate / update / augment for one LIDAR epoch."""
        self.predict(epoch.odometry)
        obs = epoch.observations
        if not obs:
            return
        a = self.associate(obs)
        seen = [(o, int(j)) for o, j in zip(obs, a, strict=True) if j >= 0]
        new = [o for o, j in zip(obs, a, strict=True) if j == NEW]
        self.counts["paired"] += len(seen)
        self.counts["new"] += len(new)
        self.counts["rejected"] += len(obs) - len(seen) - len(new)
        if self.opt.update == "random" and seen:
            seen = [seen[int(self.rng.integers(len(seen)))]]
        if self.opt.order == "insert-first":
            self.augment(new)
            self.update(seen)
        else:
            self.update(seen)
            self.augment(new)


def run_ekf(
    epochs: Sequence[Epoch],
    q0: Array,
    P0: Array,
    noise: OdometryNoise,
    options: EkfOptions = EkfOptions(),
    seed: int = 0,
    name: str = "ekf",
) -> Estimate:
    """The EKF over every epoch; the random landmark choice is seeded by ``seed``."""
    t0 = time.perf_counter()
    ekf = EkfSlam(q0, P0, noise, options, np.random.default_rng(seed))
    poses = np.zeros((len(epochs), 3))
    covs = np.zeros((len(epochs), 3, 3))
    for k, ep in enumerate(epochs):
        ekf.step(ep)
        poses[k], covs[k] = ekf.x[:3], ekf.P[:3, :3]
    runtime = time.perf_counter() - t0
    M = ekf.M
    P = ekf.P
    ar = np.arange(M)
    lcov = P[3:, 3:].reshape(M, 2, M, 2)[ar, :, ar, :] if M else np.zeros((0, 2, 2))
    return Estimate(
        name=name,
        times=np.array([e.t for e in epochs]),
        poses=poses,
        covariances=covs,
        online=poses,
        online_covariances=covs,
        landmark_xy=ekf.x[3:].reshape(M, 2).copy(),
        landmark_cov=lcov.copy(),
        landmark_source=np.array(ekf.source, dtype=np.int64),
        nis=np.array(ekf.nis),
        nis_dof=np.full(len(ekf.nis), 2, dtype=np.int64),
        runtime_s=runtime,
        n_steps=len(epochs),
        notes={
            "options": {
                "update": options.update,
                "joseph": options.joseph,
                "order": options.order,
                "association": options.association,
            },
            "associations": dict(ekf.counts),
            "landmarks": M,
        },
    )
