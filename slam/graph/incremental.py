"""iSAM2 one epoch at a time: ``IncrementalGraph``, the step interface of ``run_graph``'s
iSAM2 (landmark.py) for a caller that has each epoch only as it happens (the closed loop,
roverslam/navigate_graph.py).

``step(epoch)`` runs the pass's work for one epoch (chain.py ``_Chain.epoch``: the pose and
odometry factors, the association, the iSAM2 update with the run-off guard, the online
marginal), on the chain that ``run_graph``'s pass builds from the same ``q0``, ``P0``, noise
and ``GraphOptions``. Fed a dataset's epochs in order, the online poses and marginals are
``run_graph``'s ``Estimate.online`` and ``online_covariances``, bit for bit.

``run_graph`` holds an epoch's factors back for a later update only with ``update_every`` > 1
and the online marginals off (chain.py, "Batching"), until the dataset's last epoch, which a
stepper cannot know: that combination is refused.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..estimate import Array, Epoch, check_ids
from ..motion import OdometryNoise
from .landmark import DEFAULT_OPTIONS, _epoch, _start
from .options import GraphOptions


class IncrementalGraph:
    """``run_graph``'s iSAM2 (module doc) stepped one ``Epoch`` at a time, started at ``q0``
    (x [m], y [m], yaw [rad], world frame) with covariance ``P0`` (3, 3) and the odometry
    noise ``noise``. Raises ``ValueError`` for ``options.solver`` other than ``"isam2"`` (LM
    solves every epoch at once, with no online pose) and for ``update_every`` > 1 with the
    online marginals off (module doc)."""

    def __init__(
        self,
        q0: Array,
        P0: Array,
        noise: OdometryNoise,
        options: GraphOptions = DEFAULT_OPTIONS,
    ) -> None:
        o = options
        if o.solver != "isam2":
            raise ValueError(
                f"IncrementalGraph steps iSAM2; solver {o.solver!r} has no online pose"
            )
        if o.update_every > 1 and not o.online_marginals:
            raise ValueError(
                "update_every > 1 without online marginals holds factors back until the "
                "last epoch, which a stepper cannot know"
            )
        self.options = o
        self._q0 = np.array(q0, dtype=np.float64)
        self._P0 = np.array(P0, dtype=np.float64)
        self._epochs: list[Epoch] = []
        self._run = _start(self._epochs, self._q0, self._P0, noise, "isam2", o)

    @property
    def n_steps(self) -> int:
        """The epochs stepped so far."""
        return len(self._epochs)

    def step(self, epoch: Epoch, ids: Sequence[int | None] | None = None) -> None:
        """Add ``epoch`` (the next one in time) and update iSAM2. ``ids`` (per observation:
        the true landmark id, None for clutter) is required for, and only read by, the oracle
        association. Raises ``EstimationError`` naming the epoch for a singular or
        indeterminate system (as ``run_graph``), ``ValueError`` for missing or misaligned
        ``ids`` with the oracle."""
        oracle = self.options.association == "oracle"
        check_ids(None if ids is None else [ids], [epoch], self.options.association)
        k = len(self._epochs)
        self._epochs.append(epoch)
        _epoch(self._run, k, epoch, ids if oracle else None)

    @property
    def pose(self) -> Array:
        """(3,) the newest pose's online estimate (x [m], y [m], yaw [rad], world frame):
        ``run_graph``'s ``Estimate.online`` at the last epoch stepped; ``q0`` before any."""
        k = len(self._epochs) - 1
        return self._q0.copy() if k < 0 else self._run.online[k].copy()

    @property
    def cov(self) -> Array:
        """(3, 3) its marginal covariance (world frame), ``online_covariances`` at that epoch;
        ``P0`` before any step; NaN with the online marginals off."""
        k = len(self._epochs) - 1
        return self._P0.copy() if k < 0 else self._run.online_cov[k].copy()

    @property
    def landmarks(self) -> int:
        """The landmarks confirmed so far."""
        return self._run.fe.landmarks

    @property
    def notes(self) -> dict:
        """The run-off guard's re-seeds so far (epochs and time [s]), the updates eliminated
        anew (chain.py, "Factorization"), the batch re-eliminations (epochs and time [s],
        chain.py, "Re-elimination") and the time [s] in the online marginals, as
        ``run_graph``'s ``Estimate.notes`` name them."""
        run = self._run
        return {
            "guard_reseeds": len(run.reseeds),
            "guard_epochs": list(run.reseeds),
            "guard_s": run.reseed_s,
            "refactored": [list(r) for r in run.refactored],
            "refreshed": list(run.refreshed),
            "refresh_s": run.refresh_s,
            "online_s": run.marg_s,
            "landmarks": run.fe.landmarks,
        }
