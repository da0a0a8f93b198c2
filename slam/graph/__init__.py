"""Factor-graph SLAM with GTSAM; the only package importing ``gtsam``. One problem per module,
as GTSAM's own examples keep planar SLAM and range-only SLAM apart:

- ``landmark``: landmark SLAM over a dataset's epochs, iSAM2 or LM (``run_graph``,
  ``run_isam2_and_lm``), configured by one ``GraphOptions`` (``options``);
- ``incremental``: that iSAM2 stepped one epoch at a time (``IncrementalGraph``), for the
  closed loop;
- ``chain``: that pass's factors per epoch, the landmark walk and the batching of updates;
- ``frontend``: its association (oracle, NN, JCBB gated on iSAM2's marginals) and the
  landmarks' bookkeeping;
- ``range_only``: range-only SLAM on the CMU Plaza sets (``run_range_only``);
- ``file_graph``: a GTSAM planar file's own graph (Victoria Park), its error and its best known
  optimum (``file_graph``, ``graph_error``, ``best_reference``, ``run_file_graph``);
- ``common``: Pose2 conversions, the covariances' frames, the QR iSAM2.
"""

from .chain import ODOMETRY_FLOOR, REACH_SLACK_M
from .common import Solver, body_to_world, world_to_body
from .file_graph import (
    FILE_PRIOR_SIGMAS,
    FINAL_REL_TOL,
    REFERENCE_STRATEGIES,
    TIE_REL,
    FileOptimum,
    IncrementalSetting,
    best_reference,
    file_estimate,
    file_graph,
    graph_error,
    isam2_file_graph,
    run_file_graph,
    solve_landmarks,
)
from .frontend import DEFAULT_GATING, Association
from .incremental import IncrementalGraph
from .landmark import run_graph, run_isam2_and_lm
from .options import GraphOptions
from .range_only import RANGE_ODOMETRY_SIGMAS, RANGE_SIGMA_M, RANGE_TUKEY, run_range_only

__all__ = [
    "DEFAULT_GATING",
    "FILE_PRIOR_SIGMAS",
    "FINAL_REL_TOL",
    "ODOMETRY_FLOOR",
    "RANGE_ODOMETRY_SIGMAS",
    "RANGE_SIGMA_M",
    "RANGE_TUKEY",
    "REACH_SLACK_M",
    "REFERENCE_STRATEGIES",
    "TIE_REL",
    "Association",
    "FileOptimum",
    "GraphOptions",
    "IncrementalGraph",
    "IncrementalSetting",
    "Solver",
    "best_reference",
    "body_to_world",
    "file_estimate",
    "file_graph",
    "graph_error",
    "isam2_file_graph",
    "run_file_graph",
    "run_graph",
    "run_isam2_and_lm",
    "run_range_only",
    "solve_landmarks",
    "world_to_body",
]
