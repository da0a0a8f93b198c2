"""Truth-side clearance of a driven rover: its footprint against the rock meshes, its body
against the terrain (scoring kernels: arrays in, arrays out, no state).

- Rocks: each rock mesh is reduced to its enclosing circle in plan (the farthest vertex from
  the rock's centre), and the footprint rectangle (wheelbase + wheel diameter by track + wheel
  width, ``Vehicle.half_extent``) is measured against it (``traverse.footprint_clearance``). Any
  overlap counts as contact: a rock low enough to pass between the wheels is scored as hit,
  the conservative reading.
- Terrain: the body's underside is taken as the plane ``belly_height_m`` above the base frame
  (the plane fitted through the wheel contacts, ``Vehicle.pose``) over the footprint; its
  clearance is its height above the terrain at a grid of points over the footprint, negative
  where the ground rises through it (a high-centred rover).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.records import Heightfield, Site

from .terrain import terrain_height

Array = NDArray[np.float64]


def rock_plan_radii(site: Site) -> Array:
    """(K,) [m] radius of each rock's enclosing circle in plan: the largest horizontal distance
    from the rock's centre (``site.rocks[k].centre``) to a vertex of its mesh (triangle label
    = rock id); the nominal radius for a rock without mesh triangles."""
    radii = site.rock_radii.copy()
    mesh = site.rock_mesh
    if len(radii) == 0 or len(mesh.triangles) == 0:
        return radii
    ids = np.array([r.id for r in site.rocks])
    index = {int(i): k for k, i in enumerate(ids)}
    tri_rock = np.array([index.get(int(lab), -1) for lab in mesh.labels])
    keep = tri_rock >= 0
    v = mesh.triangles[keep].ravel()
    k = np.repeat(tri_rock[keep], 3)
    d = np.hypot(*(mesh.vertices[v, :2] - site.rock_centres[k, :2]).T)
    out = np.zeros(len(radii))
    np.maximum.at(out, k, d)
    return np.where(out > 0.0, out, radii)


def body_clearance(
    poses: Array,
    heightfield: Heightfield,
    half_extent: Array,
    belly_height_m: float,
    n: int = 7,
) -> Array:
    """(N,) [m] smallest height of the body's underside above the terrain at each pose.

    ``poses`` (N, 4, 4) T_world_base (base on the ground under the rover centre, z along the
    contact normal); the underside is the rectangle of ``half_extent`` (2,) [m] (x, y) at
    ``belly_height_m`` [m] along the base z axis, sampled on an n x n grid."""
    P = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    gx = np.linspace(-half_extent[0], half_extent[0], n)
    gy = np.linspace(-half_extent[1], half_extent[1], n)
    X, Y = np.meshgrid(gx, gy)
    body = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, belly_height_m)])  # (n^2, 3)
    world = np.einsum("nij,pj->npi", P[:, :3, :3], body) + P[:, None, :3, 3]  # (N, n^2, 3)
    ground = terrain_height(heightfield, world[..., 0].ravel(), world[..., 1].ravel())
    return (world[..., 2] - ground.reshape(world.shape[:2])).min(axis=1)
