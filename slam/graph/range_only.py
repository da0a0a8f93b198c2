"""Range-only SLAM on the CMU Plaza sets (``run_range_only``), after GTSAM's
``RangeISAMExample_plaza2.cpp``: a problem of its own, as GTSAM keeps it apart from planar
landmark SLAM (landmark.py)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import L, X
from numpy.typing import NDArray

from ..estimate import Array, Estimate, EstimationError
from .common import Solver, _isam2, _pose, _q

RANGE_ODOMETRY_SIGMAS = np.array([0.05, 0.01, 0.2])  # per odometry row: x, y [m], heading [rad]
RANGE_SIGMA_M = 100.0  # and a Tukey loss at 15 sigma (both as RangeISAMExample_plaza2.cpp)
RANGE_TUKEY = 15.0


def run_range_only(
    odometry: Array,
    ranges: Array,
    beacon_ids: NDArray[np.int64],
    start: Array,
    *,
    solver: Solver = "isam2",
    min_ranges: int = 150,
    ranges_per_update: int = 25,
    seed: int = 0,
    range_sigma_m: float = RANGE_SIGMA_M,
    odometry_sigmas: Array = RANGE_ODOMETRY_SIGMAS,
    range_tukey: float = RANGE_TUKEY,
    beacon_grid_m: float | None = None,
) -> Estimate:
    """Range-only SLAM with iSAM2 after GTSAM's ``RangeISAMExample_plaza2.cpp`` (Kaess et al.
    2012 on the Plaza data of Djugash et al. 2006): pose X(i) after odometry row i (a
    BetweenFactorPose2 of (distance, 0, heading increment), sigmas RANGE_ODOMETRY_SIGMAS), a
    RangeFactor2D from X(i) to beacon L(id) for each range stamped up to row i's time (Tukey
    loss at ``range_tukey`` sigma), a tight prior at ``start``. The beacons start at seeded
    N(0, 1 m) points about the frame's origin (the example's initialisation); the first
    ``min_ranges`` ranges are solved by batch LM, then iSAM2 updates once ``ranges_per_update``
    more have come. With ``beacon_grid_m`` each beacon starts instead at the best cell of a
    grid of that pitch (``_grid_start``): with a range sigma of metres rather than the
    example's 100 m, a beacon started tens of metres from where it is has every range beyond
    Tukey's cut-off (no weight: an indeterminate system), and a bootstrap on ranges from a
    short stretch of path can settle a beacon on its mirror side. ``solver="lm"`` then
    polishes the whole graph by LM from iSAM2's solution. ``range_sigma_m``,
    ``odometry_sigmas`` (distance, lateral [m], heading [rad] per row) and ``range_tukey``
    default to the example's values.

    ``odometry`` (N, 3) rows (t, distance, heading increment); ``ranges`` (K, 2) rows (t,
    range) sorted by time, ``beacon_ids`` (K,) the beacon of each (sensor data: the radio's
    id). Returns the N + 1 poses and the beacons in increasing id order (``notes["beacons"]``).
    """
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    odo_model, range_model = _noise_models(odometry_sigmas, range_sigma_m, range_tukey)
    ids = sorted({int(b) for b in beacon_ids})
    graph, values, full = _initial_graph(start, ids, rng)
    loop = _RangeLoop(
        odometry,
        ranges,
        beacon_ids,
        odo_model,
        range_model,
        min_ranges,
        ranges_per_update,
        start,
        beacon_grid_m,
        (range_sigma_m, range_tukey),
    )
    result = _solve(loop, graph, values, full, solver)
    return _estimate(result, odometry, ids, solver, t0, range_sigma_m)


def _estimate(
    result: gtsam.Values,
    odometry: Array,
    ids: list[int],
    solver: Solver,
    t0: float,
    range_sigma_m: float,
) -> Estimate:
    """The N + 1 poses and the beacons (in ``ids`` order) of ``result``, the run timed from
    ``t0`` (``time.perf_counter``)."""
    N = len(odometry)
    poses = np.array([_q(result.atPose2(X(i))) for i in range(N + 1)])
    beacons = np.array([result.atPoint2(L(b)) for b in ids]).reshape(-1, 2)
    return Estimate(
        name=f"{solver}-range",
        times=np.r_[odometry[0, 0], odometry[:, 0]],
        poses=poses,
        landmark_xy=beacons,
        runtime_s=time.perf_counter() - t0,
        n_steps=N + 1,
        notes={"beacons": ids, "range_sigma_m": range_sigma_m},
    )


def _solve(
    loop: _RangeLoop,
    graph: gtsam.NonlinearFactorGraph,
    values: gtsam.Values,
    full: gtsam.NonlinearFactorGraph,
    solver: Solver,
) -> gtsam.Values:
    """iSAM2's incremental solution (``_range_only_loop``), polished by LM over ``full`` when
    ``solver`` is ``"lm"``; EstimationError when GTSAM finds the system indeterminate."""
    try:
        result = _range_only_loop(loop, graph, values, full)
        if solver == "lm":
            result = gtsam.LevenbergMarquardtOptimizer(full, result).optimize()
    except RuntimeError as e:
        raise EstimationError(f"range-only graph: indeterminate system ({e})") from e
    return result


def _noise_models(
    odometry_sigmas: Array, range_sigma_m: float, range_tukey: float
) -> tuple[gtsam.noiseModel.Base, gtsam.noiseModel.Base]:
    """The odometry model (diagonal, ``odometry_sigmas``) and the range model (isotropic
    ``range_sigma_m`` [m] under a Tukey loss at ``range_tukey`` sigma), as
    ``RangeISAMExample_plaza2.cpp``."""
    odo_model = gtsam.noiseModel.Diagonal.Sigmas(np.asarray(odometry_sigmas, dtype=float))
    gauss = gtsam.noiseModel.Isotropic.Sigma(1, range_sigma_m)
    range_model = gtsam.noiseModel.Robust.Create(
        gtsam.noiseModel.mEstimator.Tukey.Create(range_tukey), gauss
    )
    return odo_model, range_model


def _initial_graph(
    start: Array, ids: list[int], rng: np.random.Generator
) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values, gtsam.NonlinearFactorGraph]:
    """The graph with its tight prior on X(0) at ``start``, the values (X(0) and each beacon
    L(id) at an N(0, 1 m) draw from ``rng``, in ``ids`` order) and a copy of the graph that
    collects every factor (for the final LM)."""
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    prior = gtsam.noiseModel.Diagonal.Sigmas(np.array([1e-3, 1e-3, 1e-4]))
    graph.add(gtsam.PriorFactorPose2(X(0), _pose(start), prior))
    values.insert(X(0), _pose(start))
    for b in ids:
        values.insert(L(b), gtsam.Point2(*rng.normal(0.0, 1.0, 2)))
    full = gtsam.NonlinearFactorGraph()
    full.push_back(graph)
    return graph, values, full


def _grid_start(
    graph: gtsam.NonlinearFactorGraph,
    values: gtsam.Values,
    pitch_m: float,
    sigma_m: float,
    tukey: float,
) -> None:
    """Each beacon's start in ``values`` replaced by the cell of a ``pitch_m`` grid with the
    least robust range cost over the graph's ranges, taken from the poses in ``values`` (dead
    reckoning at the bootstrap): a global search per beacon, as the voting over candidate
    positions of Olson, Leonard & Teller (2006, "Robust range-only beacon localization", IEEE
    J. Oceanic Eng.), so that LM starts in the right basin rather than from the example's
    N(0, 1 m) points. The grid spans the poses' box widened by the longest range; a beacon
    first ranged after the bootstrap keeps its start."""
    rows: dict[int, list[tuple[float, float, float]]] = {}
    for n in range(graph.size()):
        f = graph.at(n)
        if isinstance(f, gtsam.RangeFactor2D):
            kx, kl = f.keys()
            p = values.atPose2(kx)
            rows.setdefault(kl, []).append((p.x(), p.y(), f.measured()))
    for kl, r in rows.items():
        a = np.asarray(r)
        reach = a[:, 2].max() + pitch_m
        xs = np.arange(a[:, 0].min() - reach, a[:, 0].max() + reach, pitch_m)
        ys = np.arange(a[:, 1].min() - reach, a[:, 1].max() + reach, pitch_m)
        gx, gy = np.meshgrid(xs, ys)
        cell = np.column_stack([gx.ravel(), gy.ravel()])
        cost = np.zeros(len(cell))
        for x, y, rho in a:  # one range at a time: (cells,) memory, not (cells, ranges)
            u = np.minimum(np.abs(np.hypot(cell[:, 0] - x, cell[:, 1] - y) - rho) / sigma_m, tukey)
            cost += 1.0 - (1.0 - (u / tukey) ** 2) ** 3  # Tukey's loss / (c^2 / 6)
        values.update(kl, gtsam.Point2(*cell[int(np.argmin(cost))]))


@dataclass(frozen=True)
class _RangeLoop:
    """What ``run_range_only``'s incremental loop reads, as ``run_range_only`` names it."""

    odometry: Array  # (N, 3) rows (t [s], distance [m], heading increment [rad])
    ranges: Array  # (K, 2) rows (t [s], range [m]), sorted by time
    beacon_ids: NDArray[np.int64]  # (K,) the beacon of each range
    odo_model: gtsam.noiseModel.Base  # of each odometry row's BetweenFactorPose2
    range_model: gtsam.noiseModel.Base  # of each RangeFactor2D (robust: Tukey)
    min_ranges: int  # ranges solved by batch LM before iSAM2 starts
    per: int  # ranges_per_update
    start: Array  # (3,) the first pose (x, y [m], heading [rad])
    grid_m: float | None  # beacon_grid_m: the grid start's pitch [m], None for none
    grid_noise: tuple[float, float]  # (range sigma [m], Tukey's cut-off [sigma])


def _range_only_loop(
    p: _RangeLoop,
    graph: gtsam.NonlinearFactorGraph,
    values: gtsam.Values,
    full: gtsam.NonlinearFactorGraph,
) -> gtsam.Values:
    """The incremental loop of ``run_range_only``: ``graph`` and ``values`` the factors and
    values not yet in iSAM2, every factor also added to ``full``; returns iSAM2's final
    estimate."""
    odometry, ranges, beacon_ids, per = p.odometry, p.ranges, p.beacon_ids, p.per
    isam, started = _isam2(), False
    last, k, since = _pose(p.start), 0, 0
    N = len(odometry)
    for i in range(1, N + 1):
        t, d, dpsi = odometry[i - 1]
        step = gtsam.Pose2(float(d), 0.0, float(dpsi))
        f = gtsam.BetweenFactorPose2(X(i - 1), X(i), step, p.odo_model)
        graph.add(f)
        full.add(f)
        last = last.compose(step)
        values.insert(X(i), last)
        while k < len(ranges) and ranges[k, 0] <= t:
            r = gtsam.RangeFactor2D(X(i), L(int(beacon_ids[k])), float(ranges[k, 1]), p.range_model)
            graph.add(r)
            full.add(r)
            k, since = k + 1, since + 1
        if (k > p.min_ranges and since > per) or i == N:
            if not started:  # batch LM over the first min_ranges ranges (the example's)
                if p.grid_m is not None:
                    _grid_start(graph, values, p.grid_m, *p.grid_noise)
                values = gtsam.LevenbergMarquardtOptimizer(graph, values).optimize()
                started = True
            isam.update(graph, values)
            last = isam.calculateEstimatePose2(X(i))
            graph, values, since = gtsam.NonlinearFactorGraph(), gtsam.Values(), 0
    return isam.calculateEstimate()
