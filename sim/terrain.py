"""Sites: a terrain heightfield with slope and fractal relief, and rocks seated on it.

- Relief: spectral synthesis of a fractional-Brownian surface (Voss 1988; Shepard et al. 2001,
  "The roughness of natural terrain", JGR 106(E12)): amplitude ~ (k^2 + k_0^2)^(-(H + 1) / 2),
  with Hurst exponent H, a roll-off k_0 = 1 / longest wavelength, scaled to an rms height.
- Hills (``site.hills``): raised-cosine mounds, h(r) = H (1 + cos(pi r / R)) / 2 inside the
  footprint radius R, 0 beyond (roverslam's choice: compact, smooth, its steepest flank
  atan(pi H / (2 R)) at r = R / 2 known in closed form), added to the slope and the relief.
- Rocks: sizes from the Golombek & Rapp (1997) model of Mars landing sites, "Size-frequency
  distributions of rocks on Mars and Earth analog sites", JGR 102(E2): cumulative fractional area
  covered by rocks of diameter >= D is F_k(D) = k exp(-q(k) D), q(k) = 1.79 + 0.152 / k, so the
  number density per unit diameter is n(D) = k q exp(-q D) / (pi D^2 / 4).
- Height and normal queries interpolate on the mesh's own triangles, so they agree with the
  rendered ground exactly.
"""

from __future__ import annotations

import logging
import math

import numba as nb
import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray
from roverslam.datasets.config import Hill, Rocks, Scenario, SiteConfig, heightfield_too_large
from roverslam.datasets.errors import ConfigError
from roverslam.datasets.records import Heightfield, Landmark, Mesh, Site, SoilMap
from roverslam.datasets.rock_population import golombek_rapp_density

log = logging.getLogger(__name__)

Array = NDArray[np.float64]


# --- kernels ---------------------------------------------------------------------------------


def fractal_relief(
    shape: tuple[int, int],
    resolution: float,
    rms: float,
    hurst: float,
    wavelength: float,
    rng: np.random.Generator,
) -> Array:
    """(ny, nx) [m] zero-mean fractal heights with the given rms, by spectral synthesis."""
    ny, nx = shape
    if rms == 0.0:
        return np.zeros(shape)
    kx = np.fft.rfftfreq(nx, d=resolution)
    ky = np.fft.fftfreq(ny, d=resolution)
    k2 = ky[:, None] ** 2 + kx[None, :] ** 2
    amp = (k2 + (1.0 / wavelength) ** 2) ** (-(hurst + 1.0) / 2.0)
    amp[0, 0] = 0.0
    noise = rng.standard_normal((ny, nx))
    h = np.fft.irfft2(np.fft.rfft2(noise) * amp, s=(ny, nx))
    h -= h.mean()
    std = h.std()
    return h * (rms / std) if std > 0 else h


def hill_heights(hill: Hill, x: ArrayLike, y: ArrayLike) -> Array:
    """[m] the height ``hill`` adds at world (x, y) [m] (broadcast): H (1 + cos(pi r / R)) / 2
    for r = |(x, y) - centre| < R, 0 beyond (R = ``radius_m``, H = ``height_m``)."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    r = np.hypot(x - hill.centre_m[0], y - hill.centre_m[1])
    bump = 0.5 * hill.height_m * (1.0 + np.cos(np.pi * np.minimum(r / hill.radius_m, 1.0)))
    return np.where(r < hill.radius_m, bump, 0.0)


def make_heightfield(cfg: SiteConfig, rng: np.random.Generator) -> Heightfield:
    """The site's ground: uniform slope rising towards ``slope_azimuth_deg`` plus relief plus
    the hills (``hill_heights``; none: the ground as before hills existed, bit for bit).

    Refuses (ConfigError) a grid whose memory estimate passes the limit of
    ``roverslam.datasets.config``, also for a config changed with ``model_copy(update=...)``,
    which skips validation.
    """
    too_large = heightfield_too_large(cfg.extent_m, cfg.resolution_m)
    if too_large:
        raise ConfigError(f"site: {too_large}")
    x0, x1, y0, y1 = cfg.extent_m
    res = cfg.resolution_m
    nx = int(math.floor((x1 - x0) / res + 1e-9)) + 1
    ny = int(math.floor((y1 - y0) / res + 1e-9)) + 1
    xs = x0 + res * np.arange(nx)
    ys = y0 + res * np.arange(ny)
    az = math.radians(cfg.slope_azimuth_deg)
    grade = math.tan(math.radians(cfg.slope_deg))
    h = grade * (xs[None, :] * math.cos(az) + ys[:, None] * math.sin(az))
    h = h + fractal_relief(
        (ny, nx), res, cfg.roughness_m, cfg.hurst, cfg.roughness_wavelength_m, rng
    )
    for hill in cfg.hills:
        h = h + hill_heights(hill, xs[None, :], ys[:, None])
    return Heightfield(origin=np.array([x0, y0]), resolution=res, heights=h)


def heightfield_mesh(hf: Heightfield) -> Mesh:
    """Triangulate a heightfield: two triangles per cell split along (i, j)-(i+1, j+1)."""
    ny, nx = hf.heights.shape
    xs = hf.origin[0] + hf.resolution * np.arange(nx)
    ys = hf.origin[1] + hf.resolution * np.arange(ny)
    X, Y = np.meshgrid(xs, ys)
    vertices = np.column_stack([X.ravel(), Y.ravel(), hf.heights.ravel()])
    j, i = np.meshgrid(np.arange(ny - 1), np.arange(nx - 1), indexing="ij")
    v00 = (j * nx + i).ravel()
    v10, v01, v11 = v00 + 1, v00 + nx, v00 + nx + 1
    lower = np.column_stack([v00, v10, v11])  # fx >= fy
    upper = np.column_stack([v00, v11, v01])  # fx < fy
    triangles = np.stack([lower, upper], axis=1).reshape(-1, 3).astype(np.int32)
    return Mesh(vertices, triangles, np.zeros(len(triangles), dtype=np.int32))


def _cell(hf: Heightfield, x: Array, y: Array):
    ny, nx = hf.heights.shape
    u = np.clip((x - hf.origin[0]) / hf.resolution, 0.0, nx - 1.0)
    v = np.clip((y - hf.origin[1]) / hf.resolution, 0.0, ny - 1.0)
    i = np.minimum(np.floor(u).astype(np.intp), nx - 2)
    j = np.minimum(np.floor(v).astype(np.intp), ny - 2)
    fx, fy = u - i, v - j
    H = hf.heights
    return fx, fy, H[j, i], H[j, i + 1], H[j + 1, i], H[j + 1, i + 1]


@nb.njit(cache=True)
def _heights(H, x0, y0, res, x, y):  # pragma: no cover - numba
    """``terrain_height`` on flat arrays: the cell of ``_cell``, then the triangle's plane."""
    ny, nx = H.shape
    out = np.empty(x.shape[0])
    for n in range(x.shape[0]):
        u, v = (x[n] - x0) / res, (y[n] - y0) / res
        if u != u or v != v:  # NaN in, NaN out
            out[n] = np.nan
            continue
        u, v = min(max(u, 0.0), nx - 1.0), min(max(v, 0.0), ny - 1.0)
        i = min(np.intp(math.floor(u)), nx - 2)
        j = min(np.intp(math.floor(v)), ny - 2)
        fx, fy = u - i, v - j
        h00, h10, h01, h11 = H[j, i], H[j, i + 1], H[j + 1, i], H[j + 1, i + 1]
        if fx >= fy:  # the lower triangle
            out[n] = h00 + fx * (h10 - h00) + fy * (h11 - h10)
        else:
            out[n] = h00 + fx * (h11 - h01) + fy * (h01 - h00)
    return out


def terrain_height(hf: Heightfield, x: ArrayLike, y: ArrayLike) -> Array:
    """Ground height [m] at world (x, y), on the mesh's triangles; clamped to the extent."""
    x, y = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
    H = np.ascontiguousarray(hf.heights, dtype=np.float64)
    x0, y0 = float(hf.origin[0]), float(hf.origin[1])
    z = _heights(H, x0, y0, float(hf.resolution), x.ravel(), y.ravel())
    return z.reshape(x.shape)


def terrain_normal(hf: Heightfield, x: ArrayLike, y: ArrayLike) -> Array:
    """(..., 3) upward unit normal of the ground triangle under world (x, y)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    fx, fy, h00, h10, h01, h11 = _cell(hf, x, y)
    lower = fx >= fy
    dhdx = np.where(lower, h10 - h00, h11 - h01) / hf.resolution
    dhdy = np.where(lower, h11 - h10, h01 - h00) / hf.resolution
    n = np.stack([-dhdx, -dhdy, np.ones_like(dhdx)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def sample_diameters(cfg: Rocks, n: int, rng: np.random.Generator) -> Array:
    """``n`` diameters [m] in [min, max] drawn from the Golombek-Rapp size-frequency law."""
    D = np.linspace(cfg.min_diameter_m, cfg.max_diameter_m, 2049)
    if D[-1] == D[0]:
        return np.full(n, D[0])
    pdf = golombek_rapp_density(D, cfg.abundance_k)
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (pdf[1:] + pdf[:-1]) * np.diff(D))])
    return np.interp(rng.random(n) * cdf[-1], cdf, D)


def golombek_rapp_count(cfg: Rocks, area_m2: float) -> int:
    """Expected number of rocks in [min, max] diameter over ``area_m2`` for abundance k."""
    D = np.linspace(cfg.min_diameter_m, cfg.max_diameter_m, 2049)
    pdf = golombek_rapp_density(D, cfg.abundance_k)
    return int(round(area_m2 * float(np.sum(0.5 * (pdf[1:] + pdf[:-1]) * np.diff(D)))))


def place_rocks(
    cfg: SiteConfig,
    start: tuple[float, float],
    target: tuple[float, float],
    rng: np.random.Generator,
    via: tuple[tuple[float, float], ...] = (),
) -> tuple[Array, Array]:
    """Non-overlapping rock footprints: (K, 2) centres [m] and (K,) radii [m].

    ``on_path`` rocks sit on the straight start-target line (the paper's Fig. 3 hazards), the
    rest are uniform over the extent; none within ``keep_clear_m`` of start, target or a ``via``
    point of the route, and every pair at least ``clearance_m`` apart.
    """
    rc = cfg.rocks
    x0, x1, y0, y1 = cfg.extent_m
    n = rc.count if rc.model == "count" else golombek_rapp_count(rc, (x1 - x0) * (y1 - y0))
    radii = np.sort(sample_diameters(rc, n + rc.on_path, rng))[::-1] / 2.0  # big ones first
    cell = 2.0 * radii[0] + rc.clearance_m if len(radii) else 1.0
    s, g = np.asarray(start, float), np.asarray(target, float)
    clear = np.array([s, g, *[np.asarray(v, float) for v in via]])
    placed = _Footprints(cfg.extent_m, cell, rc.clearance_m, clear, rc.keep_clear_m)
    path_idx = set(rng.choice(len(radii), size=min(rc.on_path, len(radii)), replace=False))
    fractions = iter(np.linspace(0.0, 1.0, rc.on_path + 2)[1:-1])
    for idx, r in enumerate(radii):
        if idx in path_idx:
            f = next(fractions)
            for attempt in range(50):  # on the line; slide along it if the spot is taken
                p = s + (f + (rng.normal(0.0, 0.02) if attempt else 0.0)) * (g - s)
                if placed.fits(p, r):
                    placed.add(p, r)
                    break
            continue
        for _ in range(100):
            p = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
            if placed.fits(p, r):
                placed.add(p, r)
                break
    centres, kept = placed.centres, placed.kept
    # the config refuses only what cannot fit (datasets/config/checks.py _rocks_do_not_fit)
    if len(kept) < len(radii):
        log.warning("site.rocks: placed %d of the %d rocks asked for (no room left for the rest "
                    "at clearance_m %g m)", len(kept), len(radii), rc.clearance_m)  # fmt: skip
    return np.array(centres, dtype=np.float64).reshape(-1, 2), np.array(kept, dtype=np.float64)


class _Footprints:
    """The rock footprints placed so far, in a grid of ``cell`` [m] (at least the largest
    footprint's diameter plus the clearance, so a neighbour can only be in the 3 x 3 cells
    about a point)."""

    def __init__(self, extent_m, cell: float, clearance_m: float, clear: Array, keep_clear_m):
        self.extent_m, self.cell, self.clearance_m = extent_m, cell, clearance_m
        self.clear, self.keep_clear_m = clear, keep_clear_m  # (M, 2) points kept clear [m]
        self.grid: dict[tuple[int, int], list[int]] = {}
        self.centres: list[tuple[float, float]] = []
        self.kept: list[float] = []

    def fits(self, p: Array, r: float) -> bool:
        """Whether a footprint of radius ``r`` at ``p`` lies inside the extent, ``keep_clear_m``
        from the clear points and ``clearance_m`` from every footprint placed."""
        x0, x1, y0, y1 = self.extent_m
        if not (x0 + r <= p[0] <= x1 - r and y0 + r <= p[1] <= y1 - r):
            return False
        if np.hypot(*(self.clear - p).T).min() < self.keep_clear_m + r:
            return False
        ci, cj = int(p[0] // self.cell), int(p[1] // self.cell)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                for k in self.grid.get((ci + di, cj + dj), ()):
                    q = self.centres[k]
                    if math.hypot(p[0] - q[0], p[1] - q[1]) < r + self.kept[k] + self.clearance_m:
                        return False
        return True

    def add(self, p: Array, r: float) -> None:
        """Place the footprint of radius ``r`` [m] at ``p``."""
        key = (int(p[0] // self.cell), int(p[1] // self.cell))
        self.grid.setdefault(key, []).append(len(self.centres))
        self.centres.append((float(p[0]), float(p[1])))
        self.kept.append(float(r))


def rock_mesh(
    centre: Array, radius: float, irregularity: float, rng: np.random.Generator
) -> trimesh.Trimesh:
    """A closed, watertight rock: an icosphere with optional radial noise (``_merge`` labels
    its faces)."""
    m = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    scale = 1.0 + irregularity * rng.uniform(-1.0, 1.0, len(m.vertices))
    return trimesh.Trimesh(m.vertices * (radius * scale)[:, None] + centre, m.faces, process=False)


# --- the site --------------------------------------------------------------------------------


def build_site(scenario: Scenario, seed: int | None = None) -> Site:
    """The scenario's site, bit for bit the same for the same config and seed.

    ``seed`` defaults to ``scenario.seed``; the terrain and the rocks draw from independent
    child streams of ``SeedSequence(seed)`` so a change of rock count keeps the ground.
    """
    cfg = scenario.site
    ss = np.random.SeedSequence(scenario.seed if seed is None else seed)
    rng_ground, rng_rocks, rng_shape = (np.random.default_rng(s) for s in ss.spawn(3))
    hf = make_heightfield(cfg, rng_ground)
    terrain = heightfield_mesh(hf)
    ms = scenario.mission
    centres2, radii = place_rocks(cfg, ms.start_m, ms.target_m, rng_rocks, ms.via_m)
    burial = 2.0 * cfg.rocks.burial_fraction
    z = terrain_height(hf, centres2[:, 0], centres2[:, 1]) + radii * (1.0 - burial)
    rocks = tuple(
        Landmark(id=k + 1, centre=np.array([c[0], c[1], zc]), radius=float(r))
        for k, (c, zc, r) in enumerate(zip(centres2, z, radii, strict=True))
    )
    meshes = [rock_mesh(lm.centre, lm.radius, cfg.rocks.irregularity, rng_shape) for lm in rocks]
    rock_mesh_all = _merge(meshes, [lm.id for lm in rocks])
    ny, nx = hf.heights.shape
    soil_map = SoilMap(names=(cfg.soil,), index=np.zeros((ny - 1, nx - 1), dtype=np.uint8))
    return Site(terrain, hf, rocks, rock_mesh_all, soil_map, hf.extent)


def _merge(meshes: list[trimesh.Trimesh], labels: list[int]) -> Mesh:
    if not meshes:
        return Mesh(np.zeros((0, 3)), np.zeros((0, 3), np.int32), np.zeros(0, np.int32))
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    vertices = np.concatenate([m.vertices for m in meshes])
    triangles = np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=True)])
    lab = np.concatenate(
        [np.full(len(m.faces), k, np.int32) for m, k in zip(meshes, labels, strict=True)]
    )
    return Mesh(np.ascontiguousarray(vertices, np.float64), triangles.astype(np.int32), lab)
