"""LIDAR odometry with KISS-ICP (Vizzo et al. 2023, RA-L; the only module importing kiss_icp).

KISS-ICP's components (``kiss_icp.kiss_icp.KissICP``: preprocessor, voxel hash map, adaptive
threshold, point-to-point registration) are driven one scan at a time, configured from
``KissOptions``. Two presets:

- ``KissOptions.car_default()``: KISS-ICP's own defaults for a car LIDAR (voxel =
  max_range / 100 = 0.8 m at 80 m, initial threshold 2 m), the earlier baseline.
- ``KissOptions()`` (``KissOptions.rover()``): the preset for the paper's scene, a rover LIDAR
  on gently rolling ground with sparse 0.4-2 m rocks, scans 60 s (~0.6 m) apart, chosen by
  ``benchmarks/bench_kiss.py --sweep`` (voxel size, max range, threshold, points per voxel,
  convergence; ``--diagnose`` shows where the time goes). One change from the car: 5 map
  points per voxel instead of 20. Each ICP iteration searches the 27 voxels around every
  source point, so its cost scales with the points kept per voxel, and on this ground a
  car-density map is mostly ground points, which do not constrain the horizontal motion.
  Tried and not taken: a looser convergence test (1e-3: ICP, sliding along the ground by
  tiny steps, stops short and the estimate falls behind the rover, a drift growing with
  distance), fewer points per voxel (2, 3: the traverse's turn lost), a fixed threshold
  (0.5 m, 1 m: the estimate stops moving; the first registration, from a standing start,
  finds no motion and the constant-velocity model never recovers), a 40 m range with its
  0.4 m voxel (the turn lost), a 12 or 20 m range (voxel 0.25 or 0.5 m: the estimate never
  leaves the start, the ground rings holding it), and, for the seeded variant, a 1.2 or
  1.6 m voxel with 10 or 30 iterations a scan (36-120 ms, but 2-53 % drift on seeds 0, 1).

Variants (``KissOptions.no_ground``, ``KissOptions.guess``):

- ``no_ground``: the ground is removed before registration, from the source and the map, by
  an injected ``ground_mask`` callable (perception's local-plane segmentation; ``slam`` never
  imports ``perception``). Points are handed to it in a level frame (z up). On the paper's
  scene a scan keeps ~40-180 rock returns of ~50k, and ICP on them alone converges in a few
  iterations where the ground-dominated scan takes tens (point-to-point ICP weighs every
  source point alike in the translation, and the ground's, matched to a sampled surface,
  hold the pose near the guess). A scan left with fewer than ``MIN_POINTS`` is not
  registered: the pose follows the prediction (counted in ``notes["no_ground_fallbacks"]``;
  registering it whole against a map without ground would match ground to rocks). From
  KISS-ICP's constant-velocity guess alone the rocks are fragile: a standing start into a
  turn, with ~20 registration points and the 2 m initial threshold, matches the wrong rocks,
  and the model deviation (80 m times the rotation) then opens the threshold to tens of
  metres; a fixed threshold (0.3-1.5 m) diverges as often. Seeded like ``kiss-icp-odom``
  (``kiss-icp-noground-odom``, below), the same registration holds: its checks use point-to-point
  residuals (``registration_quality``).
- ``guess="odometry"`` (``kiss-icp-odom``): the registration starts from KISS-ICP's
  constant-velocity prediction corrected by the rover's own sensors (``seeded_increment``):
  its rotation is the IMU's (``odometry_motion``) where their yaws part by more than 3
  sigma of the IMU's yaw increment (``imu_yaw_sigma_deg``: a turn begins or ends; the
  scene's one turn yaws ~5 deg a scan, and the constant-velocity model loses it) or where the
  registrations' yaw has drifted from the IMU's (``KissOdometry._seed``), its translation
  the wheels' where their distance parts
  from the prediction's by more than ``speed_change`` (the rover starts, stops or changes
  speed). Elsewhere the prediction is kept: it is the LIDAR's own last motion, so it carries
  the slip the wheels are blind to, and on this scene's straight legs it is closer to the
  motion than the IMU's yaw increment (sigma 0.8 deg a sample, against ~0.06 deg a scan
  for the registration). The choice is a two-model switch on the innovation between the
  models (in the spirit of multiple-model estimation, Blom & Bar-Shalom 1988, reduced to
  a hard 3-sigma test). ``guess="wheel"`` starts from the odometry increment alone (the
  first seeded variant: the IMU's yaw noise then stays in every registration).
  A seeded result is checked: if the point-to-plane normal matrix at the solution leaves a
  direction unconstrained (``Registration.constraint``), or the result strays from the
  guess by more than ``max_deviation_m`` or ``max_deviation_deg``, the guess is kept
  (counted in ``notes["odometry_fallbacks"]``).
- ``tilt_gate_sigma`` (``kiss-icp-noground-odom``: 3; off by default): a pose whose roll or
  pitch jumps from the IMU's gravity-referenced tilt by more than that many sigma takes the
  IMU's (``KissOdometry._levelled``; counted in ``notes["tilt_resets"]``). It targets one
  failure of the rock registration, a map built tipped. On 30 seeds of the paper's scenario
  (``roverslam sweep --seeds 0:30 --keep-data``, then ``roverslam bench`` of each with
  ``ekf,kiss-icp-noground-odom,ekf-lo,ekf-lo-inc``; origin-aligned final error, median /
  mean / 90th percentile [m], without the gate -> with it): ``kiss-icp-noground-odom``
  1.15 / 2.32 / 3.79 -> 1.20 / 2.01 / 2.73 (better on 21 seeds); ``ekf-lo`` 0.268 / 0.434 /
  0.676 -> 0.225 / 0.402 / 0.601 (better on 20); ``ekf-lo-inc`` 0.340 / 0.514 / 0.797 ->
  0.383 / 0.527 / 0.778 (better on 19). Dead reckoning on a rejected registration as well
  (instead of keeping the guess) did worse: ``ekf-lo`` 0.256 / 0.419 / 0.604.

KISS-ICP returns T_lidar0_lidark; the rover's estimate is
T_world_base_k = T_world_base_0 T_base_lidar T_lidar0_lidark T_lidar_base (planar view), with
T_world_base_0 the initial pose estimate. ``planar_motion`` turns one registered increment into
a planar relative motion of the base with a covariance (for a filter taking LIDAR odometry as
its motion input).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from kiss_icp.config import KISSConfig
from kiss_icp.kiss_icp import KissICP
from numpy.typing import NDArray
from roverslam.datasets.dataset import Frame
from roverslam.datasets.geometry import (
    invert,
    planar_from_se3,
    rpy_to_matrix,
    se3,
    se3_from_planar,
    wrap_angle,
)
from roverslam.datasets.records import OdometryStep, Scan

from .estimate import Array, Estimate

GroundMask = Callable[[Array], NDArray[np.bool_]]  # (N, 3) level-frame points -> (N,) ground
Guess = Literal["velocity", "odometry", "wheel"]


@dataclass(frozen=True, slots=True)
class KissOptions:
    """KISS-ICP's settings (defaults: the rover preset) and our variants' switches."""

    max_range_m: float = 80.0  # returns beyond are dropped (data.max_range), map radius too
    min_range_m: float = 1.0  # the rover's own mast and deck (data.min_range)
    voxel_size_m: float | None = None  # map voxel (mapping.voxel_size); None: max_range / 100
    initial_threshold_m: float = 2.0  # adaptive threshold before any motion was seen
    fixed_threshold_m: float | None = None  # a fixed threshold instead of the adaptive one
    min_motion_m: float = 0.1  # model deviations below this do not update the threshold
    max_points_per_voxel: int = 5  # map points per voxel (the car's 20: see the module notes)
    max_iterations: int = 500  # ICP iterations per scan (registration.max_num_iterations)
    convergence: float = 1e-4  # ICP stops when the update's norm falls below this
    max_threads: int = 1  # one: the same scans give the same bits (threaded sums reorder)
    no_ground: bool = False
    guess: Guess = "velocity"  # constant velocity, it corrected by the odometry, or the odometry
    imu_yaw_sigma_deg: float = 0.8  # "odometry": the IMU's yaw increment noise per scan
    yaw_memory: float = 0.8  # "odometry": forgetting factor of the yaw discrepancy's sum
    speed_change: float = 0.5  # "odometry": the wheels' translation past this relative change
    # the checks of a seeded registration (``bench_kiss.py --gate`` measured them against the
    # truth: the constraint does not tell good from bad registrations on this scene, so it
    # only flags the degenerate). The deviation from the guess is off by default: from the
    # constant-velocity seed, good registrations part from it by up to ~1 m and ~6 deg (roll
    # and pitch on rolling ground, the first scans); ``kiss-icp-wheel`` sets the limits it
    # was measured with (0.15 m, 4 deg: 5 sigma of the IMU's 0.8 deg)
    min_constraint: float = 1e-4  # degenerate below: see ``Registration.constraint``
    max_deviation_m: float = math.inf  # registration this far from the guess: rejected
    max_deviation_deg: float = math.inf  # or turned this far from it
    # a pose whose roll or pitch (the base's) jumps from the IMU's gravity-referenced tilt, less
    # the map frame's own, by more than tilt_gate_sigma sigma takes it (``KissOdometry._levelled``)
    imu_tilt_sigma_deg: float = 0.2  # the IMU's roll and pitch noise per sample
    tilt_gate_sigma: float = math.inf  # off by default; kiss-icp-noground-odom: 3 (module notes)

    @classmethod
    def rover(cls, **changes: object) -> KissOptions:
        """The preset tuned on the paper's scene (the defaults)."""
        return dataclasses.replace(cls(), **changes)

    @classmethod
    def car_default(cls, **changes: object) -> KissOptions:
        """KISS-ICP's own defaults for a car LIDAR, with the paper's 80 m range."""
        car = cls(
            max_range_m=80.0,
            voxel_size_m=None,  # max_range / 100
            initial_threshold_m=2.0,
            fixed_threshold_m=None,
            min_motion_m=0.1,
            max_points_per_voxel=20,
            max_iterations=500,
            convergence=1e-4,
        )
        return dataclasses.replace(car, **changes)

    @property
    def voxel_m(self) -> float:
        """The voxel size in effect [m]."""
        return self.voxel_size_m or self.max_range_m / 100.0

    def notes(self) -> dict[str, object]:
        """The options as plain values (for an estimate's notes)."""
        d = dataclasses.asdict(self)
        d["voxel_size_m"] = self.voxel_m
        return d


def kiss_config(opt: KissOptions, deskew: bool) -> KISSConfig:
    """The KISS-ICP configuration of our options (what ``load_config`` would build)."""
    cfg = KISSConfig()
    cfg.data.max_range = opt.max_range_m
    cfg.data.min_range = opt.min_range_m
    cfg.data.deskew = deskew
    cfg.mapping.voxel_size = opt.voxel_m
    cfg.mapping.max_points_per_voxel = opt.max_points_per_voxel
    cfg.registration.max_num_iterations = opt.max_iterations
    cfg.registration.convergence_criterion = opt.convergence
    cfg.registration.max_num_threads = opt.max_threads
    cfg.adaptive_threshold.initial_threshold = opt.initial_threshold_m
    cfg.adaptive_threshold.min_motion_th = opt.min_motion_m
    cfg.adaptive_threshold.fixed_threshold = opt.fixed_threshold_m
    return cfg


# --- wheel odometry and IMU as a motion guess -------------------------------------------------


def _roll_pitch(step: OdometryStep) -> tuple[float, float]:
    roll = step.roll if math.isfinite(step.roll) else 0.0
    pitch = step.pitch if math.isfinite(step.pitch) else 0.0
    return float(roll), float(pitch)


def odometry_motion(steps: Sequence[OdometryStep], previous: OdometryStep | None = None) -> Array:
    """T_base_a_base_b (4, 4): the base's motion over a run of odometry samples.

    ``previous`` is the last sample before the run (its IMU yaw, roll and pitch are the attitude
    at a); without it the run's first sample is taken as the start (a reference sample,
    ``dt == 0``, at t = 0 is exactly that). Each sample moves the base by its wheel distance
    along the base's x axis at the mid-sample attitude (mid yaw as in Eq. (6); the wheels are
    blind to slip); a sample with ``dt == 0`` is a reading with no motion. Roll and pitch
    enter where the IMU gives them (NaN: level).
    """
    if not steps:
        return np.eye(4)
    start = previous if previous is not None else steps[0]
    roll, pitch = roll0, pitch0 = _roll_pitch(start)
    yaw = 0.0  # relative to the start's IMU yaw
    p = np.zeros(3)
    for s in steps:
        yaw_b = yaw + float(wrap_angle(s.yaw - start.yaw - yaw))
        roll_b, pitch_b = _roll_pitch(s)
        if s.dt > 0:
            mid = rpy_to_matrix(0.5 * (roll + roll_b), 0.5 * (pitch + pitch_b), 0.5 * (yaw + yaw_b))
            p = p + float(s.distance) * mid[:, 0]
        roll, pitch, yaw = roll_b, pitch_b, yaw_b
    T_a = se3(rpy_to_matrix(roll0, pitch0, 0.0))
    return invert(T_a) @ se3(rpy_to_matrix(roll, pitch, yaw), p)


def rotation_angle(R: Array) -> float:
    """The angle [rad] of a rotation matrix (3, 3)."""
    return math.acos(max(-1.0, min(1.0, 0.5 * (float(np.trace(R)) - 1.0))))


def base_yaw(T_lidar_motion: Array, T_base_lidar: Array | None = None) -> float:
    """The yaw [rad] about the base's z axis of a LIDAR motion (4, 4)."""
    M = np.eye(4) if T_base_lidar is None else np.asarray(T_base_lidar)
    return float(planar_from_se3(M @ T_lidar_motion @ invert(M))[2])


def seeded_increment(
    velocity: Array,
    odometry: Array,
    turn_deg: float,
    speed_change: float,
    T_base_lidar: Array | None = None,
    drifted: bool = False,
) -> Array:
    """The initial increment (4, 4) of ``guess="odometry"``: KISS-ICP's constant-velocity
    increment ``velocity``, with the rotation of the odometry increment ``odometry`` (wheels
    and IMU, lidar frame) where their yaws about the base's z axis differ by more than
    ``turn_deg`` or the registrations have ``drifted`` from the IMU, and its translation
    where their distances differ by more than ``speed_change`` of the larger (see the
    module notes). ``T_base_lidar``: the mount."""
    inc = np.array(velocity, dtype=np.float64, copy=True)
    yaw_v, yaw_o = (base_yaw(T, T_base_lidar) for T in (velocity, odometry))
    if drifted or abs(float(wrap_angle(yaw_o - yaw_v))) > math.radians(turn_deg):
        inc[:3, :3] = odometry[:3, :3]
    d_v, d_o = float(np.linalg.norm(velocity[:3, 3])), float(np.linalg.norm(odometry[:3, 3]))
    if abs(d_o - d_v) > speed_change * max(d_o, d_v):
        inc[:3, 3] = odometry[:3, 3]
    return inc


def lidar_motion(T_base_motion: Array, T_base_lidar: Array) -> Array:
    """The LIDAR's motion T_lidar_a_lidar_b (4, 4) of a base motion T_base_a_base_b."""
    return invert(T_base_lidar) @ T_base_motion @ T_base_lidar


# --- the registration's constraint and covariance --------------------------------------------


@dataclass(frozen=True, slots=True)
class Registration:
    """What one scan's registration tells about its own quality.

    ``H`` is the normal matrix JᵀJ at the solution (point-to-plane, or point-to-point for
    the rocks alone: ``registration_quality``), for a right perturbation xi = (v [m],
    w [rad]) of the scan's pose (lidar frame of the scan), summed over the ``n``
    correspondences with the previous scan; ``sigma2_m2`` the robust variance of their
    residuals. ``constraint`` is the smallest eigenvalue of ``H`` scaled to unit length
    (rotations times the correspondences' RMS range) over the number of residual rows: the
    fraction of them that constrain the worst direction (point-to-plane: 0 for sliding along
    a plane, 1/3 for points spread evenly over three orthogonal planes; point-to-point: 1/3
    in translation, 0 in a rotation about the one line all points lie on).
    """

    n: int
    H: Array = field(repr=False)  # (6, 6)
    sigma2_m2: float
    constraint: float
    fallback: bool = False  # the odometry increment was kept instead
    deviation_m: float = float("nan")  # translation from the odometry guess [m]
    deviation_deg: float = float("nan")  # rotation from the odometry guess [deg]


def _normals(target: Array, tree, query: Array, k: int = 8) -> tuple[Array, Array, Array]:
    """Nearest target point, unit normal of its k-neighbourhood (PCA) and planarity (0..1)."""
    d, idx = tree.query(query, k=k)
    nb = target[idx]  # (M, k, 3)
    c = nb - nb.mean(axis=1, keepdims=True)
    C = np.einsum("mki,mkj->mij", c, c) / k
    w, V = np.linalg.eigh(C)
    planar = 1.0 - w[:, 0] / np.maximum(w[:, 1], 1e-12)
    return nb[:, 0], V[:, :, 0], planar


def residual_jacobian(points: Array, normals: Array | None) -> Array:
    """d r / d xi of the registration residuals at the scan's points ``points`` (M, 3), for
    the right perturbation xi = (v [m], w [rad]) of its pose T = (R, t): T exp(xi) moves a
    point to R (p + w x p + v) + t. Point-to-plane (``normals`` (M, 3), in the scan's frame):
    r = n . (T p - q), rows (n, p x n), (M, 6). Point-to-point (``normals`` None): the
    residual T p - q in the scan's frame, blocks (I, -[p]x), (M, 3, 6)."""
    p = np.asarray(points, dtype=np.float64)
    if normals is not None:
        return np.hstack([normals, np.cross(p, normals)])
    J = np.zeros((len(p), 3, 6))
    J[:, :, :3] = np.eye(3)
    J[:, 0, 4], J[:, 0, 5] = p[:, 2], -p[:, 1]  # -[p]x
    J[:, 1, 3], J[:, 1, 5] = -p[:, 2], p[:, 0]
    J[:, 2, 3], J[:, 2, 4] = p[:, 1], -p[:, 0]
    return J


def registration_quality(
    source: Array,
    T_prev_cur: Array,
    target: Array,
    tree,
    max_distance_m: float,
    metric: Literal["plane", "point"] = "plane",
) -> Registration:
    """The normal matrix, residual and constraint of ``source`` (M, 3) (the scan's
    registration points, its own frame) placed by T_prev_cur on ``target`` (K, 3) (the
    previous scan's points, its frame; ``tree`` a scipy cKDTree of them).

    ``metric="plane"``: point-to-plane residuals on the target's local planes (PCA normals of
    8 neighbours; only planar neighbourhoods count), for scans of surfaces. ``"point"``:
    point-to-point residuals to the nearest target point, the metric KISS-ICP minimises,
    for sparse clouds without local planes (the rocks alone: ~30 registration points a scan
    after voxelising, an 8-neighbourhood spanning a whole rock). The residual variance is
    robust (MAD) over the residuals (point: over their components)."""
    R, t = T_prev_cur[:3, :3], T_prev_cur[:3, 3]
    q = source @ R.T + t
    if metric == "point":
        d, idx = tree.query(q, k=1)
        ok = d < max_distance_m
        r = ((q - target[idx]) @ R)[ok].ravel()  # in the scan's frame
        J = residual_jacobian(source[ok], None).reshape(-1, 6)
        p = source[ok]
    else:
        nearest, normal, planar = _normals(target, tree, q)
        r = np.einsum("mi,mi->m", q - nearest, normal)
        ok = (np.linalg.norm(q - nearest, axis=1) < max_distance_m) & (planar > 0.5)
        p, r = source[ok], r[ok]
        J = residual_jacobian(p, normal[ok] @ R)  # normals in the scan's own frame
    if ok.sum() < 6:
        return Registration(int(ok.sum()), np.zeros((6, 6)), float("inf"), 0.0)
    H = J.T @ J
    mad = float(np.median(np.abs(r - np.median(r))))
    sigma2 = (1.4826 * mad) ** 2 + 1e-8
    L = float(np.sqrt(np.mean(np.sum(p**2, axis=1))))
    S = np.diag([1.0, 1.0, 1.0, 1.0 / L, 1.0 / L, 1.0 / L])
    lam = np.linalg.eigvalsh(S @ H @ S)
    rows = 3 if metric == "point" else 1  # residual rows per point
    return Registration(int(ok.sum()), H, sigma2, float(lam[0] / (rows * ok.sum())))


def planar_motion(
    T_prev_cur_lidar: Array,
    registration: Registration | None,
    T_base_lidar: Array,
    inflation: float = 4.0,
    floor: tuple[float, float, float] = (0.01, 0.01, float(np.deg2rad(0.05))),
) -> tuple[Array, Array]:
    """Planar motion u = (dx [m], dy [m], dyaw [rad]) of the base between two scans, in the
    earlier base frame, and its covariance (3, 3), from one registered LIDAR increment.

    Covariance: the registration minimises sum_i (n_i . (T p_i - q_i))^2 over T; at the
    solution, with independent residuals of variance sigma^2, the Gauss-Newton (Laplace)
    approximation gives Cov(xi) = sigma^2 (JᵀJ)^-1 for the right perturbation xi of the scan's
    pose, with J the point-to-plane Jacobian (``registration_quality``; the map is taken as
    fixed, so this is the increment's covariance). It ignores correspondence errors and the
    correlation of neighbouring residuals, so it is optimistic (Censi 2007, "An accurate
    closed-form estimate of ICP's covariance", ICRA): it is multiplied by ``inflation`` (the
    number of registration points sharing one surface patch, roughly) and a floor of
    ``floor`` standard deviations is added. xi maps to the base by the adjoint of
    T_base_lidar, and to (dx, dy, dyaw) by d(t)/d(v) = R, d(yaw)/d(w) = R[2] (the yaw of a
    small rotation about the increment's level axis). A degenerate or missing registration
    has an unbounded covariance in its unconstrained directions: use the odometry's then.
    """
    T_base = T_base_lidar @ T_prev_cur_lidar @ invert(T_base_lidar)
    u = planar_from_se3(T_base)
    cov = np.diag(np.square(floor))
    if registration is None or registration.n < 6:
        return u, cov + np.diag([np.inf, np.inf, np.inf])
    H = registration.H
    C_l = registration.sigma2_m2 * np.linalg.pinv(H) * inflation
    if np.linalg.cond(H) > 1e12:
        return u, cov + np.diag([np.inf, np.inf, np.inf])
    # right perturbation of the lidar increment -> of the base increment: Ad(T_base_lidar)
    Rm, tm = T_base_lidar[:3, :3], T_base_lidar[:3, 3]
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = Rm
    Ad[:3, 3:] = _skew(tm) @ Rm
    Ad[3:, 3:] = Rm
    C_b = Ad @ C_l @ Ad.T
    R = T_base[:3, :3]
    G = np.zeros((3, 6))
    G[:2, :3] = R[:2]
    G[2, 3:] = R[2]
    return u, G @ C_b @ G.T + cov


def lidar_increments(
    T_lidar0_lidar: Array,
    registrations: Sequence[Registration | None],
    T_base_lidar: Array,
    floor: tuple[float, float, float] = (0.01, 0.01, float(np.deg2rad(0.05))),
) -> list[tuple[Array, Array] | None]:
    """Per scan: the base's planar increment since the previous scan and its covariance
    (``planar_motion`` with ``floor``) from KISS-ICP's poses (N, 4, 4) and the scans' checked
    registrations; None for the first scan and wherever the registration was not checked,
    fell back to the odometry, or leaves a direction unconstrained."""
    out: list[tuple[Array, Array] | None] = [None]
    for k in range(1, len(T_lidar0_lidar)):
        reg = registrations[k]
        if reg is None or reg.fallback:
            out.append(None)
            continue
        T = invert(T_lidar0_lidar[k - 1]) @ T_lidar0_lidar[k]
        u, C = planar_motion(T, reg, T_base_lidar, floor=floor)
        out.append((u, C) if np.all(np.isfinite(C)) else None)
    return out


def _orthonormal(T: Array) -> Array:
    """T (4, 4) with its rotation replaced by the nearest rotation matrix (SVD, polar)."""
    U, _, Vt = np.linalg.svd(T[:3, :3])
    out = np.array(T, dtype=np.float64, copy=True)
    out[:3, :3] = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return out


def _skew(v: Array) -> Array:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


# --- the odometry -----------------------------------------------------------------------------


class KissOdometry:
    """KISS-ICP over a sequence of scans; poses T_lidar0_lidark.

    ``register`` runs KISS-ICP's own steps (``KissICP.register_frame``: deskew, voxelise,
    adaptive threshold, point-to-point ICP against the voxel map, map and threshold update) on
    KISS-ICP's own components, with one change: the initial guess can be given. KissICP
    hard-codes its constant-velocity prediction (``last_pose @ last_delta``) inside
    ``register_frame``; its components are public attributes, so the same steps are composed
    here rather than patched. With ``initial_guess=None`` the result is KISS-ICP's to the bit.

    ``ground_mask`` (required for ``no_ground``): a callable taking the scan's points (N, 3)
    in a level frame (z up, origin at the sensor) and returning the (N,) ground mask.
    ``T_base_lidar``: the mount, to level the points (with the IMU's roll and pitch where
    given) and to turn odometry into LIDAR motion.

    Deskewing: KISS-ICP 1.3 normalises the per-point times of a scan to [0, 1] and moves each
    point by (tau - 0.5) times the last scan-to-scan motion, i.e. it assumes that sweeps follow
    each other (a spinning LIDAR at 10 Hz). ``deskew`` is therefore only right when a sweep
    spans (most of) the scan interval; see ``needs_deskew``.
    """

    MIN_POINTS = 30  # 5 returns per degree of freedom
    TILT_WINDOW = 20  # scans in the running mean of the map frame's tilt (tilt gate)

    def __init__(
        self,
        options: KissOptions = KissOptions(),
        deskew: bool = False,
        *,
        ground_mask: GroundMask | None = None,
        T_base_lidar: Array | None = None,
    ) -> None:
        if options.no_ground and ground_mask is None:
            raise ValueError("no_ground needs a ground_mask callable")
        self.opt = options
        self.deskew = deskew
        self.ground_mask = ground_mask
        self.T_base_lidar = np.eye(4) if T_base_lidar is None else np.asarray(T_base_lidar)
        self.icp = KissICP(config=kiss_config(options, deskew))
        self.fallbacks = 0  # no-ground scans registered whole
        self.seed_switches = {"rotation": 0, "translation": 0}  # guess="odometry"
        self._yaw_drift = 0.0  # guess="odometry": the registrations' yaw less the IMU's [rad]
        self.odometry_fallbacks = 0  # registrations replaced by the odometry increment
        self.registrations: list[Registration | None] = []  # per scan; None: no guess given
        self.source_points: list[int] = []  # registration points per scan (after voxelising)
        self._target: tuple[Array, object] | None = None  # previous scan's points and tree
        self._last_step: OdometryStep | None = None
        self.tilt_resets = 0  # registered poses given the IMU's roll and pitch
        self._T_level_lidar0: Array | None = None  # the first scan's level frame (tilt gate)
        self._tilt_offset = np.zeros(2)  # the map frame's roll and pitch against the IMU's
        self._tilt_n = 0  # the scans in that mean

    @property
    def last_registration(self) -> Registration | None:
        """The quality of the last scan's registration (with an initial guess; else None), for
        ``planar_motion``."""
        return self.registrations[-1] if self.registrations else None

    @property
    def config(self) -> KISSConfig:
        """KISS-ICP's own configuration object in use."""
        return self.icp.config

    def level(self, roll_pitch: tuple[float, float] | None = None) -> Array:
        """(3, 3) R_level_lidar: the mount's rotation, with the base's roll and pitch."""
        R = self.T_base_lidar[:3, :3]
        if roll_pitch is not None and all(math.isfinite(a) for a in roll_pitch):
            R = rpy_to_matrix(roll_pitch[0], roll_pitch[1], 0.0) @ R
        return R

    def odometry_guess(self, steps: Sequence[OdometryStep]) -> Array | None:
        """The LIDAR's motion since the previous scan from the odometry samples since then
        (None before the first scan); keeps the last sample for the next call."""
        first = not self.registrations and not self.source_points
        T = (
            None
            if first
            else lidar_motion(odometry_motion(steps, self._last_step), self.T_base_lidar)
        )
        if steps:
            self._last_step = steps[-1]
        return T

    def register(
        self,
        points: Array,
        time_offset: Array | None = None,
        t: float | None = None,
        initial_guess: Array | None = None,
        roll_pitch: tuple[float, float] | None = None,
    ) -> Array:
        """Register one scan (N, 3) [m], lidar frame, taken at ``t`` [s]; returns
        T_lidar0_lidark (4, 4). ``initial_guess``: the LIDAR's motion since the previous scan,
        T_lidar_prev_lidar (4, 4), or None for KISS-ICP's constant-velocity prediction;
        with a guess, the result is checked and may fall back to it (see the module notes).
        ``roll_pitch``: the base's IMU roll and pitch [rad] (levels the ground filter)."""
        pts = np.asarray(points, dtype=np.float64)
        ts = None if time_offset is None else np.asarray(time_offset, dtype=np.float64)
        if self.opt.no_ground:
            assert self.ground_mask is not None
            rng2 = np.einsum("ij,ij->i", pts, pts)
            near = rng2 <= self.opt.max_range_m**2  # KISS-ICP drops the rest anyway
            pts, ts = pts[near], None if ts is None else ts[near]
            keep = ~np.asarray(self.ground_mask(pts @ self.level(roll_pitch).T), bool)
            pts, ts = pts[keep], None if ts is None else ts[keep]
            if len(pts) < self.MIN_POINTS:  # nothing to register on: the prediction stands
                self.fallbacks += 1
                self._predict(initial_guess, roll_pitch)
                return self.icp.last_pose.copy()
        stamps = np.array([])
        if self.deskew and ts is not None and len(ts) and ts.max() > ts.min():
            stamps = ts  # KISS-ICP normalises them to [0, 1] itself (equal times give NaN)
        self._register_frame(pts, stamps, initial_guess, roll_pitch)
        return self.icp.last_pose.copy()

    def register_frame(self, frame: Frame) -> Array:
        """One frame's scan registered with what the rover sensed since the previous frame:
        its odometry samples as the guess (guess modes other than ``velocity``) and the last
        moving sample's IMU roll and pitch (levels the ground filter); T_lidar0_lidark (4, 4).
        The one per-frame step of ``run_kiss_icp`` and the benchmark's pass over the scans."""
        assert frame.scan is not None
        moving = [s for s in frame.odometry if s.dt > 0.0] or list(frame.odometry)
        rp = (moving[-1].roll, moving[-1].pitch) if moving else None
        guess = self.odometry_guess(frame.odometry) if self.opt.guess != "velocity" else None
        scan = frame.scan
        return self.register(scan.points, scan.time_offset, float(frame.t), guess, rp)

    def _predict(
        self, increment: Array | None, roll_pitch: tuple[float, float] | None = None
    ) -> None:
        """A scan left unregistered: the pose moves by the odometry increment (wheels and IMU:
        with no LIDAR measurement, the rover dead-reckons), or by KISS-ICP's prediction where
        none is given; the map and the adaptive threshold stay as they were. Not the seed:
        its constant velocity repeats the last increment's error on every scan left
        unregistered (on the paper's scene, up to ten rockless scans in a row)."""
        icp = self.icp
        step = icp.last_delta if increment is None else _orthonormal(increment)
        self.source_points.append(0)
        self.registrations.append(None)
        self._track_yaw(increment, step)
        pose = _orthonormal(icp.last_pose @ step)
        levelled = self._levelled(pose, roll_pitch)
        if levelled is not pose:
            step, pose = invert(icp.last_pose) @ levelled, levelled
        icp.last_delta = step
        icp.last_pose = pose

    def _seed(self, increment: Array | None) -> Array | None:
        """The initial increment of the guess mode (None: KISS-ICP's constant velocity).

        ``guess="odometry"`` tests the prediction's yaw against the IMU's twice at 3 sigma of
        the IMU's yaw increment noise: this scan's difference (a turn begins or ends), and the
        exponentially forgotten sum of the registrations' differences from the IMU (a CUSUM
        in the sense of Page 1954: a registration that misses its yaw leaves the prediction a
        yaw rate the map no longer corrects, as the adaptive threshold shrinks with the
        model deviation; the sum of white noise of sigma s, forgotten at lambda, has sigma
        s / sqrt(1 - lambda^2)). Either takes the IMU's rotation and resets the sum."""
        if increment is None or self.opt.guess != "odometry":
            return increment
        v, opt = self.icp.last_delta, self.opt
        sigma = opt.imu_yaw_sigma_deg
        drifted = abs(math.degrees(self._yaw_drift)) > 3 * sigma / math.sqrt(
            1.0 - opt.yaw_memory**2
        )
        inc = seeded_increment(
            v, increment, 3 * sigma, opt.speed_change, self.T_base_lidar, drifted
        )
        if not np.array_equal(inc[:3, :3], v[:3, :3]):
            self.seed_switches["rotation"] += 1
            self._yaw_drift = 0.0
        self.seed_switches["translation"] += not np.array_equal(inc[:3, 3], v[:3, 3])
        return inc

    def _track_yaw(self, odometry: Array | None, registered: Array) -> None:
        """The forgotten sum of the IMU's yaw increments minus the registered ones."""
        if odometry is None or self.opt.guess != "odometry":
            return
        M = self.T_base_lidar
        d = float(wrap_angle(base_yaw(odometry, M) - base_yaw(registered, M)))
        self._yaw_drift = self.opt.yaw_memory * self._yaw_drift + d

    def _register_frame(
        self,
        pts: Array,
        stamps: Array,
        increment: Array | None,
        roll_pitch: tuple[float, float] | None = None,
    ) -> None:
        """KissICP.register_frame with an optional initial increment (see the class notes)."""
        icp = self.icp
        odometry, increment = increment, self._seed(increment)
        frame = icp.preprocessor.preprocess(pts, stamps, icp.last_delta)
        source, frame_downsample = icp.voxelize(frame)
        self.source_points.append(len(source))
        sigma = icp.adaptive_threshold.get_threshold()
        guess = icp.last_pose @ (icp.last_delta if increment is None else increment)
        if increment is not None:  # products of IMU rotations drift off SO(3) by ~1e-11,
            guess = _orthonormal(guess)  # past what KISS-ICP's Sophus accepts
        new_pose = icp.registration.align_points_to_map(
            points=source,
            voxel_map=icp.local_map,
            initial_guess=guess,
            max_correspondance_distance=3 * sigma,
            kernel=sigma,
        )
        if increment is not None:
            new_pose = self._checked(new_pose, guess, source, 3 * sigma)
        else:
            self.registrations.append(None)
        new_pose = self._levelled(new_pose, roll_pitch)
        self._track_yaw(odometry, invert(icp.last_pose) @ new_pose)
        icp.adaptive_threshold.update_model_deviation(np.linalg.inv(guess) @ new_pose)
        icp.local_map.update(frame_downsample, new_pose)
        icp.last_delta = np.linalg.inv(icp.last_pose) @ new_pose
        icp.last_pose = new_pose
        if self.opt.guess != "velocity" or increment is not None:
            from scipy.spatial import cKDTree

            self._target = (frame_downsample, cKDTree(frame_downsample))

    def _levelled(self, pose: Array, roll_pitch: tuple[float, float] | None) -> Array:
        """``pose`` (T_lidar0_lidark), or, where its roll or pitch jumps from the IMU's, the
        pose with the IMU's (counted in ``tilt_resets``); its yaw and position kept.

        The test is on d = registered tilt - IMU tilt (roll and pitch of the base). While the
        registrations hold, d is the map frame's own tilt against gravity (a constant: the
        first scan's level frame rests on one IMU sample) plus the IMU's noise; its running
        mean over the last ``TILT_WINDOW`` accepted scans estimates that constant. A scan
        whose d parts from the mean by more than ``tilt_gate_sigma`` sigma (the IMU's tilt
        noise, and the mean's) has tipped: its tilt becomes the IMU's plus the mean, the
        map frame's tilt, so the map stays one frame. (Against the IMU alone, the first
        sample's error held the test off-centre and a 3-sigma gate fired on 2-19 % of the
        scans.)

        The IMU's tilt is gravity-referenced (the accelerometers) and does not drift, as on
        the MER rovers, which acquire their tilt from the accelerometers (heading from sun
        images) and propagate it with the gyros (Ali et al. 2005, "Attitude and position
        estimation on the Mars Exploration Rovers", IEEE SMC). A registration's tilt is only
        as good as its points constrain it, and ~20 rock returns without the ground hardly
        do: on the paper's scene a rock registration at a standing start into a turn tipped
        7 deg in pitch, the map was built tipped, and every later scan inherited it (seed 4
        of ``benchmarks/bench_pipeline.py``: 8 deg of pitch and 2.6 deg of yaw to the end,
        4.3 % drift). The tilt is compared in the first scan's level frame (its IMU roll and
        pitch, yaw zero)."""
        if not math.isfinite(self.opt.tilt_gate_sigma):
            return pose
        if roll_pitch is None or not all(math.isfinite(a) for a in roll_pitch):
            return pose
        M = self.T_base_lidar
        if self._T_level_lidar0 is None:  # the first scan defines the level frame
            self._T_level_lidar0 = se3(rpy_to_matrix(*roll_pitch, 0.0)) @ M
        T = self._T_level_lidar0 @ pose @ invert(M)  # T_level_base_k
        R = T[:3, :3]
        roll, pitch = math.atan2(R[2, 1], R[2, 2]), math.asin(max(-1.0, min(1.0, -R[2, 0])))
        imu = np.asarray(roll_pitch, dtype=np.float64)
        d = np.array([roll, pitch]) - imu  # the map frame's tilt, plus the IMU's noise
        n = min(self._tilt_n, self.TILT_WINDOW)
        sigma = math.radians(self.opt.imu_tilt_sigma_deg) * math.sqrt(1.0 + 1.0 / max(n, 1))
        if n and np.max(np.abs(d - self._tilt_offset)) > self.opt.tilt_gate_sigma * sigma:
            self.tilt_resets += 1
            yaw = math.atan2(R[1, 0], R[0, 0])
            T_new = se3(rpy_to_matrix(*(imu + self._tilt_offset), yaw), T[:3, 3])
            return invert(self._T_level_lidar0) @ T_new @ M
        self._tilt_n += 1
        self._tilt_offset = self._tilt_offset + (d - self._tilt_offset) / min(
            self._tilt_n, self.TILT_WINDOW
        )
        return pose

    def _checked(self, pose: Array, guess: Array, source: Array, max_d: float) -> Array:
        """The registered pose, or the guess where the registration is unconstrained or
        strays from it. (Dead reckoning on the odometry instead, as a scan without rocks
        does, was measured on 30 seeds of the paper's scenario: alone it changed 6 of
        ``kiss-icp-noground-odom``'s runs, 3 each way; with the tilt gate it did worse than
        the gate alone. See the module notes.)"""
        if self._target is None:
            self.registrations.append(None)
            return pose
        inc = invert(self.icp.last_pose) @ pose
        metric = "point" if self.opt.no_ground else "plane"
        reg = registration_quality(source, inc, *self._target, max_d, metric)
        dev = invert(guess) @ pose
        angle = rotation_angle(dev[:3, :3])
        reg = dataclasses.replace(
            reg, deviation_m=float(np.linalg.norm(dev[:3, 3])), deviation_deg=math.degrees(angle)
        )
        strays = (
            reg.deviation_m > self.opt.max_deviation_m
            or reg.deviation_deg > self.opt.max_deviation_deg
        )
        if reg.constraint < self.opt.min_constraint or strays:
            self.odometry_fallbacks += 1
            self.registrations.append(dataclasses.replace(reg, fallback=True))
            return guess
        self.registrations.append(reg)
        return pose


def needs_deskew(scan: Scan, scan_interval_s: float) -> bool:
    """Pass per-point times to KISS-ICP only when the scan was distorted *in KISS-ICP's sense*:
    its sweep (the spread of ``time_offset``) covers at least half the interval between scans.

    A rover LIDAR sweeping 0.1 s every 60 s moves ~1 mm during a sweep; KISS-ICP would smear
    the whole 60 s motion over it, so such scans are registered as they are.
    """
    if len(scan) == 0 or not np.isfinite(scan_interval_s) or scan_interval_s <= 0:
        return False
    sweep = float(scan.time_offset.max() - scan.time_offset.min())
    return sweep >= 0.5 * scan_interval_s


def map_frame_poses(
    T_lidar0_lidar: Array, T_base_lidar: Array, roll_pitch0: tuple[float, float] | None = None
) -> Array:
    """Planar base poses (N, 3) in the registration's map frame (the first base pose, levelled
    by its IMU roll and pitch where given): ekf-lo's pose measurements (``lo_pose``)."""
    T = T_base_lidar @ np.asarray(T_lidar0_lidar).reshape(-1, 4, 4) @ invert(T_base_lidar)
    if roll_pitch0 is not None and all(math.isfinite(a) for a in roll_pitch0):
        T = se3(rpy_to_matrix(roll_pitch0[0], roll_pitch0[1], 0.0)) @ T
    return planar_from_se3(T)


def rover_poses(T_lidar0_lidar: Array, q0: Array, T_base_lidar: Array) -> Array:
    """Planar rover poses (N, 3) from KISS-ICP's (N, 4, 4) poses and the initial pose q0."""
    T0 = se3_from_planar(q0[0], q0[1], q0[2]) @ T_base_lidar
    return planar_from_se3(T0 @ T_lidar0_lidar @ invert(T_base_lidar))


def odometry_notes(odo: KissOdometry) -> dict[str, object]:
    """What an estimate records of a run: the options, fallbacks and registration points."""
    n = len(odo.source_points)
    return {
        "kiss_options": odo.opt.notes(),
        "deskew": odo.deskew,
        "no_ground": odo.opt.no_ground,
        "no_ground_fallbacks": odo.fallbacks,
        "odometry_fallbacks": odo.odometry_fallbacks,
        "seed_switches": dict(odo.seed_switches),
        "tilt_resets": odo.tilt_resets,
        "scans": n,
        "source_points_median": float(np.median(odo.source_points)) if n else 0.0,
    }


def kiss_estimate(
    name: str,
    odo: KissOdometry,
    times: Sequence[float],
    T_lidar0_lidar: Array,
    q0: Array,
    T_base_lidar: Array,
    runtime_s: float,
) -> Estimate:
    """A KISS-ICP run as an Estimate: rover poses from q0 (``rover_poses``) and its notes."""
    poses = rover_poses(np.asarray(T_lidar0_lidar).reshape(-1, 4, 4), q0, T_base_lidar)
    return Estimate(
        name=name,
        times=np.asarray(times, dtype=np.float64),
        poses=poses,
        online=poses,
        runtime_s=runtime_s,
        n_steps=len(poses),
        notes=odometry_notes(odo),
    )


def run_kiss_icp(
    frames: Iterable[Frame],
    q0: Array,
    T_base_lidar: Array,
    options: KissOptions = KissOptions(),
    name: str = "kiss-icp",
    ground_mask: GroundMask | None = None,
) -> Estimate:
    """KISS-ICP over the frames' scans, as rover poses from the initial pose q0 (with
    ``options.guess`` "odometry" or "wheel", seeded by each frame's odometry samples)."""
    frames = [f for f in frames if f.scan is not None]
    t = [f.t for f in frames]
    interval = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    deskew = bool(frames) and needs_deskew(frames[0].scan, interval)  # type: ignore[arg-type]
    odo = KissOdometry(options, deskew, ground_mask=ground_mask, T_base_lidar=T_base_lidar)
    t0 = time.perf_counter()
    Ts = [odo.register_frame(f) for f in frames]
    return kiss_estimate(name, odo, t, np.array(Ts), q0, T_base_lidar, time.perf_counter() - t0)
