"""What one scan's registration tells about its own quality (``Registration``,
``registration_quality``), and the check that rejects a seeded registration for its guess
(``check_registration``).

Frames: a registration places the scan's points (its lidar frame) on the previous scan's
(theirs) by T_prev_cur (4, 4); perturbations are right ones, T exp(xi), xi = (v [m], w [rad]).
Residuals are point-to-plane (Chen & Medioni 1992, "Object modelling by registration of
multiple range images", IVC 10(3)) or point-to-point, the metric KISS-ICP minimises (Vizzo
et al. 2023, RA-L 8(2)).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from roverslam.datasets.geometry import invert

from ..estimate import Array
from .options import KissOptions


@dataclass(frozen=True, slots=True)
class Registration:
    """What one scan's registration tells about its own quality.

    ``H`` is the normal matrix JᵀJ at the solution (``residual_jacobian``; point-to-plane, or
    point-to-point for the rocks alone) for the right perturbation xi = (v [m], w [rad]) of
    the scan's pose (lidar frame of the scan), summed over the ``n`` correspondences with the
    previous scan; ``sigma2_m2`` the robust variance of their residuals [m^2]. ``constraint``
    is the smallest eigenvalue of ``H`` scaled to unit length (rotations times the
    correspondences' RMS range) over the number of residual rows: the fraction of them that
    constrain the worst direction (point-to-plane: 0 for sliding along a plane, 1/3 for
    points spread evenly over three orthogonal planes; point-to-point: 1/3 in translation,
    0 in a rotation about the one line all points lie on).
    """

    n: int
    H: Array = field(repr=False)  # (6, 6)
    sigma2_m2: float
    constraint: float
    fallback: bool = False  # the odometry increment was kept instead
    deviation_m: float = float("nan")  # translation from the odometry guess [m]
    deviation_deg: float = float("nan")  # rotation from the odometry guess [deg]


def rotation_angle(R: Array) -> float:
    """The angle [rad] of a rotation matrix (3, 3), in [0, pi]."""
    return math.acos(max(-1.0, min(1.0, 0.5 * (float(np.trace(R)) - 1.0))))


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
    """d r / d xi of the registration residuals at the scan's points ``points`` (M, 3) [m],
    for the right perturbation xi = (v [m], w [rad]) of its pose T = (R, t): T exp(xi) moves
    a point to R (p + w x p + v) + t to first order. Point-to-plane (``normals`` (M, 3), unit,
    in the scan's frame): r = n . (T p - q), rows (n, p x n), (M, 6). Point-to-point
    (``normals`` None): the residual T p - q in the scan's frame, blocks (I, -[p]x),
    (M, 3, 6)."""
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
    """The normal matrix, residual variance and constraint of ``source`` (M, 3) [m] (the
    scan's registration points, its own frame) placed by T_prev_cur (4, 4) on ``target``
    (K, 3) [m] (the previous scan's points, its frame; ``tree`` a scipy cKDTree of them),
    over the correspondences closer than ``max_distance_m``.

    ``metric="plane"``: point-to-plane residuals on the target's local planes (PCA normals of
    8 neighbours; only neighbourhoods of planarity above 0.5 count), for scans of surfaces.
    ``"point"``: point-to-point residuals to the nearest target point, for sparse clouds
    without local planes (the rocks alone). The residual variance is robust (1.4826 MAD,
    over the residuals' components for ``"point"``). Fewer than 6 correspondences: n of
    them, H zero, variance infinite, constraint 0."""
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


def check_registration(
    pose: Array,
    guess: Array,
    T_prev: Array,
    source: Array,
    target: Array,
    tree,
    max_distance_m: float,
    options: KissOptions,
) -> Registration:
    """The quality of a seeded registration (``registration_quality``: point-to-point where
    ``options.no_ground``, else point-to-plane) with its deviation from the guess.

    ``pose``, ``guess`` and ``T_prev`` (the previous scan's pose) are T_lidar0_lidar (4, 4);
    ``source``, ``target``, ``tree`` and ``max_distance_m`` as in ``registration_quality``.
    ``fallback`` is set where the constraint is below ``options.min_constraint`` or the pose
    parts from the guess by more than ``max_deviation_m`` or ``max_deviation_deg``: the
    caller keeps the guess then."""
    inc = invert(T_prev) @ pose
    metric = "point" if options.no_ground else "plane"
    reg = registration_quality(source, inc, target, tree, max_distance_m, metric)
    dev = invert(guess) @ pose
    angle = rotation_angle(dev[:3, :3])
    reg = dataclasses.replace(
        reg, deviation_m=float(np.linalg.norm(dev[:3, 3])), deviation_deg=math.degrees(angle)
    )
    strays = (
        reg.deviation_m > options.max_deviation_m or reg.deviation_deg > options.max_deviation_deg
    )
    if reg.constraint < options.min_constraint or strays:
        return dataclasses.replace(reg, fallback=True)
    return reg
