"""SLAM back ends on real data without ground truth (GTSAM's Victoria Park, gtsam_data.py).
The range-only Plaza sets, which have a GPS truth, are plaza.py's (``range_only_benchmark``).

There is no true trajectory. The reference (``REFERENCE``) is the lowest-error solution of the
file's own graph (the factors ``gtsam.load2D`` reads, with the file's association, and a tight
prior on the first pose: slam/graph/ ``file_graph``) found by several strategies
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
  are compared on pairs of measurements, "the same landmark" or not (``pairwise_association``,
  slam/metrics.py): precision = pairs the estimator joins that the file joins too / pairs the
  estimator joins, recall = the same / pairs the file joins. A measurement the estimator left
  unassociated (-1) joins nothing. Counted from label histograms, O(n log n), never over the
  n^2 pairs. The file names some trees twice (two ids within ``SAME_LANDMARK_M`` in the
  reference, never observed in the same epoch: ``same_landmark_ids``, scoring.py); the figures
  are given against the file's association as it is and, ``*_joined``, with each such group as
  one landmark. The joined ids are a fact of the report (``reference_ids_joined``); the
  estimators never see them.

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
from roverslam.datasets.gtsam_data import GtsamDataset
from roverslam.slam.association import Gating
from roverslam.slam.dead_reckoning import run_dead_reckoning
from roverslam.slam.estimate import Epoch, Estimate, epochs_from_frames
from roverslam.slam.motion import OdometryNoise

from .scoring import SAME_LANDMARK_M, reference_positions, same_landmark_ids, score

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
# Victoria Park has no clutter (every measurement is a tree of the file's association) and
# some of its trees are seen only once: a landmark joins the map at its first sighting
# (confirm_hits 1), else the map could never hold those. A measurement inside the gate of a
# second tree besides its own is rejected unless one landmark is decisively nearer
# (ambiguity_d2, association.py): greedy picks there take wrong pairings, each of which bends
# the map for the next. Why, and the ablation without the rule: docs/design/real_data.md
# (``python -m benchmarks.bench_victoria`` runs it, "no ambiguity rule")
REAL_GATING = Gating(confirm_hits=1, confirm_window=1, ambiguity_d2=4.0)
# The noise of the variants that associate, and of the EKFs, against the file's own values:
# the measurement covariance scaled down towards the scatter the reference leaves, the
# heading's random walk widened to cover the odometry's yaw bias between sightings, the
# distance sigma the file's. What was tried and why: docs/design/real_data.md
# (``python -m benchmarks.bench_victoria`` prints the reference's residuals and runs the file's
# own noise as an ablation).
# The graphs with the file's association (isam2-oracle, lm-oracle) and the reference solve the
# file's own graph, load2D's factors and sigmas (graph.py file_graph)
NOISE_SCALE = (1.0, 4.0)
MEASUREMENT_SCALE = 0.25  # the file's measurement covariance is multiplied by this
# iSAM2's batching of the associating graphs (graph.py run_graph): an update every 5 epochs and
# a relinearisation check every 10th update ran far faster than updating every epoch and moved
# the smoothed trajectory negligibly, where sparser updates moved it more
# (docs/design/real_data.md)
ISAM2_UPDATE_EVERY = 5
ISAM2_RELINEARIZE_SKIP = 10
# iSAM2 on the file's own graph (isam2-oracle, and lm-oracle's start; graph.py
# isam2_file_graph): an update every 25 poses, relinearisation threshold 0.01 checked every 10th
# update, then up to 20 updates forcing the check. This setting ends at the reference, which
# benchmarks/bench_victoria.py checks (its REFERENCE_ERROR); GTSAM's defaults every 10 poses end
# in a higher minimum that LM from it leaves, and every 50 or 100 poses is faster but lands in
# worse minima that LM and Dogleg do not leave (``python -m benchmarks.bench_victoria`` prints
# every setting's error beside the reference's; docs/design/real_data.md)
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


# --- running the variants and scoring them ---------------------------------------------------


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

        o = _graph_options(s.options, assoc, gating)
        return run_graph(epochs, q0, P0, noise, o, name=name, ids=ids)
    raise ConfigError(
        f"variant {name!r} does not run on real data (it needs "
        f"{', '.join(s.needs)}; the EKFs without slip state or LIDAR odometry, isam2, lm and dr do)"
    )


def _graph_options(options, assoc: str, gating: Gating):
    """The ``GraphOptions`` of a graph variant's spec ``options`` on real data: iSAM2 batched
    by ``ISAM2_UPDATE_EVERY`` with the reference strategies' relinearisation."""
    from roverslam.slam.graph import GraphOptions

    return GraphOptions(
        options.solver,
        association=assoc,  # type: ignore[arg-type]
        gating=gating,
        # LM from dead reckoning (over 100 m off on Victoria Park) converges to a local
        # minimum; started from iSAM2's solution of the same graph it reaches the optimum
        lm_init=options.lm_init,
        update_every=ISAM2_UPDATE_EVERY,
        relinearize_skip=ISAM2_RELINEARIZE_SKIP,
        online_marginals=False,
        # the reference strategies' iSAM2: full relinearisation check, GTSAM's wildfire
        partial_relinearization=False,
        wildfire=0.001,
        gate_reorder=False,
        factorization="QR",  # the reference figures' elimination
    )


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
        facts=_facts(dataset, epochs, noise, gating, ref, ref_s),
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


def _facts(dataset, epochs, noise, gating: Gating, ref: Estimate, ref_s: float) -> dict:
    """The report's facts: the data's size, noise, gating, conversion and the reference's
    optimum found in ``ref_s`` [s] of wall time."""
    return {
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
    }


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
