"""SE(3)/SE(2) helpers on plain numpy arrays.

Conventions: ``T_a_b`` is a float64 (4, 4) homogeneous transform mapping
b-frame coordinates into frame a, so ``T_world_lidar = T_world_base @ T_base_lidar``.
Trajectories are (N, 4, 4). Planar views (x, y, yaw) are derived from poses, never stored
beside them. Angles in radians.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def wrap_angle(a: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles [rad] to [-pi, pi)."""
    a = np.asarray(a, dtype=np.float64)
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def rot_z(yaw: float) -> Array:
    """(3, 3) rotation about +z by ``yaw`` [rad]."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> Array:
    """(3, 3) rotation R = Rz(yaw) Ry(pitch) Rx(roll) (aerospace z-y-x convention)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def se3(R: ArrayLike | None = None, t: ArrayLike | None = None) -> Array:
    """(4, 4) transform from a (3, 3) rotation and a (3,) translation [m]."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = np.asarray(R, dtype=np.float64)
    if t is not None:
        T[:3, 3] = np.asarray(t, dtype=np.float64)
    return T


def se3_from_planar(x: ArrayLike, y: ArrayLike, yaw: ArrayLike, z: ArrayLike = 0.0) -> Array:
    """Poses from planar states: scalars give (4, 4), arrays of length N give (N, 4, 4)."""
    x, y, yaw, z = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (x, y, yaw, z)))
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.zeros(x.shape + (4, 4))
    T[..., 0, 0], T[..., 0, 1] = c, -s
    T[..., 1, 0], T[..., 1, 1] = s, c
    T[..., 2, 2] = 1.0
    T[..., 3, 3] = 1.0
    T[..., 0, 3], T[..., 1, 3], T[..., 2, 3] = x, y, z
    return T


def planar_from_se3(T: ArrayLike) -> Array:
    """(x, y, yaw) of (4, 4) -> (3,) or (N, 4, 4) -> (N, 3); yaw is the heading of the x axis."""
    T = np.asarray(T, dtype=np.float64)
    yaw = np.arctan2(T[..., 1, 0], T[..., 0, 0])
    return np.stack([T[..., 0, 3], T[..., 1, 3], yaw], axis=-1)


def invert(T: ArrayLike) -> Array:
    """Inverse of (4, 4) or (N, 4, 4) rigid transforms, using R^T rather than a general inverse."""
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    Ti = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    Ti[..., :3, :3] = Rt
    Ti[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    Ti[..., 3, 3] = 1.0
    return Ti


def compose(*Ts: ArrayLike) -> Array:
    """Left-to-right product T_0 @ T_1 @ ... of (4, 4) or broadcastable (N, 4, 4) transforms."""
    out = np.asarray(Ts[0], dtype=np.float64)
    for T in Ts[1:]:
        out = out @ np.asarray(T, dtype=np.float64)
    return out


def transform_points(T: ArrayLike, points: ArrayLike) -> Array:
    """Apply a (4, 4) transform to (N, 3) points; returns float64 (N, 3)."""
    T = np.asarray(T, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    return p @ T[:3, :3].T + T[:3, 3]


def se2_between(a: ArrayLike, b: ArrayLike) -> Array:
    """Relative planar motion (dx, dy, dyaw) of pose b seen from pose a; (3,) or (N, 3)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[..., 2] - a[..., 2])], axis=-1)
