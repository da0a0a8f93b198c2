"""Exact-geometry scenes for the perception tests: planes, walls and spheres as Meshes."""

from __future__ import annotations

import numpy as np
import trimesh
from roverslam.datasets.records import Mesh
from roverslam.perception.lidar import LidarModel


def plane_mesh(z: float = 0.0, half: float = 300.0, label: int = 0) -> Mesh:
    """A square at height ``z`` [m], normal up."""
    v = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]])
    t = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32)
    return Mesh(v, t, np.full(2, label, np.int32))


def wall_mesh(x: float, half: float = 300.0) -> Mesh:
    """A vertical square in the plane X = ``x`` [m] (label 0)."""
    v = np.array([[x, -half, -half], [x, half, -half], [x, half, half], [x, -half, half]])
    t = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32)
    return Mesh(v, t, np.zeros(2, np.int32))


def sphere_mesh(centre, radius: float, label: int, subdivisions: int = 4) -> Mesh:
    """An icosphere: its vertices on the sphere, faces inside by < 0.2 % of the radius."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    v = np.asarray(m.vertices) + np.asarray(centre, dtype=float)
    return Mesh(v, np.asarray(m.faces, np.int32), np.full(len(m.faces), label, np.int32))


def fan_model(elev_deg, columns: int = 360, max_range_m: float = 100.0, **kw) -> LidarModel:
    """A LIDAR with the given elevations, no beam offsets, every effect off unless asked."""
    el = np.radians(np.sort(np.asarray(elev_deg, dtype=float)))
    m = LidarModel(
        "test", el, np.zeros_like(el), np.zeros_like(el), columns, 10.0, 0.1, max_range_m, 0.02
    )
    return m.ideal().with_(**kw)
