"""Data association: oracle, Mahalanobis nearest neighbour with chi^2 gating, JCBB."""

from __future__ import annotations

import numpy as np
import pytest
from roverslam.slam.association import (
    NEW,
    Gating,
    associate_jcbb,
    associate_nn,
    associate_oracle,
    mahalanobis_table,
    predicted_landmarks,
)
from roverslam.slam.motion import observe

W = np.diag([0.02**2, np.deg2rad(0.3) ** 2])


def _state(landmarks: np.ndarray, pose_var: float = 1e-4, lm_var: float = 1e-4):
    x = np.r_[0.0, 0.0, 0.0, landmarks.ravel()]
    P = np.eye(len(x)) * lm_var
    P[:3, :3] = np.diag([pose_var, pose_var, 1e-6])
    return x, P


def test_oracle_pairs_known_ids_and_starts_the_rest() -> None:
    out = associate_oracle([3, 9, None], {3: 0})
    assert out[0] == 0 and out[1] == NEW and out[2] < 0 and out[2] != NEW


def test_nn_pairs_permuted_observations_and_inserts_a_far_one() -> None:
    L = np.array([[10.0, 0.0], [0.0, 12.0], [-8.0, -3.0]])
    x, P = _state(L)
    Z = np.array([observe(x[:3], L[2]), observe(x[:3], L[0]), observe(x[:3], [30.0, 30.0])])
    Z[:2] += [0.01, 0.001]
    z_hat, _, _, S0 = predicted_landmarks(x, P, 3)
    D2, _ = mahalanobis_table(Z, np.array([W] * 3), z_hat, S0)
    assert list(associate_nn(D2)) == [2, 0, NEW]
    a, nodes, fell_back = associate_jcbb(x, P, 3, Z, np.array([W] * 3))
    assert list(a) == [2, 0, NEW] and nodes > 0 and not fell_back


def test_jcbb_resolves_what_nearest_neighbour_gets_wrong() -> None:
    # two landmarks 0.4 m apart; the rover's pose is uncertain along x (0.3 m) and both
    # observations are shifted by the same pose error: individually each fits either landmark,
    # NN pairs greedily, JCBB takes the jointly consistent (shifted) pairing.
    L = np.array([[10.0, 0.0], [10.4, 0.0], [0.0, 15.0]])
    x, P = _state(L, pose_var=0.3**2, lm_var=1e-6)
    q_true = np.array([-0.4, 0.0, 0.0])  # the rover is really 0.4 m behind its estimate
    Z = np.array([observe(q_true, l) for l in L])
    R = np.array([W] * 3)
    jc, _, fell_back = associate_jcbb(x, P, 3, Z, R)
    assert list(jc) == [0, 1, 2] and not fell_back
    z_hat, _, _, S0 = predicted_landmarks(x, P, 3)
    D2, _ = mahalanobis_table(Z, R, z_hat, S0)
    assert list(associate_nn(D2))[:2] == [1, 0]  # greedy NN swaps the close pair
    # with a budget of two nodes the search gives up and the epoch falls back to NN
    small, nodes, fell_back = associate_jcbb(x, P, 3, Z, R, Gating(max_nodes=2))
    assert fell_back and nodes == 3 and list(small) == list(associate_nn(D2))


def test_a_singular_innovation_covariance_is_refused() -> None:
    L = np.array([[10.0, 0.0]])
    x, P = _state(L, pose_var=0.0, lm_var=0.0)
    P[2, 2] = 0.0
    Z = np.array([observe(x[:3], L[0])])
    with pytest.raises(np.linalg.LinAlgError):
        associate_jcbb(x, P, 1, Z, np.zeros((1, 2, 2)))


def test_ambiguity_rejection_drops_an_observation_inside_two_free_gates() -> None:
    # observation 0 sits between landmarks 0 and 1 (D^2 1.0 and 2.0); observation 1 is inside
    # landmark 2's gate only; observation 2 is inside landmark 0's gate and landmark 3's, far
    # apart in D^2 (0.5 against 12.0). Off (None): greedy NN pairs all three.
    inf = 1e6
    D2 = np.array(
        [
            [1.0, 2.0, inf, inf],
            [inf, inf, 0.3, inf],
            [inf, 0.5, inf, 12.0],
        ]
    )
    assert list(associate_nn(D2)) == [0, 2, 1]
    amb = associate_nn(D2, Gating(ambiguity_d2=4.0))
    # 0: rival landmark 1 is taken by observation 2, so it is no rival: 0 stays paired;
    # 2: rival landmark 3 is free but 12.0 >= 0.5 + 4: decisive, kept
    assert list(amb) == [0, 2, 1]
    # with a margin of 12, landmark 3 (12.0 < 0.5 + 12, inside the 0.999 gate of 13.8) is
    # close enough to make observation 2 ambiguous: rejected, neither paired nor new
    amb = associate_nn(D2, Gating(ambiguity_d2=12.0))
    assert amb[0] == 0 and amb[1] == 2 and amb[2] < 0 and amb[2] != NEW
    # a free rival within the margin rejects the pairing: landmark 1 free when observation 2
    # is absent
    one = associate_nn(D2[:1], Gating(ambiguity_d2=4.0))
    assert one[0] < 0 and one[0] != NEW
    assert associate_nn(D2[:1], Gating(ambiguity_d2=0.5))[0] == 0  # 2.0 >= 1.0 + 0.5


def test_jcbb_applies_the_same_ambiguity_rule() -> None:
    # two landmarks 0.3 m apart seen with a 0.3 m pose uncertainty, one observation between
    L = np.array([[10.0, 0.0], [10.3, 0.0]])
    x, P = _state(L, pose_var=0.3**2, lm_var=1e-6)
    Z = np.array([observe(x[:3], [10.15, 0.0])])
    R = np.array([W])
    a, _, _ = associate_jcbb(x, P, 2, Z, R)
    assert a[0] in (0, 1)
    a, _, _ = associate_jcbb(x, P, 2, Z, R, Gating(ambiguity_d2=4.0))
    assert a[0] < 0 and a[0] != NEW
