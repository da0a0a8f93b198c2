"""Euclidean clustering of the non-ground returns: the simple published rock baseline.

Rusu (2010), "Semantic 3D Object Maps for Everyday Manipulation in Human Living Environments",
KI - Kuenstliche Intelligenz 24(4), Sec. 3 and PCL's ``EuclideanClusterExtraction``: two
returns belong to one cluster when a chain of returns links them with every gap below a fixed
``tolerance_m``; clusters of ``min_points`` .. ``max_points`` returns are objects. Here each
object is reported as a rock at the centroid of its returns, with the centroid's covariance
(the returns' horizontal scatter over their number, plus a floor): no sphere fit, no range
adaptive gap, so it shows what the extractor of ``landmarks.py`` adds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .landmarks import Detection

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class EuclideanParams:
    tolerance_m: float = 0.5  # the largest gap inside a cluster
    min_points: int = 5
    max_points: int = 100_000
    floor_m: float = 0.05  # centroid covariance floor (1 sigma)


def euclidean_clusters(points: Array, tolerance_m: float) -> NDArray[np.intp]:
    """(N,) cluster id of each of ``points`` (N, 3) [m]: connected components of the graph
    joining the pairs closer than ``tolerance_m`` (a k-d tree's pairs; same input, same ids)."""
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    n = len(pts)
    if n == 0:
        return np.zeros(0, np.intp)
    pairs = cKDTree(pts).query_pairs(tolerance_m, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1].astype(np.intp)


def detect_euclidean(
    points_level: Array, ground: NDArray[np.bool_], params: EuclideanParams | None = None
) -> list[Detection]:
    """Rocks as the Euclidean clusters of the returns not in ``ground`` (N,), ``points_level``
    (N, 3) [m] in the level frame (sensor at the origin); each at its returns' centroid."""
    p = params or EuclideanParams()
    pts = np.asarray(points_level, np.float64).reshape(-1, 3)
    keep = np.flatnonzero(~np.asarray(ground, bool))
    ids = euclidean_clusters(pts[keep], p.tolerance_m)
    order = np.argsort(ids, kind="stable")
    bounds = np.flatnonzero(np.diff(ids[order])) + 1
    out = []
    for members in np.split(order, bounds) if len(order) else []:
        if not p.min_points <= len(members) <= p.max_points:
            continue
        sel = keep[members]
        P = pts[sel]
        c = P.mean(axis=0)
        spread = np.cov(P[:, :2].T) if len(P) > 1 else np.zeros((2, 2))
        cov = spread / len(P) + np.eye(2) * p.floor_m**2
        extent = float(np.ptp(P[:, :2], axis=0).max())
        rms = float(np.sqrt(np.mean(np.sum((P - c) ** 2, axis=1))))
        out.append(Detection(c, 0.5 * extent, len(P), rms, cov, sel.astype(np.int64)))
    return out
