"""The raycasting scene: a site's terrain and rocks in one Open3D ``RaycastingScene``.

Built once per site and reused for every scan. Vertices are stored relative to a local
``origin`` (the centre of the site's extent, at the mean terrain height) so that Open3D's
float32 keeps sub-millimetre precision over a 400 m site (float32 spacing at 200 m is 15 um).
Each mesh is one Open3D geometry; a hit's label is looked up from the geometry id and the
primitive (triangle) id Open3D returns, in the mesh's own per-triangle ``labels``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
from numpy.typing import NDArray
from roverslam.datasets.records import GROUND_LABEL, Mesh, Site

Array = NDArray[np.float64]
MISS = np.uint32(0xFFFFFFFF)  # Open3D's invalid geometry id

# Lambertian reflectance at the LIDAR's near-infrared wavelength (renderer intensity model):
# Martian regolith is dark (~0.25 near 900 nm, cf. Bell et al. 2008, Mars Pathfinder/MER
# spectra); rocks are somewhat brighter.
ALBEDO_GROUND = 0.25
ALBEDO_ROCK = 0.35


@dataclass(frozen=True, slots=True)
class CastResult:
    """Raw first hits of a batch of rays (misses have range inf and label MISS_LABEL)."""

    range_m: NDArray[np.float32]  # (R,) distance along the unit ray [m], inf on a miss
    geometry: NDArray[np.uint32]  # (R,) Open3D geometry id (MISS on a miss)
    primitive: NDArray[np.uint32]  # (R,) triangle index within that geometry
    normal: NDArray[np.float32]  # (R, 3) unit normal of the triangle hit, world frame


class LidarScene:
    """Terrain and rock meshes in one Open3D RaycastingScene, in a local frame."""

    def __init__(
        self, meshes: list[Mesh], origin: Array | None = None, albedos: list[float] | None = None
    ) -> None:
        meshes = [m for m in meshes if len(m.triangles)]
        if origin is None:
            v = np.concatenate([m.vertices for m in meshes]) if meshes else np.zeros((1, 3))
            lo, hi = v.min(axis=0), v.max(axis=0)
            origin = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, float(v[:, 2].mean())])
        self.origin = np.asarray(origin, dtype=np.float64)
        self._scene = o3d.t.geometry.RaycastingScene()
        labels, albedo = [], []
        albedos = albedos or [
            ALBEDO_GROUND if np.all(m.labels == GROUND_LABEL) else ALBEDO_ROCK for m in meshes
        ]
        for m, a in zip(meshes, albedos, strict=True):
            gid = self._scene.add_triangles(
                o3d.core.Tensor(np.ascontiguousarray(m.vertices - self.origin, np.float32)),
                o3d.core.Tensor(np.ascontiguousarray(m.triangles, np.uint32)),
            )
            if gid != len(labels):
                raise RuntimeError("Open3D geometry ids are expected to count from 0")
            labels.append(np.asarray(m.labels, dtype=np.uint32))
            albedo.append(a)
        # one flat table: label of triangle p of geometry g is flat[offset[g] + p]
        self.label_offsets = np.cumsum([0] + [len(x) for x in labels])[:-1].astype(np.uint32)
        self.label_table = np.concatenate(labels + [np.zeros(1, np.uint32)])
        self.albedo_table = np.asarray(albedo + [0.0], dtype=np.float32)
        self.n_triangles = int(sum(len(x) for x in labels))

    @classmethod
    def from_site(
        cls, site: Site, bounds: tuple[float, float, float, float] | None = None
    ) -> LidarScene:
        """The site's terrain (label 0) and every rock (label k) in one scene; with ``bounds``
        (x_min, x_max, y_min, y_max) [m], only the triangles reaching into them (a tile)."""
        x0, x1, y0, y1 = site.extent if bounds is None else bounds
        z0 = float(np.mean(site.heightfield.heights))
        meshes = [site.terrain, site.rock_mesh]
        if bounds is not None:
            meshes = [crop_mesh(m, bounds) for m in meshes]
        return cls(meshes, np.array([(x0 + x1) / 2, (y0 + y1) / 2, z0]))

    # --- queries ---------------------------------------------------------------------------

    def cast_local(self, rays: NDArray[np.float32], nthreads: int = 0) -> dict:
        """Open3D ``cast_rays`` on (R, 6) float32 rays already in the local frame (raw dict of
        numpy arrays). The bare call the renderer is benchmarked against."""
        res = self._scene.cast_rays(o3d.core.Tensor.from_numpy(rays), nthreads=nthreads)
        return {k: v.numpy() for k, v in res.items()}

    def cast(self, origins: Array, directions: Array, nthreads: int = 0) -> CastResult:
        """First hits of rays from world ``origins`` (R, 3) along unit ``directions`` (R, 3)."""
        o = np.broadcast_to(
            np.asarray(origins, dtype=np.float64) - self.origin, np.shape(directions)
        )
        rays = np.empty((len(o), 6), dtype=np.float32)
        rays[:, :3] = o
        rays[:, 3:] = directions
        r = self.cast_local(rays, nthreads)
        return CastResult(r["t_hit"], r["geometry_ids"], r["primitive_ids"], r["primitive_normals"])

    def labels_of(
        self, geometry: NDArray[np.uint32], primitive: NDArray[np.uint32]
    ) -> NDArray[np.uint32]:
        """(R,) uint32 label of each hit (0 ground, k rock k); only valid where it hit."""
        return self.label_table[self.label_offsets[geometry] + primitive]

    def albedo_of(self, geometry: NDArray[np.uint32]) -> NDArray[np.float32]:
        """(R,) float32 reflectance of each geometry hit."""
        return self.albedo_table[geometry]

    def first_label(self, origins: Array, targets: Array) -> NDArray[np.int64]:
        """Label of the first surface on each segment origin -> target (-1 if nothing before
        the target). Used for line-of-sight checks."""
        d = np.asarray(targets, float) - np.asarray(origins, float)
        dist = np.linalg.norm(d, axis=1)
        hit = self.cast(origins, d / dist[:, None])
        out = np.full(len(d), -1, dtype=np.int64)
        ok = np.isfinite(hit.range_m) & (hit.range_m <= dist)
        out[ok] = self.labels_of(hit.geometry[ok], hit.primitive[ok])
        return out


def crop_mesh(mesh: Mesh, bounds: tuple[float, float, float, float]) -> Mesh:
    """The triangles of ``mesh`` with a vertex inside ``bounds`` (x_min, x_max, y_min, y_max)."""
    x0, x1, y0, y1 = bounds
    v = mesh.vertices
    inside = (v[:, 0] >= x0) & (v[:, 0] <= x1) & (v[:, 1] >= y0) & (v[:, 1] <= y1)
    keep = inside[mesh.triangles].any(axis=1)
    tri = mesh.triangles[keep]
    used, inverse = np.unique(tri, return_inverse=True)
    return Mesh(v[used], inverse.reshape(-1, 3).astype(np.int32), mesh.labels[keep])


class SceneTiles:
    """Scenes of square tiles of a large site, built on demand and cached (``cache`` most
    recent): ``scene_at(x, y)`` covers the tile holding (x, y) plus ``margin_m`` around it, so
    a LIDAR anywhere in the tile sees everything within ``margin_m``. Swap it into a renderer
    (``renderer.scene = tiles.scene_at(x, y)``) as the rover moves."""

    def __init__(
        self, site: Site, tile_m: float = 200.0, margin_m: float = 90.0, cache: int = 2
    ) -> None:
        self.site, self.tile_m, self.margin_m, self.cache = site, tile_m, margin_m, cache
        self._scenes: dict[tuple[int, int], LidarScene] = {}

    def key(self, x: float, y: float) -> tuple[int, int]:
        x0, _, y0, _ = self.site.extent
        return int((x - x0) // self.tile_m), int((y - y0) // self.tile_m)

    def scene_at(self, x: float, y: float) -> LidarScene:
        k = self.key(x, y)
        if k in self._scenes:
            self._scenes[k] = self._scenes.pop(k)  # most recent last
            return self._scenes[k]
        x0, _, y0, _ = self.site.extent
        bx, by = x0 + k[0] * self.tile_m, y0 + k[1] * self.tile_m
        m = self.margin_m
        scene = LidarScene.from_site(
            self.site, (bx - m, bx + self.tile_m + m, by - m, by + self.tile_m + m)
        )
        self._scenes[k] = scene
        while len(self._scenes) > self.cache:
            self._scenes.pop(next(iter(self._scenes)))
        return scene
