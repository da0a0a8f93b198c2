"""Perception scored against the truth's point labels: ground and rock segmentation, rock
instances and rock detections, by range, size and number of returns.

Pure functions of arrays (no I/O). Labels are a scan's truth labels as ``Dataset.frame_truth``
gives them (``0`` ground, ``k`` rock ``k``); ``from_semantic_kitti`` turns the uint32 labels of
a ``labels/NNNNNN.label`` file (lower 16 bits the class: 72 ground "terrain", 99 rock
"other-object"; upper 16 bits the rock id) into those.

- Segmentation of a class (ground; rock points): precision TP / (TP + FP), recall
  TP / (TP + FN), F1 their harmonic mean, IoU TP / (TP + FP + FN), the figures the KITTI /
  SemanticKITTI ground-segmentation papers report (e.g. Lim et al. 2021, "Patchwork", IEEE
  RA-L 6(4); Lee et al. 2022, "Patchwork++", IROS). Counts add over scans, so a dataset's
  figures are those of its pooled points.
- Rock instances: a predicted instance (a detection's support) matches a true rock when their
  point IoU exceeds 0.5, which makes the matching unique (Kirillov et al. 2019, "Panoptic
  Segmentation", CVPR, Theorem 1).
- Rock detections: matched by centre (``evaluation.match`` through ``evaluation.score_scan``),
  scored over every rock that returned at least one point (``detection_summary``), with recall
  by range, size and the number of returns a rock received (``RETURN_BINS``): the distance to
  what the returns allowed. NEES of the reported horizontal covariance: chi-square with 2 dof
  when the covariance is right (mean 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.errors import DatasetError
from roverslam.datasets.records import GROUND_LABEL
from roverslam.datasets.scan_io import GROUND_CLASS, ROCK_CLASS

from .evaluation import RANGE_BINS_M, Population, ScanTruth, _ratio, summarise

Array = NDArray[np.float64]
RETURN_BINS = (1, 5, 10, 20)  # rows 1-4, 5-9, 10-19, >= 20 returns
INSTANCE_IOU = 0.5  # a predicted and a true instance match above this point IoU
CHI2_2DOF_95 = 5.991464547107979  # chi^2_2 0.95 quantile: -2 ln(0.05)
CHI2_2DOF_999 = 13.815510557964274  # chi^2_2 0.999 quantile: -2 ln(0.001), the gate's region


def from_semantic_kitti(raw: NDArray[np.uint32]) -> NDArray[np.uint32]:
    """(N,) scan labels (0 ground, k rock k) of SemanticKITTI uint32 labels; DatasetError
    naming the first point whose class is neither ground (72) nor rock (99)."""
    lab = np.asarray(raw).astype(np.uint32)
    cls = lab & np.uint32(0xFFFF)
    bad = np.flatnonzero((cls != GROUND_CLASS) & (cls != ROCK_CLASS))
    if len(bad):
        raise DatasetError(
            f"label of point {int(bad[0])}: class {int(cls[bad[0]])} is neither "
            f"{GROUND_CLASS} (ground) nor {ROCK_CLASS} (rock)"
        )
    return np.where(cls == ROCK_CLASS, lab >> np.uint32(16), np.uint32(GROUND_LABEL)).astype(
        np.uint32
    )


def class_scores(tp: int, fp: int, fn: int) -> dict[str, float | None]:
    """Precision, recall, F1 and IoU of one class from its counts (None where undefined)."""
    p, r = _ratio(tp, tp + fp), _ratio(tp, tp + fn)
    f1 = _ratio(2 * tp, 2 * tp + fp + fn)
    return {"precision": p, "recall": r, "f1": f1, "iou": _ratio(tp, tp + fp + fn)}


@dataclass(frozen=True, slots=True)
class SegmentationCounts:
    """True/false positives and false negatives of one class, in all and by range bin."""

    bins_m: tuple[float, ...]  # (B + 1,) [m] range bin edges
    total: NDArray[np.int64]  # (3,) tp, fp, fn over every point
    by_range: NDArray[np.int64]  # (B, 3) tp, fp, fn of the points in each bin

    def __add__(self, other: SegmentationCounts) -> SegmentationCounts:
        if self.bins_m != other.bins_m:
            raise ValueError("counts with different range bins do not add")
        return SegmentationCounts(
            self.bins_m, self.total + other.total, self.by_range + other.by_range
        )

    def scores(self) -> dict:
        """``class_scores`` in all (with the counts) and a row per range bin."""
        tp, fp, fn = (int(v) for v in self.total)
        rows = []
        for (lo, hi), c in zip(
            zip(self.bins_m[:-1], self.bins_m[1:], strict=True), self.by_range, strict=True
        ):
            rows.append({"lo": lo, "hi": hi, "points": int(c[0] + c[2])} | class_scores(*c))
        return class_scores(tp, fp, fn) | {"tp": tp, "fp": fp, "fn": fn, "by_range": rows}


def segmentation_counts(
    predicted: NDArray[np.bool_],
    truth: NDArray[np.bool_],
    range_m: Array,
    bins_m: tuple[float, ...] = RANGE_BINS_M,
) -> SegmentationCounts:
    """Counts of one class: ``predicted`` and ``truth`` (N,) masks, ``range_m`` (N,) [m] each
    point's horizontal range from the sensor (bins ``[lo, hi)``)."""
    pred, true = np.asarray(predicted, bool), np.asarray(truth, bool)
    r = np.asarray(range_m, np.float64)
    if not (pred.shape == true.shape == r.shape):
        raise ValueError(f"shapes differ: predicted {pred.shape}, truth {true.shape}, {r.shape}")
    kinds = np.stack([pred & true, pred & ~true, ~pred & true], axis=1).astype(np.int64)
    b = np.searchsorted(np.asarray(bins_m), r, side="right") - 1
    inside = (b >= 0) & (b < len(bins_m) - 1)
    by = np.zeros((len(bins_m) - 1, 3), np.int64)
    np.add.at(by, b[inside], kinds[inside])
    return SegmentationCounts(tuple(float(v) for v in bins_m), kinds.sum(axis=0), by)


def ground_counts(
    ground: NDArray[np.bool_],
    labels: NDArray[np.uint32],
    range_m: Array,
    bins_m: tuple[float, ...] = RANGE_BINS_M,
) -> SegmentationCounts:
    """The ground class: ``ground`` (N,) the method's mask, ``labels`` (N,) the truth's."""
    return segmentation_counts(ground, np.asarray(labels) == GROUND_LABEL, range_m, bins_m)


def rock_point_counts(
    rock: NDArray[np.bool_],
    labels: NDArray[np.uint32],
    range_m: Array,
    bins_m: tuple[float, ...] = RANGE_BINS_M,
) -> SegmentationCounts:
    """The rock class (every rock's points together): ``rock`` (N,) the method's mask."""
    return segmentation_counts(rock, np.asarray(labels) != GROUND_LABEL, range_m, bins_m)


def instances_from_supports(supports: list[NDArray[np.int64]], n: int) -> NDArray[np.int64]:
    """(n,) predicted instance of each point: the index of the support (a detection's point
    indices) holding it, -1 for none (a point in two supports goes to the later)."""
    out = np.full(n, -1, np.int64)
    for k, idx in enumerate(supports):
        out[np.asarray(idx, np.int64)] = k
    return out


@dataclass(frozen=True, slots=True)
class InstanceCounts:
    """Rock instances: the true ones (rocks with a return), the predicted ones, the matches."""

    true: int
    predicted: int
    matched: int

    def __add__(self, other: InstanceCounts) -> InstanceCounts:
        return InstanceCounts(
            self.true + other.true, self.predicted + other.predicted, self.matched + other.matched
        )

    def scores(self) -> dict:
        return {
            "recall": _ratio(self.matched, self.true),
            "precision": _ratio(self.matched, self.predicted),
            "true": self.true,
            "predicted": self.predicted,
            "matched": self.matched,
        }


def instance_counts(
    predicted: NDArray[np.int64], labels: NDArray[np.uint32], iou: float = INSTANCE_IOU
) -> InstanceCounts:
    """Match predicted instances (N,) (-1: none) to the true rocks of ``labels`` (N,) at point
    IoU > ``iou`` (0.5 and above: unique, module doc)."""
    pred = np.asarray(predicted, np.int64)
    lab = np.asarray(labels).astype(np.int64)
    if pred.shape != lab.shape:
        raise ValueError(f"shapes differ: predicted {pred.shape}, labels {lab.shape}")
    true_ids, true_n = np.unique(lab[lab != GROUND_LABEL], return_counts=True)
    pred_ids, pred_n = np.unique(pred[pred >= 0], return_counts=True)
    both = (pred >= 0) & (lab != GROUND_LABEL)
    pairs, inter = np.unique(np.stack([pred[both], lab[both]], axis=1), axis=0, return_counts=True)
    matched = set()
    for (p, t), n_pt in zip(pairs, inter, strict=True):
        union = pred_n[np.searchsorted(pred_ids, p)] + true_n[np.searchsorted(true_ids, t)] - n_pt
        if n_pt / union > iou:
            matched.add((int(p), int(t)))
    return InstanceCounts(len(true_ids), len(pred_ids), len(matched))


def _bin_rows(values: NDArray, found: NDArray[np.bool_], err: Array, edges: tuple) -> list[dict]:
    rows = []
    for lo, hi in zip(edges, (*edges[1:], math.inf), strict=True):
        sel = (values >= lo) & (values < hi)
        e = err[sel & found]
        rows.append(
            {
                "lo": lo,
                "hi": None if math.isinf(hi) else hi,
                "rocks": int(sel.sum()),
                "recall": _ratio(int((sel & found).sum()), int(sel.sum())),
                "centre_error_median_m": float(np.median(e)) if len(e) else None,
            }
        )
    return rows


def nees_band(n: int, dof: int = 2, p: float = 0.95) -> tuple[float, float] | None:
    """The two-sided ``p`` band of the mean of ``n`` NEES values of ``dof`` dof when the
    covariances are right: chi^2(n dof) / n quantiles (Bar-Shalom, Li & Kirubarajan 2001,
    "Estimation with Applications to Tracking and Navigation", Sec. 5.4.2)."""
    if n <= 0:
        return None
    from scipy.stats import chi2

    lo, hi = chi2.ppf([(1 - p) / 2, (1 + p) / 2], n * dof) / n
    return float(lo), float(hi)


def detection_summary(scores: list[ScanTruth], max_range_m: float = 80.0) -> dict:
    """Rock detection over every rock that returned a point (any size, within ``max_range_m``
    [m], the range ``score_scan`` scored): ``evaluation.summarise``'s recall, precision,
    centre error and tables by range and size, plus ``by_returns`` (recall per
    ``RETURN_BINS`` row), ``recall_min_returns`` (recall of the rocks with at least 5, 10 and
    20 returns) and the NEES of the matched detections' reported covariance (mean, its 95 %
    band, the share under chi^2_2 0.95, and the mean inside chi^2_2 0.999: the gate's region,
    where a filter uses the covariance, 2 when it is right there)."""
    out = summarise(scores, Population(min_diameter_m=0.0, max_range_m=max_range_m, min_returns=1))
    cat = {
        f: np.concatenate([getattr(s, f) for s in scores]) if scores else np.zeros(0)
        for f in (
            "rock_returns",
            "rock_found",
            "rock_error_m",
            "det_range_m",
            "det_nees",
            "det_matched",
        )
    }
    returns = cat["rock_returns"].astype(np.int64)
    out["by_returns"] = _bin_rows(
        returns, cat["rock_found"].astype(bool), cat["rock_error_m"], RETURN_BINS
    )
    found = cat["rock_found"].astype(bool)
    out["recall_min_returns"] = {
        str(k): _ratio(int((found & (returns >= k)).sum()), int((returns >= k).sum()))
        for k in RETURN_BINS[1:]
    }
    nees = cat["det_nees"][cat["det_matched"].astype(bool)]
    nees = nees[np.isfinite(nees)]
    out["nees_n"] = int(len(nees))
    out["nees_band95"] = nees_band(len(nees))
    out["nees_within_chi2_95"] = float(np.mean(nees <= CHI2_2DOF_95)) if len(nees) else None
    gated = nees[nees < CHI2_2DOF_999]
    out["nees_mean_in_gate"] = float(np.mean(gated)) if len(gated) else None
    out["nees_by_range"] = nees_by_range(
        cat["det_range_m"], cat["det_nees"], cat["det_matched"].astype(bool), max_range_m
    )
    return out


def nees_by_range(
    range_m: Array, nees: Array, matched: NDArray[np.bool_], max_range_m: float = 80.0
) -> list[dict]:
    """Per ``RANGE_BINS_M`` row (up to ``max_range_m``) of the detections' ranges ``range_m``:
    the number of ``matched`` ones, their mean NEES inside chi^2_2 0.999 (the gate's region; 2
    when the covariance is right there) and the share beyond it (0.001 when the errors are
    Gaussian: an outlier that passes a filter's gate once its own uncertainty is added pulls an
    estimate the reported covariance does not allow for)."""
    rng = np.asarray(range_m, dtype=np.float64)
    nees = np.asarray(nees, dtype=np.float64)
    ok = np.asarray(matched, dtype=bool) & np.isfinite(nees)
    rows = []
    for lo, hi in zip(RANGE_BINS_M[:-1], RANGE_BINS_M[1:], strict=True):
        if lo >= max_range_m:
            break
        x = nees[ok & (rng >= lo) & (rng < hi)]
        inside = x[x < CHI2_2DOF_999]
        rows.append(
            {
                "lo": lo,
                "hi": hi,
                "detections": int(len(x)),
                "nees_mean_in_gate": float(np.mean(inside)) if len(inside) else None,
                "beyond_gate": float(np.mean(x >= CHI2_2DOF_999)) if len(x) else None,
            }
        )
    return rows


@dataclass
class MethodScores:
    """What one method scored over a dataset's scans: counts to pool, per-scan rows, times."""

    kind: str  # ground | rocks
    ground: SegmentationCounts | None = None
    rock_points: SegmentationCounts | None = None
    instances: InstanceCounts | None = None
    detections: list[ScanTruth] = field(default_factory=list)
    times_ms: list[float] = field(default_factory=list)
    per_scan: list[dict] = field(default_factory=list)

    def summary(self) -> dict:
        """The pooled figures: ground (or rock points, instances and detections) and time."""
        t = np.asarray(self.times_ms)
        out: dict = {
            "kind": self.kind,
            "scans": len(self.times_ms),
            "time_ms_median": float(np.median(t)) if len(t) else None,
            "time_ms_mean": float(np.mean(t)) if len(t) else None,
        }
        if self.ground is not None:
            out["ground"] = self.ground.scores()
        if self.rock_points is not None:
            out["rock_points"] = self.rock_points.scores()
        if self.instances is not None:
            out["instances"] = self.instances.scores()
        if self.kind == "rocks":
            out["detection"] = detection_summary(self.detections)
        return out
