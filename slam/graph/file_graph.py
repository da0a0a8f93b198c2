"""The file's own graph (GTSAM's load2D) and its best known optimum: the Victoria Park
reference.

``roverslam.datasets.gtsam_data.PlanarGraph`` holds a GTSAM planar text file's factors as
``gtsam.load2D`` reads them; ``file_graph`` builds that graph (plus a tight prior on the first
pose, which load2D leaves out) and ``graph_error`` evaluates any trajectory on it, so that
estimates of different graphs (the paper's odometry model, the EKF) are compared on one cost.
``best_reference`` solves it by several strategies and keeps the lowest error: a single
incremental run can settle in a worse local minimum, and LM polishing a solution finds the
minimum of its basin only (``REFERENCE_STRATEGIES``).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import gtsam
import numpy as np
from gtsam.symbol_shorthand import L, X

from ..estimate import Array, Estimate, EstimationError
from ..motion import insert
from .common import Solver, _pose, _q

FILE_PRIOR_SIGMAS = np.array([1e-3, 1e-3, 1e-4])  # [m, m, rad] on the first pose, at the origin
TIE_REL = 1e-9  # best_reference: a later strategy must beat the best by this much (relative)
FINAL_REL_TOL = 1e-6  # iSAM2's final updates stop below this relative decrease of the error


def file_graph(
    g, prior_sigmas: Array = FILE_PRIOR_SIGMAS
) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """The graph ``gtsam.load2D`` reads from the file of ``g`` (a ``PlanarGraph``), keyed X(k)
    for the k-th pose of the chain and L(id) for the file's landmark ``id``, with a
    PriorFactorPose2 of ``prior_sigmas`` (x, y [m], theta [rad]) at the origin on X(0), and the
    values the file's odometry gives: poses composed from the origin, each landmark placed from
    the pose of its first measurement. Factors as GTSAM's ``dataset.cpp``: a BetweenFactorPose2
    per ODOMETRY line with its covariance (Pose2 tangent), a BearingRangeFactor2D per
    measurement with load2D's sigmas (``meas_gtsam_sigmas``)."""
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    graph.add(
        gtsam.PriorFactorPose2(
            X(0), gtsam.Pose2(), gtsam.noiseModel.Diagonal.Sigmas(np.asarray(prior_sigmas, float))
        )
    )
    for k, (d, C) in enumerate(zip(g.odometry, g.odometry_cov, strict=True)):
        model = gtsam.noiseModel.Gaussian.Covariance(np.asarray(C, float))
        graph.add(gtsam.BetweenFactorPose2(X(k), X(k + 1), _pose(d), model))
    for k, lid, (b, r), (sb, sr) in zip(
        g.meas_pose, g.meas_landmark, g.meas_bearing_range, g.meas_gtsam_sigmas, strict=True
    ):
        model = gtsam.noiseModel.Diagonal.Sigmas(np.array([sb, sr], dtype=float))
        graph.add(
            gtsam.BearingRangeFactor2D(
                X(int(k)), L(int(lid)), gtsam.Rot2.fromAngle(float(b)), float(r), model
            )
        )
    q = _compose_steps(g.odometry)
    for k in range(len(q)):
        values.insert(X(k), _pose(q[k]))
    for k, lid, (b, r) in zip(g.meas_pose, g.meas_landmark, g.meas_bearing_range, strict=True):
        if not values.exists(L(int(lid))):
            values.insert(L(int(lid)), gtsam.Point2(*insert(q[int(k)], np.array([r, b]))))
    return graph, values


def _compose_steps(steps: Array) -> Array:
    """(N + 1, 3) poses from the origin composing Pose2 steps (N, 3)."""
    q = np.zeros((len(steps) + 1, 3))
    p = gtsam.Pose2()
    for k, d in enumerate(steps):
        p = p.compose(_pose(d))
        q[k + 1] = _q(p)
    return q


def solve_landmarks(
    g, poses: Array, start: dict[int, Array] | None = None, iterations: int = 50
) -> dict[int, Array]:
    """Each file landmark's position (2,) [m] minimising its bearing-range factors of ``g``
    (load2D's sigmas) with the ``poses`` (N, 3) held: the landmarks are independent given the
    poses, so each is a two-parameter Gauss-Newton problem (step halved until its cost falls;
    stops when no landmark's cost falls). Starts from ``start`` (id -> (2,)) where given, else
    the mean of its measurements placed from their poses."""
    poses = np.asarray(poses, float)
    ids, lab = np.unique(g.meas_landmark, return_inverse=True)
    q = poses[g.meas_pose]
    b, r = g.meas_bearing_range[:, 0], g.meas_bearing_range[:, 1]
    w = 1.0 / g.meas_gtsam_sigmas  # (K, 2): bearing, range
    guess = np.column_stack([q[:, 0] + r * np.cos(q[:, 2] + b), q[:, 1] + r * np.sin(q[:, 2] + b)])
    M = len(ids)
    xy = np.zeros((M, 2))
    np.add.at(xy, lab, guess)
    xy /= np.bincount(lab, minlength=M)[:, None]
    if start:
        for j, i in enumerate(ids):
            if int(i) in start:
                xy[j] = start[int(i)]

    def residuals(p: Array) -> tuple[Array, Array]:
        d = p[lab] - q[:, :2]
        rho2 = np.maximum(np.sum(d * d, axis=1), 1e-12)
        e_b = (np.arctan2(d[:, 1], d[:, 0]) - q[:, 2] - b + np.pi) % (2 * np.pi) - np.pi
        e = np.column_stack([e_b * w[:, 0], (np.sqrt(rho2) - r) * w[:, 1]])
        J = np.empty((len(d), 2, 2))  # d(e)/d(landmark xy), whitened
        J[:, 0, 0], J[:, 0, 1] = -d[:, 1] / rho2, d[:, 0] / rho2
        J[:, 1] = d / np.sqrt(rho2)[:, None]
        J[:, 0] *= w[:, :1]
        J[:, 1] *= w[:, 1:]
        return e, J

    def costs(p: Array) -> Array:
        return np.bincount(lab, np.sum(residuals(p)[0] ** 2, axis=1), minlength=M)

    cost = costs(xy)
    for _ in range(iterations):
        e, J = residuals(xy)
        H = np.zeros((M, 2, 2))
        gr = np.zeros((M, 2))
        np.add.at(H, lab, np.swapaxes(J, 1, 2) @ J)
        np.add.at(gr, lab, np.einsum("kji,kj->ki", J, e))
        step = -np.linalg.solve(H + 1e-12 * np.eye(2), gr[..., None])[..., 0]
        improved = np.zeros(M, dtype=bool)
        alpha = np.ones(M)
        for _ in range(10):
            trial = xy + alpha[:, None] * step
            c = costs(trial)
            better = (c < cost) & ~improved
            xy[better], cost[better] = trial[better], c[better]
            improved |= better
            alpha[~improved] *= 0.5
        if not improved.any():
            break
    return {int(i): xy[j] for j, i in enumerate(ids)}


def _file_values(g, poses: Array, landmarks: dict[int, Array]) -> gtsam.Values:
    values = gtsam.Values()
    for k, p in enumerate(np.asarray(poses, float)):
        values.insert(X(k), _pose(p))
    for lid in np.unique(g.meas_landmark):
        values.insert(L(int(lid)), gtsam.Point2(*np.asarray(landmarks[int(lid)], float)))
    return values


def graph_error(
    g,
    poses: Array,
    landmarks: dict[int, Array] | None = None,
    *,
    prior_sigmas: Array = FILE_PRIOR_SIGMAS,
) -> float:
    """The total error (GTSAM's ``NonlinearFactorGraph.error``: half the sum of the factors'
    squared whitened residuals, dimensionless) of the ``poses`` (N, 3) [m, m, rad], the file's
    first pose at the origin, on the file's graph (``file_graph``). ``landmarks`` (file id ->
    (2,) [m]) are used as given; None re-solves them with the poses held (``solve_landmarks``),
    which scores any estimate by its trajectory alone: the lowest error those poses allow."""
    if len(poses) != len(g.pose_ids):
        raise ValueError(f"{len(poses)} poses for a graph of {len(g.pose_ids)}")
    graph, _ = file_graph(g, prior_sigmas)
    if landmarks is None:
        landmarks = solve_landmarks(g, poses)
    return float(graph.error(_file_values(g, poses, landmarks)))


@dataclass(frozen=True)
class IncrementalSetting:
    """One incremental iSAM2 run over the file in pose order (``isam2_file_graph``): an update
    every ``update_every`` poses, GTSAM's relinearisation threshold (Pose2/Point2 tangent
    units) and skip (a check every that many updates; GTSAM's defaults 0.1 and 10); then up to
    ``final_updates`` updates with no new factors and a forced relinearisation check (iSAM2
    iterated at the end, as batch Gauss-Newton would be), stopping once the graph's error
    falls by less than ``FINAL_REL_TOL`` of itself."""

    update_every: int = 1
    relinearize_threshold: float = 0.1
    relinearize_skip: int = 10
    final_updates: int = 0

    @property
    def name(self) -> str:
        final = f", final {self.final_updates}" if self.final_updates else ""
        return (
            f"isam2(every {self.update_every}, threshold {self.relinearize_threshold:g}, "
            f"skip {self.relinearize_skip}{final})"
        )


def isam2_file_graph(
    g, setting: IncrementalSetting = IncrementalSetting(), prior_sigmas: Array = FILE_PRIOR_SIGMAS
) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """Incremental iSAM2 (QR, as ``common._isam2``) over the file's graph in pose order: pose
    k + 1 initialised from the current estimate of pose k composed with the file's odometry, a
    landmark from its first measurement and its pose's current estimate; the factors of
    ``setting.update_every`` poses per update. Returns the full graph and iSAM2's estimate."""
    if setting.update_every < 1 or setting.relinearize_skip < 1:
        raise ValueError("update_every and relinearize_skip must be >= 1")
    full, _ = file_graph(g, prior_sigmas)
    params = gtsam.ISAM2Params()
    params.setFactorization("QR")
    params.setRelinearizeThreshold(setting.relinearize_threshold)
    params.relinearizeSkip = setting.relinearize_skip
    isam = gtsam.ISAM2(params)
    # factors of full in file order: the prior, N - 1 odometry lines, then K measurements
    N = len(g.pose_ids)
    by_pose = np.searchsorted(g.meas_pose, np.arange(N + 1))  # measurements sorted by pose
    if np.any(np.diff(g.meas_pose) < 0):
        raise ValueError("measurements must follow their pose (PlanarGraph order)")
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    known: set[int] = set()
    last = gtsam.Pose2()
    pending: list[int] = []
    for k in range(N):
        graph.add(full.at(0 if k == 0 else k))  # the prior, or odometry k-1 -> k
        p = last if k == 0 else last.compose(_pose(g.odometry[k - 1]))
        values.insert(X(k), p)
        pending.append(k)
        q = _q(p)
        for m in range(by_pose[k], by_pose[k + 1]):
            lid = int(g.meas_landmark[m])
            graph.add(full.at(N + m))
            if lid not in known:
                known.add(lid)
                b, r = g.meas_bearing_range[m]
                values.insert(L(lid), gtsam.Point2(*insert(q, np.array([r, b]))))
        last = p
        if len(pending) == setting.update_every or k == N - 1:
            isam.update(graph, values)
            last = isam.calculateEstimatePose2(X(k))
            graph, values, pending = gtsam.NonlinearFactorGraph(), gtsam.Values(), []
    estimate = isam.calculateEstimate()
    error = full.error(estimate)
    for _ in range(setting.final_updates):
        isam.update(gtsam.NonlinearFactorGraph(), gtsam.Values(), force_relinearize=True)
        estimate, before = isam.calculateEstimate(), error
        error = full.error(estimate)
        if before - error < FINAL_REL_TOL * before:
            break
    return full, estimate


def _polish(
    graph: gtsam.NonlinearFactorGraph, start: gtsam.Values, method: str, max_iterations: int
) -> gtsam.Values:
    if method == "lm":
        params = gtsam.LevenbergMarquardtParams()
        params.setLinearSolverType("MULTIFRONTAL_QR")
        params.setRelativeErrorTol(1e-9)
        params.setAbsoluteErrorTol(1e-9)
        params.setMaxIterations(max_iterations)
        return gtsam.LevenbergMarquardtOptimizer(graph, start, params).optimize()
    params = gtsam.DoglegParams()
    params.setLinearSolverType("MULTIFRONTAL_QR")
    params.setRelativeErrorTol(1e-9)
    params.setAbsoluteErrorTol(1e-9)
    params.setMaxIterations(max_iterations)
    return gtsam.DoglegOptimizer(graph, start, params).optimize()


# The reference's strategies (``best_reference``): the incremental runs, each then polished by
# LM and by Dogleg; GTSAM's defaults first
REFERENCE_STRATEGIES = (
    IncrementalSetting(1, 0.1, 10),
    IncrementalSetting(10, 0.1, 10),
    IncrementalSetting(1, 0.01, 1),
    IncrementalSetting(5, 0.1, 1),
)


@dataclass
class FileOptimum:
    """``best_reference``'s result: the lowest-error solution found, the strategy that found
    it, and every strategy's total error on the file's graph (``graph_error``'s units)."""

    poses: Array  # (N, 3) [m, m, rad], the file's first pose at the origin
    landmarks: dict[int, Array]  # file id -> (2,) [m]
    error: float
    strategy: str
    errors: dict[str, float]  # strategy -> total error
    runtimes_s: dict[str, float]  # strategy -> wall time [s] (a polish: its own time)


def best_reference(
    g,
    settings: Sequence[IncrementalSetting] = REFERENCE_STRATEGIES,
    starts: dict[str, Array] | None = None,
    *,
    prior_sigmas: Array = FILE_PRIOR_SIGMAS,
    max_iterations: int = 200,
) -> FileOptimum:
    """The lowest-error solution of the file's graph (``file_graph``) found by these
    strategies: each incremental setting (``isam2_file_graph``) as it ends, then batch LM and
    Dogleg started from it (``"<setting> + lm"``, ``"... + dogleg"``); LM and Dogleg from the
    file's odometry (``"odometry + lm"``, ...); and LM and Dogleg from each of ``starts`` (name
    -> poses (N, 3), landmarks re-solved with the poses held: ``solve_landmarks``). All errors
    are ``graph_error``'s, on the same graph; of solutions within ``TIE_REL`` of each other the
    first found is kept (the settings in the order given). LM and Dogleg stop at a relative
    decrease of 1e-9 or ``max_iterations``. Raises ``EstimationError`` when GTSAM finds the system
    indeterminate."""
    graph, odo_values = file_graph(g, prior_sigmas)
    errors: dict[str, float] = {}
    times: dict[str, float] = {}
    best: tuple[float, str, gtsam.Values] | None = None

    def keep(name: str, values: gtsam.Values, t0: float) -> None:
        nonlocal best
        times[name] = time.perf_counter() - t0
        errors[name] = float(graph.error(values))
        if best is None or errors[name] < best[0] * (1.0 - TIE_REL):  # ties: the first
            best = (errors[name], name, values)

    seeds: list[tuple[str, gtsam.Values]] = [("odometry", odo_values)]
    try:
        for s in settings:
            t0 = time.perf_counter()
            _, values = isam2_file_graph(g, s, prior_sigmas)
            keep(s.name, values, t0)
            seeds.append((s.name, values))
        for name, poses in (starts or {}).items():
            seeds.append((name, _file_values(g, poses, solve_landmarks(g, poses))))
        for name, start in seeds:
            for method in ("lm", "dogleg"):
                t0 = time.perf_counter()
                keep(f"{name} + {method}", _polish(graph, start, method, max_iterations), t0)
    except RuntimeError as e:
        raise EstimationError(f"the file's graph: indeterminate system ({e})") from e
    assert best is not None
    err, name, values = best
    N = len(g.pose_ids)
    poses = np.array([_q(values.atPose2(X(k))) for k in range(N)])
    lms = {int(i): np.asarray(values.atPoint2(L(int(i)))) for i in np.unique(g.meas_landmark)}
    return FileOptimum(poses, lms, err, name, errors, times)


def file_estimate(
    g,
    poses: Array,
    landmarks: dict[int, Array],
    name: str,
    runtime_s: float = 0.0,
    notes: dict | None = None,
) -> Estimate:
    """An ``Estimate`` of the file's graph: ``poses`` (N, 3) at t = k s (gtsam_data's nominal
    steps), the landmarks in the order of their first measurement, and each measurement
    associated with its file id's landmark (the oracle's association, per pose, in file
    order: the frames' observation order)."""
    order = list(dict.fromkeys(int(i) for i in g.meas_landmark))
    index = {lid: j for j, lid in enumerate(order)}
    N = len(g.pose_ids)
    by_pose = np.searchsorted(g.meas_pose, np.arange(N + 1))
    lab = np.array([index[int(i)] for i in g.meas_landmark], dtype=np.int64)
    return Estimate(
        name=name,
        times=np.arange(N, dtype=float),
        poses=np.asarray(poses, float),
        landmark_xy=np.array([landmarks[i] for i in order], dtype=float).reshape(-1, 2),
        landmark_cov=np.full((len(order), 2, 2), np.nan),
        associations=[lab[by_pose[k] : by_pose[k + 1]] for k in range(N)],
        runtime_s=runtime_s,
        n_steps=N,
        notes=dict(notes or {}),
    )


def run_file_graph(
    g,
    solver: Solver = "isam2",
    setting: IncrementalSetting = IncrementalSetting(),
    *,
    name: str | None = None,
    lm_init: Literal["dead-reckoning", "isam2"] = "isam2",
    prior_sigmas: Array = FILE_PRIOR_SIGMAS,
) -> Estimate:
    """The file's own graph (``file_graph``: GTSAM's load2D factors, the file's association)
    solved by incremental iSAM2 (``isam2_file_graph`` with ``setting``) or by batch LM started
    from that iSAM2 solution or from the file's odometry (``lm_init="dead-reckoning"``). An
    oracle: ``g`` holds the file's landmark ids, which are its association. ``notes`` carry
    the total error (``graph_error``'s units) and the setting."""
    t0 = time.perf_counter()
    try:
        if solver == "lm" and lm_init == "dead-reckoning":
            graph, values = file_graph(g, prior_sigmas)
        else:
            graph, values = isam2_file_graph(g, setting, prior_sigmas)
        if solver == "lm":
            values = _polish(graph, values, "lm", 200)
    except RuntimeError as e:
        raise EstimationError(f"the file's graph: indeterminate system ({e})") from e
    runtime = time.perf_counter() - t0
    N = len(g.pose_ids)
    poses = np.array([_q(values.atPose2(X(k))) for k in range(N)])
    lms = {int(i): np.asarray(values.atPoint2(L(int(i)))) for i in np.unique(g.meas_landmark)}
    notes = {
        "solver": solver,
        "graph": "the file's (load2D)",
        "graph_error": float(graph.error(values)),
        "setting": setting.name,
        "lm_init": lm_init if solver == "lm" else None,
        "landmarks": len(lms),
    }
    return file_estimate(g, poses, lms, name or solver, runtime, notes)
