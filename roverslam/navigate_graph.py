"""``--pose isam2`` (and the other iSAM2 variants of the registry) in the closed loop:
``GraphPose``, the graph's counterpart of navigate_modes.py's ``EkfPose``.

Each epoch's odometry and extracted observations go to ``IncrementalGraph.step``
(slam/graph/incremental.py: ``run_graph``'s iSAM2 one epoch at a time, the same computation),
and guidance steers on the newest pose's online estimate, with its online marginal as the
covariance. The options are the variant's as ``roverslam bench`` builds them
(bench/estimators.py ``graph_options``) with the loop's association, the default gating
(as the loop's EKF) and the scenario's landmark walk for extracted observations.
"""

from __future__ import annotations

from roverslam.navigate_modes import Array, Sensed, _Estimated


class GraphPose(_Estimated):
    """``--pose`` an iSAM2 variant: one ``IncrementalGraph.step`` per epoch with its odometry
    and its extracted observations; ``q`` and ``P`` the online pose and marginal."""

    def __init__(self, stepper, sensing, name, options, q0, P0, noise, walk_m) -> None:
        from roverslam.bench.estimators import graph_options
        from roverslam.slam.graph import DEFAULT_GATING, IncrementalGraph
        from roverslam.variants import split_variant

        super().__init__(stepper, sensing, noise)
        self.name = name
        o = graph_options(options, split_variant(name)[1], DEFAULT_GATING, walk_m)
        self.graph = IncrementalGraph(q0, P0, noise, o)

    @property
    def q(self) -> Array:
        return self.graph.pose

    @property
    def P(self) -> Array:
        return self.graph.cov

    def step(self, sensed: Sensed, t: float) -> None:
        from roverslam.slam.estimate import Epoch

        self.graph.step(Epoch(t, tuple(sensed.odometry), tuple(sensed.observations)))
        self._fix(t)
