"""Scoring helpers for the slam tests: truth ids against an estimate's ``associations``."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

import numpy as np
from roverslam.datasets.records import RangeBearing
from roverslam.slam.estimate import Epoch, Estimate


def truth_ids(ds, kind: str = "ideal") -> list[list[int | None]]:
    """The truth stream's ids, per epoch, aligned with ``epochs_from_frames(ds, kind)``."""
    t = [ds.frame_truth(i) for i in range(len(ds))]
    return [list(x.ideal_observation_ids if kind == "ideal" else x.observation_ids) for x in t]


def with_clutter(
    epochs: Sequence[Epoch], ids: Sequence[Sequence[int | None]], seed: int, per_epoch=(1, 2)
) -> tuple[list[Epoch], list[list[int | None]]]:
    """1-2 clutter detections per epoch at uniform range [2, 80] m and bearing, shuffled in."""
    rng = np.random.default_rng(seed)
    cov = np.diag([0.02**2, np.deg2rad(0.3) ** 2])
    out_e, out_i = [], []
    for e, i in zip(epochs, ids, strict=True):
        m = int(rng.integers(per_epoch[0], per_epoch[1] + 1))
        clutter = [
            RangeBearing(e.t, float(rng.uniform(2.0, 80.0)), float(rng.uniform(-np.pi, np.pi)), cov)
            for _ in range(m)
        ]
        obs, ii = [*e.observations, *clutter], [*i, *([None] * m)]
        p = rng.permutation(len(obs))
        out_e.append(Epoch(e.t, e.odometry, tuple(obs[j] for j in p)))
        out_i.append([ii[j] for j in p])
    return out_e, out_i


def landmark_sources(est: Estimate, ids: Sequence[Sequence[int | None]]) -> np.ndarray:
    """The true id most often associated with each map landmark (-1: clutter or never seen)."""
    votes: dict[int, Counter] = {}
    for a, i in zip(est.associations, ids, strict=True):
        for aj, ij in zip(a, i, strict=True):
            if aj >= 0:
                votes.setdefault(int(aj), Counter())[ij] += 1
    src = np.full(len(est.landmark_xy), -1, dtype=np.int64)
    for j, c in votes.items():
        best = c.most_common(1)[0][0]
        src[j] = -1 if best is None else int(best)
    return src


def precision_recall(est: Estimate, ids: Sequence[Sequence[int | None]]) -> tuple[float, float]:
    """Observation-level association precision and recall: an associated observation is right
    when its landmark's majority true id is its own; recall counts every true (non-clutter)
    observation."""
    src = landmark_sources(est, ids)
    tp = fp = fn = 0
    for a, i in zip(est.associations, ids, strict=True):
        for aj, ij in zip(a, i, strict=True):
            if aj >= 0:
                if ij is not None and src[aj] == ij:
                    tp += 1
                else:
                    fp += 1
            elif ij is not None:
                fn += 1
    return tp / max(tp + fp, 1), tp / max(tp + fn, 1)
