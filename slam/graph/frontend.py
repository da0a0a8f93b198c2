"""The landmark graphs' front end: association of each epoch's observations and the
landmarks' bookkeeping (``run_graph`` in landmark.py, the pass in chain.py).

Association (``association=``):

- ``"oracle"``: true landmark ids passed in by the caller (``ids=``, from the truth stream);
  a landmark is inserted at first sight, a None id (clutter) is rejected;
- ``"nn"`` / ``"jcbb"`` (slam/association.py; Neira & Tardos 2001 for JCBB), gated on iSAM2's
  own covariance: the joint marginal of the new pose and the candidate landmarks,
  ``isam.jointMarginalCovariance([X(k), L(j), ...])`` (Kaess et al. 2012, Sec. 5: marginals
  recovered from the Bayes tree) after a first ``update`` with the new pose only, or, with
  ``gate_reorder`` (chain.py, "Cost"), that of the previous pose propagated through the
  odometry without one (``_propagated``), rotated into the world frame. Candidates are the landmarks
  whose estimate lies within the epoch's largest range plus ``candidate_margin_m`` of the
  predicted pose. (Candidates within the margin of an observed point instead halved the
  marginals' time on Victoria Park but changed its association: at a loop closure the
  marginal spreads metres, heading sigma times range, and a landmark 10 m from every point
  can still pass the gate, or be the rival the ambiguity rule needs.) The cost is one joint
  marginal per epoch (and the extra update without ``gate_reorder``); ``notes["association_s"]``
  reports the wall time
  spent in the marginals, the front end's dominant cost.
- New detections start tentative landmarks (slam/tentative.py, shared with the EKF). On
  confirmation the landmark enters the graph with a bearing-range factor for every one of its
  hits, the earlier ones included (their poses are in the graph), initialised from the
  confirming detection and the current pose (Eq. 8).
- ``"lm"`` with NN/JCBB: association needs a running estimate and its covariance, which batch
  LM does not have epoch by epoch, so the iSAM2 front end above associates incrementally and LM
  then solves the whole graph it built, from dead reckoning (as in the oracle case): the same
  factors as iSAM2's, a batch solution.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

from ..association import (
    NEW,
    REJECT,
    Gating,
    associate_jcbb,
    associate_nn,
    associate_oracle,
    mahalanobis_table,
    predicted_landmarks,
)
from ..estimate import Array, Epoch, finite_observations
from ..tentative import TentativeMap
from .common import _J

Association = Literal["oracle", "nn", "jcbb"]
DEFAULT_GATING = Gating()  # frozen: safe as a default


@dataclass
class _Frontend:
    """Association and landmark bookkeeping for the graphs (module doc)."""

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
    reach_xy: Array | None = None  # the last gate's landmark estimates (M, 2), None: no gate
    keep: Array | None = None  # the last epoch's finite observations (``_start``)
    # (keys, P): iSAM2's joint marginal of the last pose and the rocks in reach after the last
    # update (chain.py ``_online_marginal``), for the next gate; None when there is none
    joint: tuple[list, Array] | None = None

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
        keep = self.keep = finite_observations(ep.observations)
        self.counts["dropped_nonfinite"] += len(ep.observations) - len(keep)
        return out, keep

    def in_reach(self, isam: gtsam.ISAM2, q: Array, radius: float) -> tuple[Array, list[int]]:
        """The landmarks' current estimates (M, 2) and the indices of those within ``radius``
        of the pose ``q``."""
        if not self.landmarks:
            return np.zeros((0, 2)), []
        # one call for every landmark: Values keep their keys sorted, so the rows come back
        # in key order and are put back in the landmarks' order
        keys = np.array(self.keys, dtype=np.uint64)
        est = isam.calculateEstimate(gtsam.KeyVector(self.keys))
        xy = np.empty((len(keys), 2))
        xy[np.argsort(keys)] = gtsam.utilities.extractPoint2(est)
        return xy, [int(j) for j in np.flatnonzero(np.hypot(*(xy - q[:2]).T) <= radius)]

    def _joint(self, isam: gtsam.ISAM2, keys: list) -> Array:
        """iSAM2's joint marginal of ``keys`` (the pose, then the candidates): from the one
        taken after the last update (``joint``, chain.py ``_online_marginal``) where it holds
        them all, else queried."""
        P = _sub_joint(self.joint, keys)
        if P is None:
            P = isam.jointMarginalCovariance(gtsam.KeyVector(keys)).fullMatrix()
        return P

    def gated(
        self,
        k: int,
        ep: Epoch,
        isam: gtsam.ISAM2,
        q_k: Array,
        step: tuple[int, gtsam.Pose2, Array] | None = None,
    ) -> list[tuple[int, int, int]]:
        """NN or JCBB on iSAM2's joint marginal of X(k) and the candidate landmarks, then the
        tentatives; returns the factors to add as in ``oracle``. With ``step`` (the key of the
        previous pose, the relative pose to X(k) and its covariance, X(k-1)'s body frame), X(k)
        is not in iSAM2 yet: its marginal is the previous pose's propagated through the step
        (``_propagated``). The candidates' estimates are kept in ``reach_xy``."""
        out, keep = self._start(ep)
        self.reach_xy = None
        if len(keep) == 0:
            return []
        obs = ep.observations
        Z = np.array([[obs[i].range, obs[i].bearing] for i in keep])
        R = np.array([obs[i].covariance for i in keep])
        xy, cand = self.in_reach(isam, q_k, Z[:, 0].max() + self.margin_m)
        self.reach_xy = xy
        a = np.full(len(keep), NEW, dtype=np.int64)
        if cand:
            tm = time.perf_counter()
            pose = X(k) if step is None else step[0]
            P = self._joint(isam, [pose, *(self.keys[j] for j in cand)])
            if step is not None:  # iSAM2's marginal is at X(k-1)'s linearisation point
                lin = isam.getLinearizationPoint().atPose2(pose)
                P = _propagated(P, lin, gtsam.Pose2(*q_k), *step[1:])
            self.marginal_s += time.perf_counter() - tm
            T = np.eye(len(P))
            T[:3, :3] = _J(q_k[2])
            P = T @ P @ T.T  # Pose2's body-frame tangent into the world frame
            P = 0.5 * (P + P.T)
            x = np.concatenate([q_k, xy[cand].ravel()])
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


def _sub_joint(joint: tuple[list, Array] | None, keys: list) -> Array | None:
    """The rows and columns of ``keys`` (a pose first, then Point2s) in ``joint``'s
    (keys, P) of the same layout, or None where ``joint`` lacks one of them."""
    if joint is None or joint[0][0] != keys[0]:
        return None
    at = {key: i for i, key in enumerate(joint[0][1:])}
    if not all(key in at for key in keys[1:]):
        return None
    idx = [0, 1, 2]
    for key in keys[1:]:
        idx += [3 + 2 * at[key], 4 + 2 * at[key]]
    return joint[1][np.ix_(idx, idx)]


def _propagated(P: Array, lin: gtsam.Pose2, x_k: gtsam.Pose2, rel: gtsam.Pose2, C: Array) -> Array:
    """The joint covariance of [x_k, landmarks] from that of [x_{k-1}, landmarks] ``P``
    (GTSAM's body-frame tangents at the linearisation points: ``lin`` for x_{k-1}, ``x_k``
    for the new pose) through the between factor ``rel`` of covariance ``C``, linearised
    there as iSAM2 linearises it: x_k's tangent is -H2^-1 (H1 xi_{k-1} + e0 - n), with
    H2^-1 H1 = -Ad(h^-1), h = lin^-1 x_k, and H2^-1 = the Expmap derivative at e0 = Log(rel^-1
    h). This is the marginal iSAM2 gives after adding X(k) with that factor alone."""
    h = lin.between(x_k)
    A = h.inverse().AdjointMap()
    Jn = gtsam.Pose2.ExpmapDerivative(gtsam.Pose2.Logmap(rel.between(h)))
    out = P.copy()
    out[:3, :3] = A @ P[:3, :3] @ A.T + Jn @ C @ Jn.T
    out[:3, 3:] = A @ P[:3, 3:]
    out[3:, :3] = out[:3, 3:].T
    return out
