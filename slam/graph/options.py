"""The landmark graphs' options (``run_graph`` in landmark.py), one object as ``EkfOptions``
is the EKF's."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ..association import Gating
from .common import FACTORIZATIONS, OPTIMIZERS, Factorization, Optimizer, Solver
from .frontend import DEFAULT_GATING, Association


@dataclass(frozen=True)
class GraphOptions:
    """``run_graph``'s options, as ``EkfOptions`` are ``run_ekf``'s (module doc; chain.py for
    the walk and the batching, frontend.py for the association). Raises ``ValueError`` on an
    ``update_every`` or ``relinearize_skip`` below 1, a negative ``landmark_walk_m``,
    ``wildfire`` or run-off bound, a negative ``refresh_every`` or a ``refresh_min_obs`` below 1,
    an ``optimizer`` or ``runoff_optimizer`` not in
    ``OPTIMIZERS``, a ``factorization`` not in ``FACTORIZATIONS``."""

    solver: Solver = "isam2"  # run_isam2_and_lm runs both and ignores it
    association: Association = "jcbb"
    gating: Gating = DEFAULT_GATING
    candidate_margin_m: float = 10.0  # [m] beyond the epoch's largest range: gate candidates
    # LM's start: dead reckoning, or the iSAM2 solution of the same graph (for long runs,
    # where dead reckoning is too far off for LM's local convergence)
    lm_init: Literal["dead-reckoning", "isam2"] = "dead-reckoning"
    update_every: int = 1  # epochs per iSAM2 update (chain.py, "Batching")
    relinearize_skip: int = 1  # iSAM2's relinearisation check every that many updates
    landmark_walk_m: float = 0.0  # [m] per axis and re-observation (chain.py)
    online_marginals: bool = True  # the online pose's marginal at every epoch
    # iSAM2's cost (common._isam2, chain.py "Cost"): the partial relinearisation check, the
    # back-substitution's wildfire threshold [m, rad], and the rocks in reach eliminated last
    # for the next gate with one update an epoch, the gate on the propagated marginal (with
    # or without the walk; off: an update with the pose alone before each gate)
    partial_relinearization: bool = True
    wildfire: float = 0.01
    gate_reorder: bool = True
    # iSAM2's step (common._isam2): Gauss-Newton, or Powell's dogleg, a trust region that
    # bounds the step along a weakly constrained, curved direction (graph_walk.md, "long_1km")
    optimizer: Optimizer = "gauss-newton"
    # iSAM2's elimination (common._isam2): Cholesky, or QR, whose cost grows with the rows
    # stacked on a clique (several times Cholesky's where many rocks are in reach)
    factorization: Factorization = "CHOLESKY"
    # the run-off guard (chain.py, "Run-off guard"): an update that moves the newest pose by
    # more than this [m] or [rad] is re-solved by batch LM and iSAM2 re-seeded there, with
    # ``runoff_optimizer``'s steps from then on (dogleg: the guard's work is done; Gauss-Newton:
    # it keeps checking); 0 turns a bound off, both 0 the guard
    runoff_guard_m: float = 2.0
    runoff_guard_rad: float = 0.1
    runoff_optimizer: Optimizer = "dogleg"
    # the batch re-elimination (chain.py, "Re-elimination"): after every ``refresh_every``-th
    # update that brings at least ``refresh_min_obs`` landmark factors (a dense rock field),
    # iSAM2 is rebuilt from its factors at its linearisation point with a fresh ordering;
    # 0 turns it off
    refresh_every: int = 5
    refresh_min_obs: int = 50

    def __post_init__(self) -> None:
        if self.update_every < 1 or self.relinearize_skip < 1:
            raise ValueError("update_every and relinearize_skip must be >= 1")
        if self.refresh_every < 0 or self.refresh_min_obs < 1:
            raise ValueError(
                f"refresh_every must be >= 0 and refresh_min_obs >= 1, got {self.refresh_every}, "
                f"{self.refresh_min_obs}"
            )
        if not self.landmark_walk_m >= 0.0:
            raise ValueError(f"landmark_walk_m must be >= 0, got {self.landmark_walk_m}")
        if not self.wildfire >= 0.0:
            raise ValueError(f"wildfire must be >= 0, got {self.wildfire}")
        if not (self.runoff_guard_m >= 0.0 and self.runoff_guard_rad >= 0.0):
            raise ValueError(
                f"runoff_guard_m and runoff_guard_rad must be >= 0, got {self.runoff_guard_m}, "
                f"{self.runoff_guard_rad}"
            )
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"optimizer must be one of {OPTIMIZERS}, got {self.optimizer!r}")
        if self.factorization not in FACTORIZATIONS:
            raise ValueError(
                f"factorization must be one of {FACTORIZATIONS}, got {self.factorization!r}"
            )
        if self.runoff_optimizer not in OPTIMIZERS:
            raise ValueError(
                f"runoff_optimizer must be one of {OPTIMIZERS}, got {self.runoff_optimizer!r}"
            )
