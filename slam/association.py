"""Data association for range/bearing landmarks: oracle, Mahalanobis nearest neighbour, JCBB.

Every association returns, per observation, the index of the map landmark it is paired with,
``NEW`` (start a new landmark) or ``REJECT`` (ambiguous: neither paired nor inserted).

- Oracle: true landmark ids passed in by the caller (simulation only; never read from the
  observations, which carry none).
- Nearest neighbour with chi^2 gating (Bar-Shalom & Fortmann 1988; Bailey & Durrant-Whyte 2006,
  part II [25]): pair each observation with the landmark of least Mahalanobis distance
  D^2 = nu^T S^-1 nu inside the gate chi^2_2(gate_prob), one observation per landmark (greedy by
  D^2); an observation whose least D^2 exceeds chi^2_2(new_prob) starts a new landmark.
- JCBB, joint compatibility branch and bound (Neira & Tardos 2001, IEEE T-RA 17(6)): the largest
  set of pairings whose joint innovation passes chi^2_{2k}(gate_prob), ties broken by the least
  joint D^2; observations left unpaired are new if individually far (as NN) else rejected.
  The search visits at most ``Gating.max_nodes`` nodes per epoch; when the budget runs out the
  epoch falls back to nearest neighbour (counted by the estimators as ``jcbb_fallbacks``).
  The joint S's Cholesky factor grows by one block row per pairing, O(k^2) per node.

Ambiguity (``Gating.ambiguity_d2``, off by default): after NN or JCBB, a pairing whose
observation also lies inside the gate of a landmark that no other observation took, at a D^2
less than its own plus ``ambiguity_d2``, is dropped and the observation rejected (neither
paired nor new). A measurement inside the validation gates of two tracks is the case that
Bar-Shalom & Fortmann (1988) resolve probabilistically (JPDA); discarding it is the
conservative choice of a filter that takes hard decisions.

Each back end brings its own covariance: the EKF its P; the graphs a joint marginal of the
current pose and the candidate landmarks (graph.py). A ``NEW`` observation is not inserted at
once: it starts or extends a tentative landmark (tentative.py). A singular innovation
covariance raises ``numpy.linalg.LinAlgError``; the estimators turn it into
``EstimationError`` naming the epoch.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.stats import chi2

from .estimate import Array
from .motion import observe_many

NEW = -1
REJECT = -2


@lru_cache(maxsize=4096)
def chi2_gate(prob: float, dof: int) -> float:
    """chi^2_dof quantile at ``prob`` (cached: scipy's ppf is slow for a call per pairing)."""
    return float(chi2.ppf(prob, dof))


@dataclass(frozen=True, slots=True)
class Gating:
    """Gates and budgets of the association and of the tentative landmarks (tentative.py)."""

    gate_prob: float = 0.999  # chi^2 gate for a pairing (individual, joint, and tentative)
    new_prob: float = 0.99999  # least D^2 beyond chi^2_2(new_prob): a new (tentative) landmark
    max_nodes: int = 20000  # JCBB search budget per epoch; exhausted: nearest neighbour
    # a new landmark joins the map when seen confirm_hits times within confirm_window epochs
    # of its first sighting. The extractor sees a rock beyond 20 m in only part of the scans
    # (perception/evaluation.py's coverage on the paper traverse: about half the rocks at
    # 20-40 m, few beyond), so a second sighting may come several epochs later: 2 in 10 keeps
    # those rocks (over five seeds 3 in 5 lost more of the rock observations to unconfirmed
    # tentatives; ``python -m benchmarks.bench_pipeline`` runs the chain), while a clutter
    # point (uniform over the 80 m disc) lands in a given tentative's sub-metre gate with a
    # chance of the order of 1e-4 per epoch, so about 1e-3 over the window, and the extractor's
    # clutter is rare on the demo traverse (perception/evaluation.py's coverage counts it)
    confirm_hits: int = 2
    confirm_window: int = 10
    # ambiguity rejection (off when None): a pairing (i, j) is dropped, the observation
    # rejected, when a landmark j' that no other observation of the epoch is paired with lies
    # inside observation i's gate with D^2(i, j') < D^2(i, j) + ambiguity_d2: an observation
    # that falls inside two gates without a decisive difference updates nothing (module doc).
    # inf: pair only observations inside exactly one free gate
    ambiguity_d2: float | None = None


def associate_oracle(ids: Sequence[int | None], id_to_index: dict[int, int]) -> Array:
    """Pair by the true landmark ids (given by the caller from the truth stream); unseen ids
    are new landmarks, a None id (clutter) is rejected."""
    out = np.full(len(ids), NEW, dtype=np.int64)
    for i, lid in enumerate(ids):
        if lid is None:
            out[i] = REJECT
        elif lid in id_to_index:
            out[i] = id_to_index[lid]
    return out


def predicted_landmarks(q: Array, P: Array, M: int) -> tuple[Array, Array, Array, Array]:
    """Predicted z (M, 2), H_q (M, 2, 3), H_l (M, 2, 2) and S without W (M, 2, 2).

    ``P`` is the (3 + 2M, 3 + 2M) covariance of the state whose first three entries are q.
    """
    L = np.asarray(q[3 : 3 + 2 * M]).reshape(M, 2) if q.shape[0] > 3 else np.zeros((0, 2))
    z, H_q, H_l = observe_many(q[:3], L)
    P_rr = P[:3, :3]
    P_rl = P[:3, 3 : 3 + 2 * M].reshape(3, M, 2).transpose(1, 0, 2)  # (M, 3, 2)
    ar = np.arange(M)
    P_ll = P[3 : 3 + 2 * M, 3 : 3 + 2 * M].reshape(M, 2, M, 2)[ar, :, ar, :]  # (M, 2, 2)
    H_qT, H_lT = np.swapaxes(H_q, 1, 2), np.swapaxes(H_l, 1, 2)
    A = H_q @ P_rr @ H_qT  # stacked matmul: several times faster than a three-operand einsum
    B = H_q @ P_rl @ H_lT
    C = H_l @ P_ll @ H_lT
    return z, H_q, H_l, A + B + np.swapaxes(B, 1, 2) + C


def mahalanobis_table(Z: Array, R: Array, z_hat: Array, S0: Array) -> tuple[Array, Array]:
    """D^2 (m, M) between observations Z (m, 2) with covariances R (m, 2, 2) and predictions.

    Returns D^2 and the innovations (m, M, 2) (bearing wrapped).
    """
    nu = Z[:, None, :] - z_hat[None, :, :]
    nu[..., 1] = (nu[..., 1] + np.pi) % (2 * np.pi) - np.pi
    S = S0[None, :, :, :] + R[:, None, :, :]
    a, b, c, d = S[..., 0, 0], S[..., 0, 1], S[..., 1, 0], S[..., 1, 1]
    det = a * d - b * c
    if not np.all(det > 0):
        raise np.linalg.LinAlgError("singular innovation covariance S")
    x, y = nu[..., 0], nu[..., 1]
    D2 = (d * x * x - (b + c) * x * y + a * y * y) / det
    return D2, nu


def associate_nn(D2: Array, gating: Gating = Gating()) -> Array:
    """Greedy nearest neighbour on D^2 (m, M): least distances first, one-to-one."""
    m = D2.shape[0]
    out = np.full(m, REJECT, dtype=np.int64)
    gate = chi2_gate(gating.gate_prob, 2)
    if D2.shape[1] == 0:
        out[:] = NEW
        return out
    taken: set[int] = set()
    order = np.argsort(D2, axis=None)
    for flat in order:
        i, j = divmod(int(flat), D2.shape[1])
        if D2[i, j] >= gate:
            break
        if out[i] >= 0 or j in taken:
            continue
        out[i] = j
        taken.add(j)
    _reject_ambiguous(out, D2, gating)
    _mark_new(out, D2, gating)
    return out


def _reject_ambiguous(out: Array, D2: Array, gating: Gating) -> None:
    """``Gating.ambiguity_d2``: REJECT each pairing with a free rival inside its gate."""
    if gating.ambiguity_d2 is None or D2.shape[1] < 2:
        return
    gate = chi2_gate(gating.gate_prob, 2)
    paired = out >= 0
    free = np.ones(D2.shape[1], dtype=bool)
    free[out[paired]] = False
    drop = []
    for i in np.flatnonzero(paired):
        j = int(out[i])
        rival = np.where(free, D2[i], np.inf)
        rival[j] = np.inf
        if rival.min() < min(gate, D2[i, j] + gating.ambiguity_d2):
            drop.append(i)
    out[drop] = REJECT


def _mark_new(out: Array, D2: Array, gating: Gating) -> None:
    far = chi2_gate(gating.new_prob, 2)
    least = D2.min(axis=1) if D2.shape[1] else np.full(D2.shape[0], np.inf)
    out[(out < 0) & (least > far)] = NEW


def _joint_innovations(P, used, cand, nu, H_q, H_l, R):
    """The reduced problem of JCBB: robot + candidate landmarks ``used`` only; the joint
    innovation covariance of every candidate pairing at once (rows 2p, 2p + 1 for pairing p),
    from which a hypothesis's S is a sub-matrix. Returns {(i, j): p}, S_all and nu_all."""
    slot = {j: k for k, j in enumerate(used)}
    u = 3 + 2 * np.asarray(used, dtype=np.int64)
    cols = np.concatenate([np.arange(3), np.column_stack([u, u + 1]).ravel()])
    P_red = P[np.ix_(cols, cols)]
    pair_of: dict[tuple[int, int], int] = {}
    for i in range(len(cand)):
        for j in cand[i]:
            pair_of[i, int(j)] = len(pair_of)
    H_all = np.zeros((2 * len(pair_of), len(cols)))
    nu_all = np.zeros(2 * len(pair_of))
    for (i, j), p in pair_of.items():
        H_all[2 * p : 2 * p + 2, :3] = H_q[j]
        c = 3 + 2 * slot[j]
        H_all[2 * p : 2 * p + 2, c : c + 2] = H_l[j]
        nu_all[2 * p : 2 * p + 2] = nu[i, j]
    S_all = H_all @ P_red @ H_all.T
    for (i, _), p in pair_of.items():
        S_all[2 * p : 2 * p + 2, 2 * p : 2 * p + 2] += R[i]
    return pair_of, S_all, nu_all


class _JcbbSearch:
    """JCBB's depth-first branch and bound over the observations, fewest candidates first
    (Neira & Tardos 2001): keeps the hypothesis with the most pairings, then the smallest
    joint D^2, among the jointly compatible ones; stops after ``max_nodes`` nodes."""

    def __init__(self, cand, pair_of, S_all, nu_all, gating: Gating) -> None:
        m = len(cand)
        self.cand, self.pair_of, self.S_all, self.nu_all = cand, pair_of, S_all, nu_all
        self.order = sorted(range(m), key=lambda i: len(cand[i]) if len(cand[i]) else np.inf)
        has = np.array([len(cand[i]) > 0 for i in self.order])
        # observations with candidates from depth d on
        self.remaining = np.concatenate((np.cumsum(has[::-1])[::-1], [0]))
        self.thresholds = {k: chi2_gate(gating.gate_prob, 2 * k) for k in range(1, m + 1)}
        self.max_nodes = gating.max_nodes
        self.best: dict = {"pairs": [], "d2": np.inf}
        self.nodes, self.exhausted = 0, False

    def search(
        self, depth: int, pairs: list[tuple[int, int]], rows: Array, Li: Array, y: Array, d2: float
    ) -> None:
        # Li: inverse of the lower Cholesky factor Lc of the hypothesis's S, y = Li v (so
        # D^2 = |y|^2); a pairing appends one 2 x 2 block row to both, O(k^2) per node instead
        # of an O(k^3) solve
        self.nodes += 1
        if self.nodes > self.max_nodes:
            self.exhausted = True
            return
        best, S_all = self.best, self.S_all
        if depth == len(self.order):
            if len(pairs) > len(best["pairs"]) or (
                len(pairs) == len(best["pairs"]) and d2 < best["d2"]
            ):
                best["pairs"], best["d2"] = list(pairs), d2
            return
        i = self.order[depth]
        taken = {j for _, j in pairs}
        for j in self.cand[i]:
            j = int(j)
            if j in taken:
                continue
            p = self.pair_of[i, j]
            new = slice(2 * p, 2 * p + 2)
            b = S_all[rows, new]  # (k2, 2)
            L21 = (Li @ b).T  # Lc^-1 b, transposed
            Sc = S_all[new, new] - L21 @ L21.T  # Schur complement, >= R_i in exact arithmetic
            a11 = Sc[0, 0]
            if not a11 > 0:
                continue  # round-off in a degenerate hypothesis: treated as incompatible
            l11 = np.sqrt(a11)
            l21 = Sc[1, 0] / l11
            a22 = Sc[1, 1] - l21 * l21
            if not a22 > 0:
                continue
            l22 = np.sqrt(a22)
            r = self.nu_all[new] - L21 @ y
            y0 = r[0] / l11
            y1 = (r[1] - l21 * y0) / l22
            d2_new = d2 + y0 * y0 + y1 * y1
            if d2_new < self.thresholds[len(pairs) + 1]:
                k2 = len(rows)
                inv22 = np.array([[1.0 / l11, 0.0], [-l21 / (l11 * l22), 1.0 / l22]])
                Li_new = np.zeros((k2 + 2, k2 + 2))
                Li_new[:k2, :k2] = Li
                Li_new[k2:, :k2] = -inv22 @ L21 @ Li
                Li_new[k2:, k2:] = inv22
                rows_new = np.concatenate((rows, (2 * p, 2 * p + 1)))
                y_new = np.concatenate((y, (y0, y1)))
                self.search(depth + 1, [*pairs, (i, j)], rows_new, Li_new, y_new, d2_new)
            if self.exhausted:
                return
        if len(pairs) + self.remaining[depth + 1] > len(best["pairs"]) or len(self.cand[i]) == 0:
            self.search(depth + 1, pairs, rows, Li, y, d2)


def associate_jcbb(
    q: Array,
    P: Array,
    M: int,
    Z: Array,
    R: Array,
    gating: Gating = Gating(),
) -> tuple[Array, int, bool]:
    """JCBB (Neira & Tardos 2001) over the individually compatible candidates.

    Returns the association (m,), the number of search nodes visited and whether the node
    budget ``gating.max_nodes`` ran out, in which case the association is nearest neighbour's
    (``associate_nn``) for this epoch.
    """
    m = Z.shape[0]
    out = np.full(m, REJECT, dtype=np.int64)
    if M == 0 or m == 0:
        out[:] = NEW
        return out, 0, False
    z_hat, H_q, H_l, S0 = predicted_landmarks(q, P, M)
    D2, nu = mahalanobis_table(Z, R, z_hat, S0)
    gate = chi2_gate(gating.gate_prob, 2)
    cand = [np.flatnonzero(D2[i] < gate)[np.argsort(D2[i][D2[i] < gate])] for i in range(m)]
    used = sorted({int(j) for c in cand for j in c})
    if not used:
        _mark_new(out, D2, gating)
        return out, 0, False
    pair_of, S_all, nu_all = _joint_innovations(P, used, cand, nu, H_q, H_l, R)
    jc = _JcbbSearch(cand, pair_of, S_all, nu_all, gating)
    jc.search(0, [], np.zeros(0, dtype=np.int64), np.zeros((0, 0)), np.zeros(0), 0.0)
    if jc.exhausted:
        return associate_nn(D2, gating), jc.nodes, True
    for i, j in jc.best["pairs"]:
        out[i] = j
    _reject_ambiguous(out, D2, gating)
    _mark_new(out, D2, gating)
    return out, jc.nodes, False


def association_notes(
    association: str, gating: Gating, counts: dict[str, int], tentative_counts: dict[str, int]
) -> dict:
    """What an estimator actually used and did, for ``Estimate.notes``."""
    oracle = association == "oracle"
    return {
        "association": association,
        "confirm_hits": 1 if oracle else gating.confirm_hits,  # oracle: insert at first sight
        "confirm_window": 1 if oracle else gating.confirm_window,
        "gates": {
            "gate_prob": gating.gate_prob,
            "new_prob": gating.new_prob,
            "max_nodes": gating.max_nodes,
            "ambiguity_d2": gating.ambiguity_d2,
        }
        if not oracle
        else {},
        "counts": {
            "paired": counts["paired"],
            "tentative_started": tentative_counts["tentative_started"],
            "confirmed": tentative_counts["confirmed"],
            "expired": tentative_counts["expired"],
            "rejected": counts["rejected"],
            "dropped_nonfinite": counts["dropped_nonfinite"],
            "jcbb_fallbacks": counts["jcbb_fallbacks"],
            "jcbb_max_nodes": counts["jcbb_max_nodes"],
        },
    }
