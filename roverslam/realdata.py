"""SLAM back ends on real data without ground truth (GTSAM's Victoria Park, gtsam_data.py);
at the end, the range-only Plaza sets, which have a GPS truth (``range_only_benchmark``).

There is no true trajectory. The reference (``REFERENCE``) is the lowest-error solution of the
file's own graph (the factors ``gtsam.load2D`` reads, with the file's association, and a tight
prior on the first pose: slam/graph.py ``file_graph``) found by several strategies
(``graph.best_reference``): incremental iSAM2 in pose order at the batch sizes and
relinearisation settings of ``REFERENCE_SETTINGS``, batch LM and Dogleg from each, from the
file's odometry and from every graph variant's solution. Its total error and every strategy's
are reported (``facts["reference_optimum"]``, metrics.json), and so is every variant's total
error on that graph (``graph_error``: its poses with the landmarks re-solved, held fixed,
beside its ATE). Every variant is scored against the reference:

- ATE against the reference, origin-aligned (the first poses put on each other; all variants
  start from the same pose) and SE(2)-aligned (Umeyama, no scale); final-pose error;
- map: landmark count against the file's (151 in Victoria Park), and the map against the
  reference map (Hungarian assignment within ``MAP_GATE_M``, slam/metrics.py);
- association agreement with the file's: landmark ids are arbitrary labels, so two labellings
  are compared on pairs of measurements, "the same landmark" or not (``pairwise_association``):
  precision = pairs the estimator joins that the file joins too / pairs the estimator joins,
  recall = the same / pairs the file joins. A measurement the estimator left unassociated (-1)
  joins nothing. Counted from label histograms, O(n log n), never over the n^2 pairs. The
  file names some trees twice (two ids within ``SAME_LANDMARK_M`` in the reference, never
  observed in the same epoch: ``same_landmark_ids``); the figures are given against the
  file's association as it is and, ``*_joined``, with each such group as one landmark. The
  joined ids are a fact of the report (``reference_ids_joined``); the estimators never see
  them.

Variants (``VARIANTS``; the names and options are the registry's, roverslam/variants.py):
``dr``; ``ekf-all-fej-nn``, ``ekf-all-fej-jcbb``, ``ekf-all-fej-oracle`` (EKF with every
re-observed landmark per epoch and first-estimates Jacobians); ``isam2-oracle``,
``isam2-jcbb``, ``isam2-nn``; ``lm-oracle`` and ``lm-jcbb``. With the file's association
(``isam2-oracle``, ``lm-oracle``) a graph variant solves the file's own graph
(``graph.run_file_graph``: iSAM2 with ``FILE_ISAM2``, LM from its solution). Any other EKF
without slip state or LIDAR odometry runs too (``--variants``), with the same real-data
settings (gates, noise, iSAM2 batching), which ``metrics.json`` records.
The odometry noise comes from the file (``noise_for``) and so do the measurement
covariances, scaled by ``NOISE_SCALE`` and ``MEASUREMENT_SCALE`` except for the graphs with the
file's association (see there); the start is the file's first pose (the origin) with a
near-zero covariance (``start_for``), and the association gates are ``REAL_GATING`` (below)
unless given.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from roverslam.datasets.dataset import Dataset
from roverslam.datasets.errors import ConfigError
from roverslam.datasets.gtsam_data import GtsamDataset, RangeOnlyData
from roverslam.slam.association import Gating
from roverslam.slam.dead_reckoning import run_dead_reckoning
from roverslam.slam.estimate import Epoch, Estimate, epochs_from_frames
from roverslam.slam.metrics import (
    apply_se2,
    apply_se2_points,
    map_assignment,
    origin_alignment,
    position_errors,
    rmse,
    umeyama_se2,
)
from roverslam.slam.motion import OdometryNoise

VARIANTS = (
    "dr",
    "ekf-all-fej-nn",
    "ekf-all-fej-jcbb",
    "ekf-all-fej-oracle",
    "isam2-oracle",
    "isam2-jcbb",
    "lm-oracle",
)
OPTIONAL_VARIANTS = ("isam2-nn", "lm-jcbb")
REFERENCE = "reference"  # the best optimum of the file's graph (module doc)
MAP_GATE_M = 2.0  # [m] a landmark matches a reference landmark only this close
# Two ids of the file's association closer than this in the reference, and never observed in
# the same epoch, are taken for one tree named twice (``same_landmark_ids``): the measurements
# scatter about 0.3 m about their tree (the reference's residuals, bench_victoria.py), so no
# associator can tell two such ids apart, and two real trees this close would show up together
# in some scan
SAME_LANDMARK_M = 1.0
# Victoria Park has no clutter (every measurement is a tree of the file's association) and 28
# of its 151 trees are seen once: a landmark joins the map at its first sighting
# (confirm_hits 1), else the map could hold at most 123 of them. About 6 % of the
# measurements fall inside the gate of a second tree besides their own (trees 1-3 m apart
# against a 0.3 m measurement noise): such a measurement is rejected unless one landmark is
# decisively nearer (ambiguity_d2, association.py). On the file's own association's filter
# state greedy nearest-neighbour picks would take about 25 wrong pairings over the run, and
# each one bends the map for the next: without the rule EKF-JCBB's recall fell to 0.68 with
# 223 landmarks (benchmarks/bench_victoria.py, "no ambiguity rule")
REAL_GATING = Gating(confirm_hits=1, confirm_window=1, ambiguity_d2=4.0)
# The noise of the variants that associate, and of the EKFs, against the file's own values
# (benchmarks/bench_victoria.py prints the residuals of the reference; the figures below were
# measured on the earlier reference, LM on the paper's odometry model with the file's polar
# covariance: the best optimum of load2D's graph, with its 0.2 rad bearing sigma, leaves
# range 0.24 m and cross-range 0.58 m RMS, half the file's variance):
# - the measurements: the file's 0.4 m^2 isotropic covariance is about 4x the variance the
#   reference leaves (range 0.23 m, cross-range 0.39 m RMS: 0.10 m^2 on average), so the
#   gates were twice as wide as the scatter and swallowed neighbouring trees;
# - the heading: the file's 2 mrad per step covers the random part (1.2 mrad RMS is left once
#   a bias is taken out), but the odometry's yaw carries a bias of about 1.9 mrad per metre
#   (1.1 mrad per step; with the car's 2.83 m wheelbase, Guivant & Nebot 2001, a steering
#   offset of 0.3 deg), which adds up between sightings. An unmodelled bias is covered by a
#   wider random walk: 4x (8 mrad per step) keeps a gap of (8 / 1.1)^2 = 53 steps without a
#   tree within one sigma. 3x to 6x gave the same association (precision and recall within
#   0.002) on the full run; 1x and 2x diverged, as did the file's own noise (recall 0.22);
# - the distance: the file's sigma_d is kept (the reference's along-track residuals are a
#   tenth of it).
# The graphs with the file's association (isam2-oracle, lm-oracle) and the reference solve the
# file's own graph, load2D's factors and sigmas (graph.py file_graph)
NOISE_SCALE = (1.0, 4.0)
MEASUREMENT_SCALE = 0.25  # the file's measurement covariance is multiplied by this
# iSAM2's batching of the associating graphs (graph.py run_graph). Measured when the file's
# association still ran through run_graph too (against the LM of that graph, not the reference
# of today): an update every 5 epochs and a relinearisation check every 10th update took the
# full run from 40 s to 16 s on a loaded machine (dead reckoning 0.38 s in the same runs) and
# moved the smoothed trajectory by 4 mm; update_every 10 cost 0.04 m on the first 3,000 poses,
# 20 cost 0.2 m
ISAM2_UPDATE_EVERY = 5
ISAM2_RELINEARIZE_SKIP = 10
# iSAM2 on the file's own graph (isam2-oracle, and lm-oracle's start; graph.py
# isam2_file_graph): an update every 25 poses, relinearisation threshold 0.01 checked every 10th
# update, then up to 20 updates forcing the check. Measured on the full run
# (benchmarks/bench_victoria.py prints every setting's error beside the reference's): this
# setting ends at the best optimum known (total error 2,339.2, 0.0001 m ATE) in about 13 s;
# every 10 poses at GTSAM's defaults (0.1, skip 10) ends at 2,454 (LM from it: 2,339.2); every
# 50 or 100 poses is faster (9 s, 6 s) but lands in worse minima that LM and Dogleg do not
# leave (3,736 and 4,200, 0.43 m and 0.78 m from the reference)
# (keyword arguments of graph.IncrementalSetting: graph.py imports gtsam, loaded when used)
FILE_ISAM2 = {"update_every": 25, "relinearize_threshold": 0.01, "final_updates": 20}
# The reference's incremental runs (``graph.best_reference``): the default, GTSAM's defaults at
# an update every 10 poses, and the two faster batchings that fall short
REFERENCE_SETTINGS = (FILE_ISAM2, {"update_every": 10}, {"update_every": 50}, {"update_every": 100})
WORSE_MINIMUM = 0.01  # a solution this far above the reference's error (relative) is another
P0_DEFAULT = np.diag([1e-3, 1e-3, 1e-4]) ** 2  # the origin is the first pose: near-certain


def noise_for(dataset: Dataset, scale: tuple[float, float] | None = None) -> OdometryNoise:
    """The odometry noise of a GTSAM dataset, from the file's covariances (gtsam_data.py:
    sigma_d along the chord, sigma_yaw of the yaw increment, per step; no slip model), each
    multiplied by ``scale`` (sigma_d, sigma_yaw) (default ``NOISE_SCALE``; (1, 1): the file's)."""
    k_d, k_yaw = NOISE_SCALE if scale is None else scale
    model = getattr(dataset, "odometry_model", None)
    if model is None:
        raise ValueError("noise_for needs a dataset with an odometry_model (gtsam:NAME)")
    return OdometryNoise(
        sigma_d_m=k_d * model.sigma_d_m,
        sigma_yaw_rad=k_yaw * model.sigma_yaw_rad,
        yaw_mode=model.yaw_mode,
        slip_mean=0.0,
        slip_sigma=0.0,
    )


def start_for(dataset: Dataset) -> tuple[np.ndarray, np.ndarray]:
    """q0 (3,) and P0 (3, 3): the file's first pose is the origin of its frame."""
    return np.zeros(3), P0_DEFAULT.copy()


def file_ids(dataset: Dataset) -> list[tuple[int | None, ...]]:
    """The file's landmark id of every measurement, per frame (the truth stream)."""
    return [dataset.frame_truth(i, point_labels=False).observation_ids for i in range(len(dataset))]


def epochs_for(dataset: Dataset) -> list[Epoch]:
    return epochs_from_frames(dataset, "extracted")


def scale_measurements(epochs: Sequence[Epoch], k: float) -> list[Epoch]:
    """The epochs with every measurement covariance multiplied by ``k``."""
    if k == 1.0:
        return list(epochs)
    return [
        replace(
            e, observations=tuple(replace(o, covariance=o.covariance * k) for o in e.observations)
        )
        for e in epochs
    ]


# --- association agreement -------------------------------------------------------------------


def _joined_pairs(labels: np.ndarray) -> int:
    """Pairs of entries sharing a label, labels < 0 excepted (each such entry stands alone)."""
    labels = labels[labels >= 0] if labels.ndim == 1 else labels
    if len(labels) == 0:
        return 0
    _, counts = np.unique(labels, axis=0, return_counts=True)
    return int(np.sum(counts * (counts - 1) // 2))


def pairwise_association(true_ids: Sequence[int], labels: Sequence[int]) -> dict[str, float]:
    """Pairwise "same landmark" precision and recall of ``labels`` against ``true_ids``.

    Both are per measurement (n,), ints; a label < 0 (unassociated) joins no pair, true ids are
    all real landmarks. Counts by sorting: O(n log n).
    """
    a = np.asarray(true_ids, dtype=np.int64)
    b = np.asarray(labels, dtype=np.int64)
    if a.shape != b.shape:
        raise ValueError(f"true_ids {a.shape} and labels {b.shape} differ in length")
    true_pairs = _joined_pairs(a)
    est_pairs = _joined_pairs(b)
    keep = b >= 0
    both = _joined_pairs(np.stack([a[keep], b[keep]], axis=1)) if keep.any() else 0
    return {
        "pair_precision": both / est_pairs if est_pairs else float("nan"),
        "pair_recall": both / true_pairs if true_pairs else float("nan"),
        "pairs_true": true_pairs,
        "pairs_estimated": est_pairs,
        "pairs_agreed": both,
        "unassociated": int(np.sum(~keep)),
    }


def flat_association(
    est: Estimate, ids: Sequence[Sequence[int | None]]
) -> tuple[np.ndarray, np.ndarray]:
    """(n,) true ids and (n,) estimated labels of every measurement, in epoch order."""
    if len(est.associations) != len(ids):
        raise ValueError("the estimate's associations do not align with the epochs")
    a = np.array([-1 if i is None else int(i) for row in ids for i in row], dtype=np.int64)
    b = np.concatenate([np.asarray(x, dtype=np.int64) for x in est.associations]) if ids else a
    return a, b


# --- the reference's association, cleaned for scoring ----------------------------------------


def reference_positions(
    ref: Estimate, ids: Sequence[Sequence[int | None]]
) -> dict[int, np.ndarray]:
    """Each file id's landmark (2,) [m] in the reference (an oracle estimate: its labels index
    ``landmark_xy`` and follow the file's ids)."""
    a, b = flat_association(ref, ids)
    keep = (a >= 0) & (b >= 0)
    return {int(i): ref.landmark_xy[j] for i, j in zip(a[keep], b[keep], strict=True)}


def same_landmark_ids(
    ids: Sequence[Sequence[int | None]],
    positions: dict[int, np.ndarray],
    max_apart_m: float = SAME_LANDMARK_M,
) -> list[tuple[int, int, float]]:
    """Ids of the file's association that name one physical landmark twice: (a, b, distance
    [m]) with a < b, their reference positions within ``max_apart_m`` and no epoch observing
    both (a sensor sees each tree once per scan, so two ids seen together are two trees).

    Pairs are joined nearest first, as a union of groups: a pair joins only when no epoch
    observes a member of each group, so a chain of near ids never merges trees seen together.
    ``ids`` per epoch (the truth stream); ``positions`` id -> (2,) [m] (``reference_positions``).
    """
    names = sorted(positions)
    if len(names) < 2:
        return []
    xy = np.array([positions[i] for i in names])
    D = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
    near = [(D[i, j], i, j) for i, j in zip(*np.nonzero(np.triu(D <= max_apart_m, 1)), strict=True)]
    if not near:
        return []
    where = {n: k for k, n in enumerate(names)}
    seen: list[set[int]] = [set() for _ in names]  # epochs observing each id
    for k, row in enumerate(ids):
        for i in row:
            if i is not None and int(i) in where:
                seen[where[int(i)]].add(k)
    group = list(range(len(names)))  # union-find over indices into names

    def root(i: int) -> int:
        while group[i] != i:
            group[i] = group[group[i]]
            i = group[i]
        return i

    epochs = {i: set(s) for i, s in enumerate(seen)}  # per group root: epochs of its members
    joined = []
    for d, i, j in sorted(near):
        ri, rj = root(int(i)), root(int(j))
        if ri == rj or epochs[ri] & epochs[rj]:
            continue
        group[rj] = ri
        epochs[ri] |= epochs.pop(rj)
        joined.append((names[int(i)], names[int(j)], float(d)))
    return joined


def join_ids(true_ids: np.ndarray, joins: Sequence[tuple[int, int, float]]) -> np.ndarray:
    """``true_ids`` (n,) with every id of a joined group (``same_landmark_ids``) replaced by the
    group's smallest id; negative entries (no id) unchanged."""
    rep: dict[int, int] = {}

    def find(i: int) -> int:
        while rep.get(i, i) != i:
            i = rep[i]
        return i

    for a, b, _ in joins:
        ra, rb = find(int(a)), find(int(b))
        if ra != rb:
            rep[max(ra, rb)] = min(ra, rb)
    out = np.asarray(true_ids, dtype=np.int64).copy()
    for i in {int(v) for v in out if v >= 0 and int(v) in rep}:
        out[out == i] = find(i)
    return out


# --- running and scoring ---------------------------------------------------------------------


def run_variant(
    dataset: Dataset,
    name: str,
    *,
    epochs: Sequence[Epoch] | None = None,
    gating: Gating = REAL_GATING,
    noise: OdometryNoise | None = None,
    measurement_scale: float | None = None,
) -> Estimate:
    """One variant of ``VARIANTS`` / ``OPTIONAL_VARIANTS`` on the dataset; ``epochs`` as the
    file gives them (``epochs_for``), ``noise`` and ``measurement_scale`` override the
    defaults of the module doc."""
    from roverslam.slam.ekf import EkfOptions, run_ekf
    from roverslam.variants import spec, split_variant

    epochs = epochs_for(dataset) if epochs is None else epochs
    base, assoc = split_variant(name)
    s = spec(name)
    file_graph = s.family == "graph" and assoc == "oracle"  # the file's own graph
    if file_graph and getattr(dataset, "graph", None) is not None:
        from roverslam.slam.graph import IncrementalSetting, run_file_graph

        return run_file_graph(
            dataset.graph,  # type: ignore[attr-defined]
            s.options.solver,
            IncrementalSetting(**FILE_ISAM2),
            name=name,
            lm_init=s.options.lm_init,
        )
    if noise is None:
        noise = noise_for(dataset, (1.0, 1.0) if file_graph else None)
    if measurement_scale is None:
        measurement_scale = 1.0 if file_graph else MEASUREMENT_SCALE
    epochs = scale_measurements(epochs, measurement_scale)
    q0, P0 = start_for(dataset)
    ids = file_ids(dataset) if assoc == "oracle" else None
    if s.family == "dr":
        return run_dead_reckoning(epochs, q0, P0, noise)
    if s.family == "ekf" and s.options.motion is None and not s.options.slip_state:
        o = s.options
        opts = EkfOptions(
            update=o.update,
            fej=o.fej,
            joseph=bool(o.joseph),
            order=o.order or "insert-first",
            association=assoc,  # type: ignore[arg-type]
            gating=gating,
        )
        return run_ekf(epochs, q0, P0, noise, opts, name=name, ids=ids)
    if s.family == "graph":
        from roverslam.slam.graph import run_graph

        return run_graph(
            epochs,
            q0,
            P0,
            noise,
            s.options.solver,
            name=name,
            online_marginals=False,
            association=assoc,  # type: ignore[arg-type]
            gating=gating,
            ids=ids,
            # LM from dead reckoning (over 100 m off on Victoria Park) converges to a local
            # minimum; started from iSAM2's solution of the same graph it reaches the optimum
            lm_init=s.options.lm_init,
            update_every=ISAM2_UPDATE_EVERY,
            relinearize_skip=ISAM2_RELINEARIZE_SKIP,
        )
    raise ConfigError(
        f"variant {name!r} does not run on real data (it needs "
        f"{', '.join(s.needs)}; the EKFs without slip state or LIDAR odometry, isam2, lm and dr do)"
    )


def score(
    est: Estimate,
    ref: Estimate,
    ids: Sequence[Sequence[int | None]],
    n_landmarks: int,
    joins: Sequence[tuple[int, int, float]] = (),
    graph: object | None = None,
    reference_error: float | None = None,
) -> dict[str, float | int | None]:
    """One variant against the reference and the file's association (module doc); with
    ``joins`` (``same_landmark_ids``) the pairwise figures also against the file's association
    with each joined group as one landmark (``pair_precision_joined``, ``pair_recall_joined``);
    with ``graph`` (the dataset's ``PlanarGraph``) the estimate's total error on the file's
    graph (``graph_error``, its poses with the landmarks re-solved) and its ratio to
    ``reference_error`` (``graph_error_over_reference``)."""
    T0 = origin_alignment(est.poses, ref.poses)
    e0 = position_errors(apply_se2(T0, est.poses), ref.poses)
    Ts = umeyama_se2(est.poses[:, :2], ref.poses[:, :2])
    es = position_errors(apply_se2(Ts, est.poses), ref.poses)
    dpsi = (est.poses[-1, 2] - ref.poses[-1, 2] + np.pi) % (2 * np.pi) - np.pi
    out: dict[str, float | int | None] = {
        "ate_origin_m": rmse(e0),
        "ate_se2_m": rmse(es),
        "final_error_m": float(position_errors(est.poses[-1:], ref.poses[-1:])[0]),
        "final_heading_error_rad": float(abs(dpsi)),
        "landmarks": int(len(est.landmark_xy)) if est.associations else None,
        "landmarks_file": int(n_landmarks),
        "runtime_s": float(est.runtime_s),
    }
    if graph is not None:
        from roverslam.slam.graph import graph_error

        out["graph_error"] = graph_error(graph, est.poses)
        if reference_error:
            out["graph_error_over_reference"] = out["graph_error"] / reference_error
    if est.associations:
        true, labels = flat_association(est, ids)
        out.update(pairwise_association(true, labels))
        if joins:
            j = pairwise_association(join_ids(true, joins), labels)
            out["pair_precision_joined"] = j["pair_precision"]
            out["pair_recall_joined"] = j["pair_recall"]
        m = map_assignment(est.landmark_xy, ref.landmark_xy, T0, gate_m=MAP_GATE_M)
        out["map_rmse_m"], out["map_matched"] = m["map_rmse_m"], m["map_assigned"]
    return out


@dataclass
class RealDataReport:
    """Scores of every variant against ``reference`` (module doc)."""

    dataset: str
    reference: Estimate
    rows: dict[str, dict] = field(default_factory=dict)  # variant -> score()
    estimates: dict[str, Estimate] = field(default_factory=dict)
    facts: dict = field(default_factory=dict)  # noise, gating, conversion, wall times
    joins: list[tuple[int, int, float]] = field(default_factory=list)  # same_landmark_ids

    def to_dict(self) -> dict:
        return {
            "dataset": self.dataset,
            "reference": REFERENCE,
            "variants": self.rows,
            **self.facts,
        }


def benchmark(
    dataset: GtsamDataset,
    variants: Sequence[str] = VARIANTS,
    *,
    gating: Gating = REAL_GATING,
    reference: Estimate | None = None,
) -> RealDataReport:
    """Run ``variants`` on the dataset and score each against the reference, the best optimum
    of the file's graph (module doc: ``best_optimum``); ``reference`` reuses one computed
    before (``best_optimum``'s estimate)."""
    epochs = epochs_for(dataset)
    ids = file_ids(dataset)
    noise = noise_for(dataset)
    estimates = {
        name: run_variant(dataset, name, epochs=epochs, gating=gating) for name in variants
    }
    t0 = time.perf_counter()
    if reference is None:
        from roverslam.variants import spec

        starts = {n: e.poses for n, e in estimates.items() if spec(n).family == "graph"}
        reference = best_optimum(dataset, starts=starts)
    ref = reference
    ref_s = time.perf_counter() - t0
    report = RealDataReport(
        dataset=getattr(dataset, "name", "") or "gtsam",
        reference=ref,
        facts={
            "poses": len(dataset),
            "measurements": int(sum(len(e.observations) for e in epochs)),
            "noise": {"sigma_d_m": noise.sigma_d_m, "sigma_yaw_rad": noise.sigma_yaw_rad},
            "measurement_scale": MEASUREMENT_SCALE,
            "gating": {
                "gate_prob": gating.gate_prob,
                "ambiguity_d2": gating.ambiguity_d2,
                "new_prob": gating.new_prob,
                "confirm_hits": gating.confirm_hits,
                "confirm_window": gating.confirm_window,
            },
            "measurement_covariance": getattr(dataset, "measurement_covariance", None),
            "conversion": getattr(dataset, "conversion", {}),
            "reference_wall_s": ref_s,
            "reference_optimum": {
                k: ref.notes[k]
                for k in ("graph_error", "strategy", "errors", "runtimes_s", "worse_minima")
                if k in ref.notes
            },
            "file_isam2": _setting_name(FILE_ISAM2),
        },
    )
    joins = same_landmark_ids(ids, reference_positions(ref, ids))
    report.joins = joins
    report.facts["same_landmark_m"] = SAME_LANDMARK_M
    report.facts["reference_ids_joined"] = [[a, b, round(d, 3)] for a, b, d in joins]
    n_lm = int(getattr(dataset, "n_landmarks", 0))
    g, ref_error = getattr(dataset, "graph", None), ref.notes.get("graph_error")
    report.estimates[REFERENCE] = ref
    for name, est in estimates.items():
        report.estimates[name] = est
        report.rows[name] = score(est, ref, ids, n_lm, joins, g, ref_error) | _options_record(name)
    return report


def _setting_name(kw: dict) -> str:
    """The name graph.IncrementalSetting gives a setting (``FILE_ISAM2``'s keywords)."""
    from roverslam.slam.graph import IncrementalSetting

    return IncrementalSetting(**kw).name


def best_optimum(
    dataset: GtsamDataset,
    settings: Sequence[dict] = REFERENCE_SETTINGS,
    starts: dict[str, np.ndarray] | None = None,
) -> Estimate:
    """The reference: ``graph.best_reference`` on the dataset's file graph with the
    incremental ``settings`` (``graph.IncrementalSetting`` keywords) and extra ``starts``
    (name -> poses (N, 3)), as an Estimate of the file's association. ``notes``: its total
    error (``graph_error``), the strategy that found it, every strategy's error and wall time,
    and ``worse_minima``, the strategies polished by LM or Dogleg whose error stays more than
    ``WORSE_MINIMUM`` above the reference's (another local minimum, not an unfinished run)."""
    from roverslam.slam.graph import IncrementalSetting, best_reference, file_estimate

    g = getattr(dataset, "graph", None)
    if g is None:
        raise ConfigError("the reference needs a GTSAM dataset (gtsam:NAME): its file's graph")
    t0 = time.perf_counter()
    opt = best_reference(g, [IncrementalSetting(**kw) for kw in settings], starts)
    worse = {
        k: v
        for k, v in opt.errors.items()
        if k.endswith((" + lm", " + dogleg")) and v > (1.0 + WORSE_MINIMUM) * opt.error
    }
    notes = {
        "graph_error": opt.error,
        "strategy": opt.strategy,
        "errors": opt.errors,
        "runtimes_s": opt.runtimes_s,
        "worse_minima": worse,
    }
    return file_estimate(g, opt.poses, opt.landmarks, REFERENCE, time.perf_counter() - t0, notes)


def _options_record(name: str) -> dict:
    """What metrics.json records of the options a variant ran with on real data."""
    from roverslam.variants import spec, split_variant

    s, (_, assoc) = spec(name), split_variant(name)
    out: dict = {"variant_options": s.options_json()}
    if s.family == "graph" and assoc == "oracle":
        out["real_data_options"] = {"graph": "the file's (load2D)", "isam2": dict(FILE_ISAM2)}
    elif s.family == "graph":
        out["real_data_options"] = {
            "update_every": ISAM2_UPDATE_EVERY,
            "relinearize_skip": ISAM2_RELINEARIZE_SKIP,
            "noise_scale": list(NOISE_SCALE),
            "measurement_scale": MEASUREMENT_SCALE,
        }
    elif s.family == "ekf":
        out["real_data_options"] = {
            "noise_scale": list(NOISE_SCALE),
            "measurement_scale": MEASUREMENT_SCALE,
        }
    return out


def _fmt(v: object, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def format_table(report: RealDataReport) -> str:
    """The report as a markdown table, one row per variant."""
    cols = [
        ("ate_origin_m", "ATE origin [m]"),
        ("ate_se2_m", "ATE SE(2) [m]"),
        ("final_error_m", "final [m]"),
        ("landmarks", "landmarks"),
        ("pair_precision", "pair precision"),
        ("pair_recall", "pair recall"),
        ("pair_precision_joined", "precision (joined)"),
        ("pair_recall_joined", "recall (joined)"),
        ("map_rmse_m", "map vs ref [m]"),
        ("graph_error", "graph error"),
        ("graph_error_over_reference", "error / ref"),
        ("runtime_s", "time [s]"),
    ]
    joined = report.facts.get("reference_ids_joined") or []
    opt = report.facts.get("reference_optimum") or {}
    lines = [
        f"{report.dataset}: against the {REFERENCE}, the best optimum of the file's graph "
        f"(load2D's factors, the file's association): total error "
        f"{_fmt(opt.get('graph_error'), 1)} by {opt.get('strategy', '-')}; "
        f"{report.facts.get('poses')} poses, {report.facts.get('measurements')} measurements",
        "pair precision/recall against the file's association; (joined): with the file's ids "
        f"{', '.join(f'{a}/{b}' for a, b, _ in joined) or '(none)'} taken for one landmark each "
        f"(within {report.facts.get('same_landmark_m', SAME_LANDMARK_M)} m in the reference, "
        "never observed in the same epoch)",
        "",
        "| variant | " + " | ".join(h for _, h in cols) + " |",
        "|---" * (len(cols) + 1) + "|",
    ]
    for name, row in report.rows.items():
        lines.append(f"| {name} | " + " | ".join(_fmt(row.get(k)) for k, _ in cols) + " |")
    return "\n".join(lines)


# --- range-only (Plaza1 / Plaza2, gtsam_data.open_plaza) -----------------------------------------


@dataclass(frozen=True)
class RangeNoise:
    """The range-only graph's sensor model (slam/graph.py ``run_range_only``): a measured range
    is ``range_scale`` x the true one + ``range_offset_m``, with Gaussian scatter
    ``range_sigma_m`` (in measured units) under a Tukey loss at ``range_tukey`` sigma; the
    odometry rows' sigmas (distance, lateral [m], heading [rad]); the batch bootstrap after
    ``min_ranges`` ranges; ``standstill_bias``: the heading rate the odometry reports before
    the robot first moves is taken for a gyro bias and removed from every row
    (``standstill_heading_rate``)."""

    range_scale: float = 1.0
    range_offset_m: float = 0.0
    range_sigma_m: float = 100.0
    odometry_sigmas: tuple[float, float, float] = (0.05, 0.01, 0.2)
    range_tukey: float = 15.0
    min_ranges: int = 150
    standstill_bias: bool = False
    beacon_grid_m: float | None = None  # the beacons' start: None the example's, else a grid


# GTSAM's RangeISAMExample_plaza2.cpp: its sigmas, its Tukey loss, its bootstrap, raw ranges
PLAZA_EXAMPLE = RangeNoise()
# Fitted on Plaza1 against its GPS truth and surveyed beacons (``fit_range_noise(open_plaza(
# "plaza1"))``, benchmarks/bench_plaza.py prints the fit of each set): the ranges are 6.9 %
# long (Plaza2's own fit: the same scale to 2e-4, offset 0.007 m, scatter 0.57 m; every beacon
# alike), the odometry's scatter over 100-row windows (``FIT_WINDOW_ROWS``). The beacons start
# from a 1 m grid search (graph.py ``_grid_start``): with the fitted scatter the example's
# N(0, 1 m) starts fail two ways, depending on when the bootstrap falls (150-900 ranges tried):
# inside Plaza1's 46 s standstill at the start, whose ranges all come from one point, iSAM2
# never left the minimum it found (graph error 29,561, against 1,877 for the same graph
# solved from the surveyed beacons); elsewhere a beacon settled on the mirror side of the
# path, 44 m off, its later ranges all past Tukey's cut. With the grid every bootstrap size
# gave the same result to 5 mm. Plaza2 is scored with these values as a held-out set, Plaza1
# in-sample (bench_plaza.py also runs each set with the other's fit)
PLAZA_FITTED = RangeNoise(
    range_scale=1.0694,
    range_offset_m=0.032,
    range_sigma_m=0.528,
    odometry_sigmas=(0.00583, 0.00583, 0.00125),
    standstill_bias=True,
    beacon_grid_m=1.0,
)
FIT_WINDOW_ROWS = 100  # odometry windows of the fit; shorter ones measure the GPS's own scatter
STANDSTILL_M = 0.2  # [m] odometry distance before which the robot counts as standing


def _truth_ranges(data: RangeOnlyData) -> np.ndarray:
    """(K,) the range from the GPS position (interpolated at each range's time) to the
    surveyed beacon (the truth stream)."""
    gt = data.truth_xy
    x = np.interp(data.ranges[:, 0], gt[:, 0], gt[:, 1])
    y = np.interp(data.ranges[:, 0], gt[:, 0], gt[:, 2])
    tl = {int(b[0]): b[1:] for b in data.beacons}
    B = np.array([tl[int(b)] for b in data.beacon_ids])
    return np.hypot(x - B[:, 0], y - B[:, 1])


def _mad_sigma(e: np.ndarray) -> float:
    return float(1.4826 * np.median(np.abs(e - np.median(e))))


def fit_range_noise(data: RangeOnlyData, window: int = FIT_WINDOW_ROWS) -> RangeNoise:
    """The sensor model of ``RangeNoise`` fitted against a set's truth stream.

    Ranges: least squares of the measured range on the true one (``_truth_ranges``), scale and
    offset; scatter the residuals' MAD x 1.4826. Odometry: consecutive windows of ``window``
    rows of dead reckoning against the GPS track (both from the true start). Distance: the
    chords' length difference is a sum of ``window`` row errors, sigma = MAD / sqrt(window)
    (the lateral sigma is taken equal: no separate evidence). Heading: the change in chord
    direction between two consecutive windows, for a heading random walk of sigma q per row,
    has variance (2/3) window q^2 (the difference of two window means of a random walk). The
    choices that are not fitted (Tukey's cut, bootstrap, standstill bias, beacon grid) are
    ``PLAZA_FITTED``'s."""
    r_true = _truth_ranges(data)
    A = np.column_stack([r_true, np.ones_like(r_true)])
    (k, c), *_ = np.linalg.lstsq(A, data.ranges[:, 1], rcond=None)
    sigma_r = _mad_sigma(data.ranges[:, 1] - A @ np.array([k, c]))
    dr = range_dead_reckoning(data, PLAZA_EXAMPLE).poses[:, :2]
    gt = data.truth_xy[:, 1:3]
    i = np.arange(0, len(gt) - 2 * window, window // 2)

    def chord(P: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v = P[b] - P[a]
        return np.arctan2(v[:, 1], v[:, 0]), np.hypot(v[:, 0], v[:, 1])

    g1, L1 = chord(gt, i, i + window)
    g2, L2 = chord(gt, i + window, i + 2 * window)
    o1, M1 = chord(dr, i, i + window)
    o2, M2 = chord(dr, i + window, i + 2 * window)
    moving = np.minimum.reduce([L1, L2, M1, M2]) > 0.5 * window * np.median(data.odometry[:, 1])
    if moving.sum() < 10:
        raise ValueError(f"{data.name}: under 10 moving windows of {window} rows to fit on")
    turn = ((o2 - o1) - (g2 - g1) + np.pi) % (2 * np.pi) - np.pi
    sigma_d = _mad_sigma((M1 - L1)[moving]) / np.sqrt(window)
    sigma_psi = _mad_sigma(turn[moving]) / np.sqrt(2 * window / 3)
    return replace(
        PLAZA_FITTED,
        range_scale=float(k),
        range_offset_m=float(c),
        range_sigma_m=sigma_r,
        odometry_sigmas=(float(sigma_d), float(sigma_d), float(sigma_psi)),
    )


def standstill_heading_rate(odometry: np.ndarray, still_m: float = STANDSTILL_M) -> float:
    """The heading rate [rad/s] the odometry reports before the robot first moves (its rows'
    distances summing under ``still_m``): a standing robot does not turn, so it is the heading
    sensor's bias (the zero angular rate update, Groves 2013, "Principles of GNSS, Inertial, and
    Multisensor Integrated Navigation Systems", 2nd ed.). 0 when the run starts moving. The
    sensor stream only: ``odometry`` (N, 3) rows (t, distance, heading increment)."""
    t, d, dpsi = odometry.T
    still = int(np.searchsorted(np.cumsum(d), still_m))
    if still < 2:
        return 0.0
    span = t[still - 1] - t[0]  # the first row's own interval is unknown: from its end on
    return float(dpsi[1:still].sum() / span) if span > 0 else 0.0


def range_odometry(data: RangeOnlyData, noise: RangeNoise) -> np.ndarray:
    """The odometry rows the estimators take: with ``noise.standstill_bias`` the standstill
    heading rate times each row's interval taken out of its heading increment."""
    odo = data.odometry.copy()
    if noise.standstill_bias:
        rate = standstill_heading_rate(odo)
        dt = np.diff(odo[:, 0], prepend=odo[0, 0] - np.median(np.diff(odo[:, 0])))
        odo[:, 2] -= rate * dt
    return odo


RANGE_VARIANTS = ("dr", "isam2", "lm", "isam2-example")


def range_dead_reckoning(data: RangeOnlyData, noise: RangeNoise = PLAZA_EXAMPLE) -> Estimate:
    """The Plaza odometry (``range_odometry``) composed from the start (Pose2 steps (distance,
    0, heading increment), as the range-only graph's between factors); by default the file's
    rows as they are."""
    t0 = time.perf_counter()
    odo = range_odometry(data, noise)
    q = np.zeros((len(odo) + 1, 3))
    q[0] = data.start
    for i, (_, d, dpsi) in enumerate(odo):
        x, y, h = q[i]
        q[i + 1] = x + d * np.cos(h), y + d * np.sin(h), h + dpsi
    return Estimate(
        name="dr",
        times=np.r_[odo[0, 0], odo[:, 0]],
        poses=q,
        runtime_s=time.perf_counter() - t0,
        n_steps=len(q),
    )


def run_range_variant(data: RangeOnlyData, name: str, noise: RangeNoise = PLAZA_FITTED) -> Estimate:
    """One of ``RANGE_VARIANTS``: ``dr`` (the file's odometry), ``isam2`` and ``lm`` with
    ``noise`` (ranges corrected by its calibration, (r - offset) / scale, and its scatter
    likewise), ``isam2-example`` with GTSAM's example values (``PLAZA_EXAMPLE``)."""
    from roverslam.slam.graph import run_range_only

    if name == "dr":
        return range_dead_reckoning(data)
    if name == "isam2-example":
        name, noise = "isam2", PLAZA_EXAMPLE
    if name not in ("isam2", "lm"):
        raise ValueError(f"unknown range-only variant {name!r} (known: {RANGE_VARIANTS})")
    ranges = data.ranges.copy()
    ranges[:, 1] = (ranges[:, 1] - noise.range_offset_m) / noise.range_scale
    return run_range_only(
        range_odometry(data, noise),
        ranges,
        data.beacon_ids,
        data.start,
        solver=name,  # type: ignore[arg-type]
        range_sigma_m=noise.range_sigma_m / noise.range_scale,
        odometry_sigmas=np.array(noise.odometry_sigmas),
        range_tukey=noise.range_tukey,
        min_ranges=noise.min_ranges,
        beacon_grid_m=noise.beacon_grid_m,
    )


def range_only_benchmark(
    data: RangeOnlyData,
    variants: Sequence[str] = RANGE_VARIANTS,
    noise: RangeNoise = PLAZA_FITTED,
) -> dict:
    """Each variant (``run_range_variant``) against the GPS truth and the surveyed beacons (the
    truth stream): ATE as run (the start is the truth's, so no alignment) and SE(2)-aligned,
    final error, and the beacons' errors by id (ids are the radios' own), as run and after the
    trajectory's SE(2) alignment."""
    gt = data.truth_xy[:, 1:3]
    tl = {int(b[0]): b[1:] for b in data.beacons}
    rows: dict[str, dict] = {}
    for name in variants:
        est = run_range_variant(data, name, noise)
        T = umeyama_se2(est.poses[:, :2], gt)
        row: dict = {
            "ate_m": rmse(position_errors(est.poses, gt)),
            "ate_se2_m": rmse(position_errors(apply_se2(T, est.poses), gt)),
            "final_error_m": float(np.hypot(*(est.poses[-1, :2] - gt[-1]))),
            "runtime_s": float(est.runtime_s),
        }
        if len(est.landmark_xy):
            ids = est.notes["beacons"]
            ref = np.array([tl[b] for b in ids])
            xy = est.landmark_xy
            aligned = apply_se2_points(T, xy)
            row["beacon_error_m"] = rmse(np.hypot(*(xy - ref).T))
            row["beacon_error_se2_m"] = rmse(np.hypot(*(aligned - ref).T))
        rows[name] = row
    return {
        "dataset": data.name,
        "poses": len(gt),
        "ranges": len(data.ranges),
        "noise": {k: getattr(noise, k) for k in noise.__dataclass_fields__},
        "standstill_heading_rate_rad_per_s": standstill_heading_rate(data.odometry),
        "variants": rows,
    }


__all__ = [
    "MEASUREMENT_SCALE",
    "NOISE_SCALE",
    "OPTIONAL_VARIANTS",
    "PLAZA_EXAMPLE",
    "PLAZA_FITTED",
    "RANGE_VARIANTS",
    "REAL_GATING",
    "REFERENCE",
    "SAME_LANDMARK_M",
    "VARIANTS",
    "RangeNoise",
    "RealDataReport",
    "benchmark",
    "epochs_for",
    "file_ids",
    "fit_range_noise",
    "flat_association",
    "format_table",
    "join_ids",
    "noise_for",
    "pairwise_association",
    "range_dead_reckoning",
    "range_odometry",
    "range_only_benchmark",
    "reference_positions",
    "run_range_variant",
    "run_variant",
    "same_landmark_ids",
    "scale_measurements",
    "score",
    "standstill_heading_rate",
    "start_for",
]
