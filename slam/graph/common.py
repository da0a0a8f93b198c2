"""What the graphs of this package share: Pose2 conversions, the tangent-frame rotation of
covariances, the bearing-range factor of an observation, and the QR iSAM2 they solve with.

Covariances: GTSAM's Pose2 tangent space is the body frame (retraction x * Exp(xi)), so a
marginal Sigma_body becomes J Sigma_body J^T in the world frame with J = diag(R(psi), 1); the
prior's P0 and each odometry covariance (given in the start pose's frame) go the other way.
Keys: X(k) a pose, L(id) a landmark or beacon, W(n) a walking landmark's n-th later variable
(``gtsam.symbol_shorthand``, as GTSAM's examples).
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from typing import Literal

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X
from scipy.linalg import solve_triangular

from ..estimate import Array

Solver = Literal["isam2", "lm"]
Optimizer = Literal["gauss-newton", "dogleg"]
OPTIMIZERS: tuple[str, ...] = ("gauss-newton", "dogleg")
Factorization = Literal["QR", "CHOLESKY"]
FACTORIZATIONS: tuple[str, ...] = ("QR", "CHOLESKY")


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
    factorization: Factorization = "QR",
) -> gtsam.ISAM2:
    """The iSAM2 of these graphs, QR by default. ``partial_check``: the relinearisation check
    descends only into the cliques the update touched (Kaess et al. 2012, Sec. 4.3, "partial
    relinearization check"); ``wildfire``: back-substitution stops below a change of that
    many tangent units (m, rad) a variable (Kaess et al. 2012, Alg. 7; GTSAM's default 0.001).
    ``optimizer``: each update's step, Gauss-Newton or Powell's dogleg (a trust region of
    GTSAM's default initial radius, adapted each update: Rosen, Kaess & Leonard 2012, RISE;
    it evaluates the whole graph's error and gradient at each update, so it costs more).
    ``factorization``: each clique's elimination, Householder QR of its stacked Jacobian
    rows or Cholesky of their summed information (GTSAM's ``EliminatePreferCholesky``, QR
    where a factor has a constrained noise model). QR's cost grows with the rows stacked on a
    clique, Cholesky's with the clique's dimension alone: where many rocks are in reach the
    top clique gathers hundreds of cached factors of a wide separator each, and QR costs
    several times Cholesky (docs/design/graph_walk.md, "Dense rock fields")."""
    params = gtsam.ISAM2Params()
    params.setFactorization(factorization)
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


def _heap_trim():
    """glibc's ``malloc_trim`` (None elsewhere): ``release_freed_memory``."""
    try:
        return ctypes.CDLL("libc.so.6").malloc_trim
    except (OSError, AttributeError):
        return None


_MALLOC_TRIM = _heap_trim()


def release_freed_memory() -> None:
    """Return the C heap's free pages to the operating system (glibc's ``malloc_trim(0)``;
    nothing where there is none). A freed Bayes tree is tens of thousands of blocks of the
    C heap, which glibc keeps resident for reuse: the fresh tree built next (chain.py,
    ``_Chain._fresh``) is of other sizes and takes new pages beside them, so the process
    held both trees' pages. Called only between freeing a tree and building its successor;
    it changes no result."""
    if _MALLOC_TRIM is not None:
        _MALLOC_TRIM(0)


def marginal_blocks(isam: gtsam.ISAM2, keys: Sequence[int], dims: Sequence[int]) -> list[Array]:
    """Each key's marginal covariance (dim, dim) (GTSAM's tangent, as ``marginalCovariance``),
    ``dims[i]`` that of ``keys[i]``, from one joint Bayes net of ``keys``: its square-root
    information R inverted once (back-substitution), each block the product of the key's rows
    of R^-1. ``marginalCovariance`` marginalises the clique holding the key anew at each call,
    which costs the whole clique each time where the keys share a large root clique (the
    keys re-eliminated last for it: ``landmark._isam2_solve``, ``landmark._lm_solve``)."""
    if not len(keys):
        return []
    dim = dict(zip(keys, dims, strict=True))
    bn = isam.jointBayesNet(gtsam.KeyVector(list(keys)))
    R = bn.matrix()[0]  # columns: each conditional's frontals in turn
    row, at = 0, {}
    for i in range(bn.size()):
        c = bn.at(i)
        rows, ks = c.R().shape[0], iter(c.keys())
        while rows:
            key = next(ks)
            at[key] = row
            row += dim[key]
            rows -= dim[key]
    Ri = solve_triangular(R, np.eye(len(R)), lower=False)
    out = []
    for key in keys:
        b = Ri[at[key] : at[key] + dim[key]]
        out.append(b @ b.T)
    return out


def _lm_params(factorization: Factorization = "QR") -> gtsam.LevenbergMarquardtParams:
    """Batch Levenberg-Marquardt of these graphs: relative error tolerance 1e-6, at most 100
    iterations, multifrontal QR or Cholesky (``factorization``, as ``_isam2``'s)."""
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-6)
    params.setMaxIterations(100)
    params.setLinearSolverType(f"MULTIFRONTAL_{factorization}")
    return params
