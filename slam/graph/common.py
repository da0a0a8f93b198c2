"""What the graphs of this package share: Pose2 conversions, the tangent-frame rotation of
covariances, the bearing-range factor of an observation, and the QR iSAM2 they solve with.

Covariances: GTSAM's Pose2 tangent space is the body frame (retraction x * Exp(xi)), so a
marginal Sigma_body becomes J Sigma_body J^T in the world frame with J = diag(R(psi), 1); the
prior's P0 and each odometry covariance (given in the start pose's frame) go the other way.
Keys: X(k) a pose, L(id) a landmark or beacon, W(n) a walking landmark's n-th later variable
(``gtsam.symbol_shorthand``, as GTSAM's examples).
"""

from __future__ import annotations

from typing import Literal

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

from ..estimate import Array

Solver = Literal["isam2", "lm"]
Optimizer = Literal["gauss-newton", "dogleg"]
OPTIMIZERS: tuple[str, ...] = ("gauss-newton", "dogleg")


def _J(psi: float) -> Array:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def body_to_world(cov_body: Array, psi: float) -> Array:
    """Pose2 marginal (3, 3) from GTSAM's body frame into the world frame."""
    J = _J(psi)
    return J @ cov_body @ J.T


def world_to_body(cov_world: Array, psi: float) -> Array:
    J = _J(psi)
    return J.T @ cov_world @ J


def _pose(q: Array) -> gtsam.Pose2:
    return gtsam.Pose2(float(q[0]), float(q[1]), float(q[2]))


def _q(p: gtsam.Pose2) -> Array:
    return np.array([p.x(), p.y(), p.theta()])


def _bearing_range(k: int, key: int, o) -> gtsam.BearingRangeFactor2D:
    # GTSAM's BearingRange measurement is ordered (bearing, range)
    model = gtsam.noiseModel.Gaussian.Covariance(np.asarray(o.covariance)[::-1, ::-1].copy())
    return gtsam.BearingRangeFactor2D(X(k), key, gtsam.Rot2.fromAngle(o.bearing), o.range, model)


def _isam2(
    relinearize_skip: int = 1,
    partial_check: bool = False,
    wildfire: float = 0.001,
    optimizer: Optimizer = "gauss-newton",
) -> gtsam.ISAM2:
    """The QR iSAM2 of these graphs. ``partial_check``: the relinearisation check descends
    only into the cliques the update touched (Kaess et al. 2012, Sec. 4.3, "partial
    relinearization check"); ``wildfire``: back-substitution stops below a change of that
    many tangent units (m, rad) a variable (Kaess et al. 2012, Alg. 7; GTSAM's default 0.001).
    ``optimizer``: each update's step, Gauss-Newton or Powell's dogleg (a trust region of
    GTSAM's default initial radius, adapted each update: Rosen, Kaess & Leonard 2012, RISE;
    it evaluates the whole graph's error and gradient at each update, so it costs more)."""
    params = gtsam.ISAM2Params()
    # QR: Cholesky of this information matrix (5 m prior against mm-level relative
    # constraints and a 1e-5 rad heading prior) is declared indeterminate
    params.setFactorization("QR")
    params.setRelinearizeThreshold(0.1)  # 0.01 costs 3x the time for the same estimate
    params.relinearizeSkip = relinearize_skip
    params.enablePartialRelinearizationCheck = partial_check
    if optimizer == "dogleg":
        step = gtsam.ISAM2DoglegParams()
    else:
        step = gtsam.ISAM2GaussNewtonParams()
    step.setWildfireThreshold(wildfire)
    params.setOptimizationParams(step)
    return gtsam.ISAM2(params)


def _lm_params() -> gtsam.LevenbergMarquardtParams:
    """Batch Levenberg-Marquardt of these graphs: relative error tolerance 1e-6, at most 100
    iterations, multifrontal QR (see ``_isam2``)."""
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-6)
    params.setMaxIterations(100)
    params.setLinearSolverType("MULTIFRONTAL_QR")
    return params
