"""Data association for range/bearing landmarks: oracle, Mahalanobis nearest neighbour, JCBB.

Every association returns, per observation, the index of the map landmark it is paired with,
``NEW`` (start a new landmark) or ``REJECT`` (ambiguous: neither paired nor inserted).

- Oracle: the observation's ``landmark_id`` (simulation only).
- Nearest neighbour with chi^2 gating (Bar-Shalom & Fortmann 1988; Bailey & Durrant-Whyte 2006,
  part II [25]): pair each observation with the landmark of least Mahalanobis distance
  D^2 = nu^T S^-1 nu inside the gate chi^2_2(gate_prob), one observation per landmark (greedy by
  D^2); an observation whose least D^2 exceeds chi^2_2(new_prob) starts a new landmark.
- JCBB, joint compatibility branch and bound (Neira & Tardos 2001, IEEE T-RA 17(6)): the largest
  set of pairings whose joint innovation passes chi^2_{2k}(gate_prob), ties broken by the least
  joint D^2; observations left unpaired are inserted if individually far (as NN) else rejected.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from .estimate import Array
from .motion import observe_many

NEW = -1
REJECT = -2


@dataclass(frozen=True, slots=True)
class Gating:
    gate_prob: float = 0.999  # chi^2 gate for a pairing (individual and joint)
    new_prob: float = 0.99999  # least D^2 beyond chi^2_2(new_prob): a new landmark
    max_nodes: int = 20000  # JCBB search budget (best hypothesis so far when exhausted)


def associate_oracle(ids: list[int | None], id_to_index: dict[int, int]) -> Array:
    """Pair by the true ``landmark_id``; unseen ids are new landmarks."""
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
    A = np.einsum("mij,jk,mlk->mil", H_q, P_rr, H_q)
    B = np.einsum("mij,mjk,mlk->mil", H_q, P_rl, H_l)
    C = np.einsum("mij,mjk,mlk->mil", H_l, P_ll, H_l)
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
    x, y = nu[..., 0], nu[..., 1]
    D2 = (d * x * x - (b + c) * x * y + a * y * y) / det
    return D2, nu


def associate_nn(D2: Array, gating: Gating = Gating()) -> Array:
    """Greedy nearest neighbour on D^2 (m, M): least distances first, one-to-one."""
    m = D2.shape[0]
    out = np.full(m, REJECT, dtype=np.int64)
    gate = chi2.ppf(gating.gate_prob, 2)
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
    _mark_new(out, D2, gating)
    return out


def _mark_new(out: Array, D2: Array, gating: Gating) -> None:
    far = chi2.ppf(gating.new_prob, 2)
    least = D2.min(axis=1) if D2.shape[1] else np.full(D2.shape[0], np.inf)
    out[(out < 0) & (least > far)] = NEW


def associate_jcbb(
    q: Array,
    P: Array,
    M: int,
    Z: Array,
    R: Array,
    gating: Gating = Gating(),
) -> Array:
    """JCBB (Neira & Tardos 2001) over the individually compatible candidates."""
    m = Z.shape[0]
    out = np.full(m, REJECT, dtype=np.int64)
    if M == 0 or m == 0:
        out[:] = NEW
        return out
    z_hat, H_q, H_l, S0 = predicted_landmarks(q, P, M)
    D2, nu = mahalanobis_table(Z, R, z_hat, S0)
    gate = chi2.ppf(gating.gate_prob, 2)
    cand = [np.flatnonzero(D2[i] < gate)[np.argsort(D2[i][D2[i] < gate])] for i in range(m)]
    used = sorted({int(j) for c in cand for j in c})
    if not used:
        _mark_new(out, D2, gating)
        return out
    # reduced problem: robot + candidate landmarks only
    slot = {j: k for k, j in enumerate(used)}
    cols = np.r_[0, 1, 2, np.ravel([[3 + 2 * j, 4 + 2 * j] for j in used])].astype(int)
    P_red = P[np.ix_(cols, cols)]
    n_red = len(cols)

    def H_row(i: int, j: int) -> Array:
        H = np.zeros((2, n_red))
        H[:, :3] = H_q[j]
        k = 3 + 2 * slot[j]
        H[:, k : k + 2] = H_l[j]
        return H

    order = sorted(range(m), key=lambda i: len(cand[i]) if len(cand[i]) else np.inf)
    has = np.array([len(cand[i]) > 0 for i in order])
    remaining = np.r_[np.cumsum(has[::-1])[::-1], 0]  # observations with candidates from depth d
    best: dict = {"pairs": [], "d2": np.inf}
    nodes = [0]
    thresholds = {k: chi2.ppf(gating.gate_prob, 2 * k) for k in range(1, m + 1)}

    def joint_d2(pairs: list[tuple[int, int]]) -> float:
        H = np.vstack([H_row(i, j) for i, j in pairs])
        v = np.concatenate([nu[i, j] for i, j in pairs])
        S = H @ P_red @ H.T
        for k, (i, _) in enumerate(pairs):
            S[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] += R[i]
        return float(v @ np.linalg.solve(S, v))

    def search(depth: int, pairs: list[tuple[int, int]], d2: float) -> None:
        nodes[0] += 1
        if depth == len(order):
            if len(pairs) > len(best["pairs"]) or (
                len(pairs) == len(best["pairs"]) and d2 < best["d2"]
            ):
                best["pairs"], best["d2"] = list(pairs), d2
            return
        if nodes[0] > gating.max_nodes:
            return
        i = order[depth]
        taken = {j for _, j in pairs}
        for j in cand[i]:
            if int(j) in taken:
                continue
            trial = pairs + [(i, int(j))]
            d2_new = joint_d2(trial)
            if d2_new < thresholds[len(trial)]:
                search(depth + 1, trial, d2_new)
        if len(pairs) + remaining[depth + 1] > len(best["pairs"]) or len(cand[i]) == 0:
            search(depth + 1, pairs, d2)

    search(0, [], 0.0)
    for i, j in best["pairs"]:
        out[i] = j
    _mark_new(out, D2, gating)
    return out
