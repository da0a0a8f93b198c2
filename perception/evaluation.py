"""Detections against ground truth: matching, precision/recall by range and size, centre error.

Matching is one-to-one and greedy by horizontal distance (closest pairs first) with a gate of
``max(gate_m, true radius)`` between the detected and the true centre. A rock is in the scored
population when its diameter >= 0.3 m, its horizontal range <= 40 m and it received >= 20
returns; precision counts the detections within the same range.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.geometry import invert, transform_points
from roverslam.datasets.records import GROUND_LABEL, Landmark

from .landmarks import Detection

Array = NDArray[np.float64]
RANGE_BINS_M = (0.0, 10.0, 20.0, 30.0, 40.0, 60.0, 80.0)
SIZE_BINS_M = (0.3, 0.5, 0.75, 1.0, 1.5, 2.5)


def observation_ids(
    supports: list[NDArray[np.int64]], labels: NDArray[np.uint32]
) -> tuple[int | None, ...]:
    """The truth stream's id of each extracted observation: the majority label of the scan
    points it was fitted to (``extract_observations``' supports), None when most are ground
    (clutter: a terrain patch taken for a rock)."""
    out: list[int | None] = []
    for idx in supports:
        vals, counts = np.unique(np.asarray(labels)[idx], return_counts=True)
        major = int(vals[np.argmax(counts)]) if len(vals) else GROUND_LABEL
        out.append(None if major == GROUND_LABEL else major)
    return tuple(out)


@dataclass(frozen=True, slots=True)
class Population:
    min_diameter_m: float = 0.3
    max_range_m: float = 40.0
    min_returns: int = 20


@dataclass
class ScanTruth:
    """Per true rock near one scan, and per detection: what the metrics need (level frame)."""

    rock_range_m: Array  # (K,)
    rock_diameter_m: Array  # (K,)
    rock_returns: NDArray[np.int64]  # (K,)
    rock_found: NDArray[np.bool_]  # (K,)
    rock_error_m: Array  # (K,) horizontal centre error, nan where not found
    det_range_m: Array  # (D,)
    det_matched: NDArray[np.bool_]  # (D,)
    det_nees: Array  # (D,) e^T cov^-1 e of the horizontal centre error, nan where unmatched
    # (K,) [m] the found centre's range from the LIDAR less the true centre's (its signed
    # error along the line of sight), nan where not found
    rock_range_error_m: Array = field(default_factory=lambda: np.zeros(0))


def match(
    det_xy: Array, true_xy: Array, true_radius: Array, gate_m: float = 0.5
) -> NDArray[np.intp]:
    """(D,) index of the true rock each detection matches, -1 for none (one-to-one, greedy)."""
    out = np.full(len(det_xy), -1, dtype=np.intp)
    if len(det_xy) == 0 or len(true_xy) == 0:
        return out
    d = np.linalg.norm(det_xy[:, None, :] - true_xy[None, :, :], axis=2)
    ok = d <= np.maximum(gate_m, true_radius)[None, :]
    i, j = np.nonzero(ok)
    taken = np.zeros(len(true_xy), dtype=bool)
    for k in np.argsort(d[i, j], kind="stable"):
        if out[i[k]] < 0 and not taken[j[k]]:
            out[i[k]] = j[k]
            taken[j[k]] = True
    return out


def score_scan(
    dets: list[Detection],
    labels: NDArray[np.uint32],
    rocks: tuple[Landmark, ...],
    T_world_lidar: Array,
    T_level_lidar: Array,
    max_range_m: float = 80.0,
) -> ScanTruth:
    """Match one scan's detections to the true rocks within ``max_range_m`` of the LIDAR;
    ``labels`` are the truth's per-point labels of the scan."""
    ids = np.array([r.id for r in rocks], dtype=np.int64)
    centres = np.array([r.centre for r in rocks]).reshape(-1, 3)
    c_lidar = transform_points(invert(T_world_lidar), centres)
    c_level = c_lidar @ np.asarray(T_level_lidar)[:3, :3].T
    rng_m = np.hypot(c_level[:, 0], c_level[:, 1])
    near = rng_m <= max_range_m
    ids, c_level, rng_m = ids[near], c_level[near], rng_m[near]
    radius = np.array([r.radius for r in rocks])[near]
    counts = np.bincount(np.asarray(labels).astype(np.int64), minlength=int(ids.max(initial=0)) + 1)
    det_xy = np.array([d.centre[:2] for d in dets]).reshape(-1, 2)
    m = match(det_xy, c_level[:, :2], radius)
    found = np.zeros(len(ids), dtype=bool)
    err = np.full(len(ids), np.nan)
    found[m[m >= 0]] = True
    err[m[m >= 0]] = np.linalg.norm(det_xy[m >= 0] - c_level[m[m >= 0], :2], axis=1)
    rerr = np.full(len(ids), np.nan)
    rerr[m[m >= 0]] = np.hypot(det_xy[m >= 0, 0], det_xy[m >= 0, 1]) - rng_m[m[m >= 0]]
    nees = np.full(len(dets), np.nan)
    for i in np.flatnonzero(m >= 0):
        e = det_xy[i] - c_level[m[i], :2]
        nees[i] = float(e @ np.linalg.solve(dets[i].cov_xy, e))
    return ScanTruth(
        rng_m,
        2 * radius,
        counts[ids],
        found,
        err,
        np.hypot(det_xy[:, 0], det_xy[:, 1]),
        m >= 0,
        nees,
        rerr,
    )


def _ratio(num: int, den: int) -> float | None:
    return num / den if den else None


def summarise(scores: list[ScanTruth], pop: Population | None = None) -> dict:
    """Recall, precision and centre error over the population (``Population``), and tables by
    range and by rock size."""
    pop = pop or Population()
    cat = {
        f: np.concatenate([getattr(s, f) for s in scores]) if scores else np.zeros(0)
        for f in ScanTruth.__dataclass_fields__
    }
    in_pop = (
        (cat["rock_diameter_m"] >= pop.min_diameter_m)
        & (cat["rock_range_m"] <= pop.max_range_m)
        & (cat["rock_returns"] >= pop.min_returns)
    )
    dets_in = cat["det_range_m"] <= pop.max_range_m
    found = cat["rock_found"].astype(bool)
    err = cat["rock_error_m"][in_pop & found]
    seen = cat["rock_returns"] >= pop.min_returns
    any_return = cat["rock_returns"] >= 1
    big = cat["rock_diameter_m"] >= pop.min_diameter_m
    near = cat["rock_range_m"] <= pop.max_range_m
    matched = cat["det_matched"].astype(bool)
    nees = cat["det_nees"][dets_in & matched]

    return {
        "recall": _ratio(int((in_pop & found).sum()), int(in_pop.sum())),
        "precision": _ratio(
            int((dets_in & cat["det_matched"].astype(bool)).sum()), int(dets_in.sum())
        ),
        "centre_error_median_m": float(np.median(err)) if len(err) else None,
        "centre_error_p95_m": float(np.percentile(err, 95)) if len(err) else None,
        # consistency of the covariances: 2 on average if they are right (chi-square, 2 dof)
        "nees_mean": float(np.mean(nees)) if len(nees) else None,
        "population": {
            "min_diameter_m": pop.min_diameter_m,
            "max_range_m": pop.max_range_m,
            "min_returns": pop.min_returns,
            "rocks": int(in_pop.sum()),
            "detections": int(dets_in.sum()),
        },
        "by_range": _bin_rows(
            cat,
            cat["rock_range_m"],
            RANGE_BINS_M,
            big & seen,
            big & any_return,
            cat["det_range_m"],
            matched,
        ),
        "by_size": _bin_rows(
            cat,
            cat["rock_diameter_m"],
            SIZE_BINS_M,
            near & seen,
            near & any_return,
            None,
            matched,
        ),
    }


def _bin_rows(
    cat: dict[str, Array],
    values: Array,
    bins: tuple[float, ...],
    seen: NDArray[np.bool_],
    hit_any: NDArray[np.bool_],
    det_values: Array | None,
    matched: NDArray[np.bool_],
) -> list[dict]:
    """Rows per bin of ``values`` (the rocks' ``cat`` fields concatenated over the scans):
    recall of the rocks in ``seen`` (those passing the cut with >= min_returns returns, the
    population's rule) and of those in ``hit_any`` (passing it with any return); with
    ``det_values``, the detections per bin and their precision (``matched`` detections)."""
    found = cat["rock_found"].astype(bool)
    rows = []
    for lo, hi in zip(bins[:-1], bins[1:], strict=True):
        inbin = (values >= lo) & (values < hi)
        sel, hit = inbin & seen, inbin & hit_any
        e = cat["rock_error_m"][sel & found]
        rerr = cat["rock_range_error_m"]
        rerr = rerr[sel & found] if len(rerr) else rerr  # none where a caller gave no such field
        rerr = rerr[np.isfinite(rerr)]
        row = {
            "lo": lo,
            "hi": hi,
            "rocks": int(sel.sum()),
            "recall": _ratio(int((sel & found).sum()), int(sel.sum())),
            "rocks_any_return": int(hit.sum()),
            "recall_any_return": _ratio(int((hit & found).sum()), int(hit.sum())),
            "centre_error_median_m": float(np.median(e)) if len(e) else None,
            # the mean signed range error and its standard error: a bias of the centres
            "range_error_mean_m": float(np.mean(rerr)) if len(rerr) else None,
            "range_error_se_m": float(np.std(rerr) / np.sqrt(len(rerr))) if len(rerr) > 1 else None,
        }
        if det_values is not None:
            ds = (det_values >= lo) & (det_values < hi)
            row["detections"] = int(ds.sum())
            row["precision"] = _ratio(int((ds & matched).sum()), int(ds.sum()))
        rows.append(row)
    return rows


def population_errors(scores: list[ScanTruth], pop: Population | None = None) -> Array:
    """(M,) [m] horizontal centre errors of the population's detected rocks, all scans."""
    pop = pop or Population()
    out = []
    for s in scores:
        sel = (
            (s.rock_diameter_m >= pop.min_diameter_m)
            & (s.rock_range_m <= pop.max_range_m)
            & (s.rock_returns >= pop.min_returns)
            & s.rock_found
        )
        out.append(s.rock_error_m[sel])
    return np.concatenate(out) if out else np.zeros(0)


COVERAGE_RANGE_BINS_M = (0.0, 10.0, 20.0, 40.0, 80.0)
COVERAGE_SIZE_BINS_M = (0.0, 0.4, 0.6, 0.8, 1.0, 1.5, 2.5)


def extraction_coverage(
    ideal_ranges_m: list[Array],
    ideal_ids: list[tuple[int | None, ...]],
    extracted_ids: list[tuple[int | None, ...]],
    diameter_m: dict[int, float],
    near_m: float = 20.0,
    min_diameter_m: float = 0.4,
) -> dict:
    """Extraction recall against the ideal sensor's visible rocks, over a whole traverse.

    Per frame, the rocks the ideal sensor sees (in range, in the field of view and reached by a
    ray: perception/ideal.py), with their ranges [m] from the base, against the true ids of the
    extracted observations (the truth stream's, by majority point label). A visible rock is
    recalled in a frame when some extracted observation of that frame is of it. Rows by range
    (``COVERAGE_RANGE_BINS_M``) and by diameter (within ``near_m``); ``recall_near_big``: rocks
    of at least ``min_diameter_m`` within ``near_m``; ``clutter``: extracted observations of no
    rock; ``outside_ideal``: extracted observations of rocks the ideal sensor did not list.
    """
    r, d, hit = [], [], []
    clutter = outside = 0
    for rng_m, ids, ext in zip(ideal_ranges_m, ideal_ids, extracted_ids, strict=True):
        got = {i for i in ext if i is not None}
        clutter += sum(1 for i in ext if i is None)
        outside += len(got - set(ids))
        for rr, i in zip(rng_m, ids, strict=True):
            r.append(float(rr))
            d.append(diameter_m.get(int(i), float("nan")) if i is not None else float("nan"))
            hit.append(i in got)
    r_a, d_a, h_a = np.array(r), np.array(d), np.array(hit, dtype=bool)

    def rows(values: Array, bins: tuple[float, ...], cut: NDArray[np.bool_]) -> list[dict]:
        out = []
        for lo, hi in zip(bins[:-1], bins[1:], strict=True):
            sel = cut & (values >= lo) & (values < hi)
            out.append(
                {
                    "lo": lo,
                    "hi": hi,
                    "visible": int(sel.sum()),
                    "extracted": int((sel & h_a).sum()),
                    "recall": _ratio(int((sel & h_a).sum()), int(sel.sum())),
                }
            )
        return out

    everything = np.ones(len(r_a), dtype=bool)
    near_big = (r_a < near_m) & (d_a >= min_diameter_m)
    return {
        "frames": len(ideal_ids),
        "visible": int(len(r_a)),
        "extracted_of_visible": int(h_a.sum()),
        "recall": _ratio(int(h_a.sum()), int(len(r_a))),
        "recall_near_big": _ratio(int((near_big & h_a).sum()), int(near_big.sum())),
        "near_m": near_m,
        "min_diameter_m": min_diameter_m,
        "clutter": int(clutter),
        "outside_ideal": int(outside),
        "by_range": rows(r_a, COVERAGE_RANGE_BINS_M, everything),
        "by_size": rows(d_a, COVERAGE_SIZE_BINS_M, r_a < near_m),
    }


def dataset_coverage(dataset, near_m: float = 20.0, min_diameter_m: float = 0.4) -> dict:
    """``extraction_coverage`` of a dataset's stored observations (sensor stream) against its
    truth stream (``Dataset.frame_truth``: ideal and extracted observation ids)."""
    ranges, ideal, ext = [], [], []
    for i in range(len(dataset)):
        f, tr = dataset[i], dataset.frame_truth(i)
        ranges.append(np.array([z.range for z in f.ideal_observations]))
        ideal.append(tuple(tr.ideal_observation_ids))
        ext.append(tuple(tr.observation_ids))
    diam = {int(r.id): 2.0 * float(r.radius) for r in dataset.landmarks}
    return extraction_coverage(ranges, ideal, ext, diam, near_m, min_diameter_m)
