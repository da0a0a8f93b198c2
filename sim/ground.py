"""Grounds the rover drives on, and the ground-plane frame under it.

``PlaneGround`` is an analytic uniform slope (the slope study); ``HeightfieldGround`` queries the
site through ``sim.terrain.terrain_height`` (the mesh's own triangles). The contact plane is the
least-squares plane through the six wheel contacts.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from roverslam.sim.terrain import terrain_height

Array = NDArray[np.float64]


class PlaneGround:
    """A uniform slope rising at ``slope_deg`` towards ``azimuth_deg`` (from +x, CCW)."""

    def __init__(self, slope_deg: float, azimuth_deg: float = 90.0):
        a = math.radians(azimuth_deg)
        self.grad = math.tan(math.radians(slope_deg)) * np.array([math.cos(a), math.sin(a)])

    def height(self, x: Array, y: Array) -> Array:
        return self.grad[0] * np.asarray(x) + self.grad[1] * np.asarray(y)


class HeightfieldGround:
    """The site's ground, queried through ``sim.terrain.terrain_height``."""

    def __init__(self, heightfield):
        self.hf = heightfield

    def height(self, x: Array, y: Array) -> Array:
        return terrain_height(self.hf, x, y)


def fit_plane_normal(xy: Array, z: Array) -> Array:
    """Upward unit normal of the least-squares plane z = a + b x + c y through the points."""
    n = len(z)  # the means as ndarray.mean takes them (sum, then divide), without its overhead
    dx = xy[:, 0] - np.add.reduce(xy[:, 0]) / n
    dy = xy[:, 1] - np.add.reduce(xy[:, 1]) / n
    dz = z - np.add.reduce(z) / n
    sxx, syy, sxy = dx @ dx, dy @ dy, dx @ dy
    sxz, syz = dx @ dz, dy @ dz
    det = sxx * syy - sxy * sxy  # normal equations of the centred fit
    b = (sxz * syy - syz * sxy) / det
    c = (syz * sxx - sxz * sxy) / det
    nrm = math.sqrt(b * b + c * c + 1.0)
    return np.array([-b / nrm, -c / nrm, 1.0 / nrm])


def ground_frame(normal: Array, heading: Array) -> tuple[Array, Array]:
    """Body x (heading projected into the ground plane) and y = n x x_b, unit vectors."""
    n = normal
    xb = heading - (heading[0] * n[0] + heading[1] * n[1] + heading[2] * n[2]) * n
    xb = xb / math.sqrt(xb[0] ** 2 + xb[1] ** 2 + xb[2] ** 2)
    yb = np.array(
        [n[1] * xb[2] - n[2] * xb[1], n[2] * xb[0] - n[0] * xb[2], n[0] * xb[1] - n[1] * xb[0]]
    )
    return xb, yb
