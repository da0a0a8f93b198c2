from __future__ import annotations

import numpy as np
import pytest
from roverslam.datasets.config import Scenario
from roverslam.sim.terrain import (
    build_site,
    golombek_rapp_count,
    golombek_rapp_density,
    heightfield_mesh,
    make_heightfield,
    terrain_height,
    terrain_normal,
)


def test_same_seed_same_site_bit_for_bit(small_scenario: Scenario) -> None:
    a, b = build_site(small_scenario), build_site(small_scenario)
    assert a.heightfield.heights.tobytes() == b.heightfield.heights.tobytes()
    assert a.rock_mesh.vertices.tobytes() == b.rock_mesh.vertices.tobytes()
    assert a.rock_centres.tobytes() == b.rock_centres.tobytes()
    c = build_site(small_scenario, seed=small_scenario.seed + 1)
    assert c.rock_centres.tobytes() != a.rock_centres.tobytes()


def test_rocks_do_not_overlap_and_keep_start_clear(small_scenario: Scenario) -> None:
    site = build_site(small_scenario)
    c, r = site.rock_centres[:, :2], site.rock_radii
    assert len(site.rocks) == 20 + 2
    d = np.hypot(*(c[:, None, :] - c[None, :, :]).transpose(2, 0, 1))
    gap = d - r[:, None] - r[None, :]
    np.fill_diagonal(gap, np.inf)
    assert gap.min() >= small_scenario.site.rocks.clearance_m - 1e-9
    assert np.all(np.hypot(c[:, 0], c[:, 1]) >= small_scenario.site.rocks.keep_clear_m + r)


def test_some_rocks_lie_on_the_straight_line(small_scenario: Scenario) -> None:
    site = build_site(small_scenario)
    g = np.array(small_scenario.mission.target_m)
    u = g / np.linalg.norm(g)
    c = site.rock_centres[:, :2]
    off_line = np.abs(c[:, 0] * u[1] - c[:, 1] * u[0])
    assert np.sum(off_line < site.rock_radii) >= 2


def test_rocks_sit_on_the_terrain_by_raycasting(small_scenario: Scenario) -> None:
    """Rays straight down through each rock centre: the rock's top comes first, and the ground
    under it lies between the rock's top and bottom (seated: neither floating nor buried)."""
    import open3d as o3d

    site = build_site(small_scenario)
    scene = o3d.t.geometry.RaycastingScene()
    for mesh in (site.terrain, site.rock_mesh):
        scene.add_triangles(mesh.vertices.astype(np.float32), mesh.triangles.astype(np.uint32))
    c = site.rock_centres
    rays = np.zeros((len(c), 6), np.float32)
    rays[:, :2], rays[:, 2], rays[:, 5] = c[:, :2], 100.0, -1.0
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    z_first = 100.0 - hit["t_hit"].numpy()
    np.testing.assert_allclose(
        z_first, c[:, 2] + site.rock_radii, atol=0.02 * site.rock_radii.max()
    )
    ground = terrain_height(site.heightfield, c[:, 0], c[:, 1])
    assert np.all(ground < c[:, 2] + site.rock_radii) and np.all(ground > c[:, 2] - site.rock_radii)
    assert site.rock_mesh.labels.min() == 1 and set(site.rock_mesh.labels) == {
        r.id for r in site.rocks
    }


def test_height_query_matches_the_mesh_exactly() -> None:
    sc = Scenario.model_validate(
        {"site": {"extent_m": (0, 10, 0, 8), "resolution_m": 0.5, "roughness_m": 0.3}}
    )
    hf = make_heightfield(sc.site, np.random.default_rng(1))
    mesh = heightfield_mesh(hf)
    # any point inside a triangle: barycentric interpolation of its vertices
    rng = np.random.default_rng(2)
    tri = mesh.triangles[rng.integers(0, len(mesh.triangles), 200)]
    w = rng.dirichlet([1, 1, 1], 200)
    p = np.einsum("nk,nkd->nd", w, mesh.vertices[tri])
    np.testing.assert_allclose(terrain_height(hf, p[:, 0], p[:, 1]), p[:, 2], atol=1e-9)
    # normals are unit, upward, and perpendicular to their triangle's edges
    n = terrain_normal(hf, p[:, 0], p[:, 1])
    e = mesh.vertices[tri[:, 1]] - mesh.vertices[tri[:, 0]]
    np.testing.assert_allclose(np.einsum("nd,nd->n", n, e), 0.0, atol=1e-9)
    assert np.all(n[:, 2] > 0)


def test_height_kernel_gives_the_array_formula_bit_for_bit() -> None:
    """The compiled height query against the same triangle planes in numpy (the formula it
    replaced): same bits inside, clamped outside the extent, NaN for NaN, shapes kept."""
    sc = Scenario.model_validate(
        {"site": {"extent_m": (0, 10, 0, 8), "resolution_m": 0.5, "roughness_m": 0.3}}
    )
    hf = make_heightfield(sc.site, np.random.default_rng(2))
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-2.0, 12.0, 5000), rng.uniform(-2.0, 10.0, 5000)
    ny, nx = hf.heights.shape
    u = np.clip((x - hf.origin[0]) / hf.resolution, 0.0, nx - 1.0)
    v = np.clip((y - hf.origin[1]) / hf.resolution, 0.0, ny - 1.0)
    i = np.minimum(np.floor(u).astype(np.intp), nx - 2)
    j = np.minimum(np.floor(v).astype(np.intp), ny - 2)
    fx, fy, H = u - i, v - j, hf.heights
    h00, h10, h01, h11 = H[j, i], H[j, i + 1], H[j + 1, i], H[j + 1, i + 1]
    want = np.where(
        fx >= fy,
        h00 + fx * (h10 - h00) + fy * (h11 - h10),
        h00 + fx * (h11 - h01) + fy * (h01 - h00),
    )
    np.testing.assert_array_equal(terrain_height(hf, x, y).view(np.uint64), want.view(np.uint64))
    assert terrain_height(hf, 3.0, 4.0).shape == ()
    assert terrain_height(hf, x[:6].reshape(2, 3), 4.0).shape == (2, 3)
    assert np.isnan(terrain_height(hf, np.nan, 4.0))


@pytest.mark.parametrize("slope_deg", [0.0, 21.0, 26.0])
def test_uniform_slope(slope_deg: float) -> None:
    sc = Scenario.model_validate(
        {
            "site": {
                "extent_m": (0, 20, 0, 20),
                "roughness_m": 0.0,
                "slope_deg": slope_deg,
                "slope_azimuth_deg": 90.0,
                "rocks": {"count": 0, "on_path": 0},
            }
        }
    )
    hf = make_heightfield(sc.site, np.random.default_rng(0))
    n = terrain_normal(hf, [5.0], [5.0])[0]
    assert np.isclose(np.degrees(np.arccos(n[2])), slope_deg, atol=1e-9)
    assert n[1] <= 0  # rises towards +y, so the normal leans to -y


def test_golombek_rapp_known_values() -> None:
    # Golombek & Rapp (1997): q(k) = 1.79 + 0.152 / k; for k = 0.05, q = 4.83, so the
    # cumulative fractional area above D = 1 m is k exp(-q) = 0.05 * exp(-4.83) = 3.99e-4.
    k, q = 0.05, 1.79 + 0.152 / 0.05
    D = np.linspace(1.0, 60.0, 200001)
    area = np.trapezoid(golombek_rapp_density(D, k) * np.pi * D**2 / 4, D)
    assert np.isclose(area, k * np.exp(-q), rtol=1e-4)
    assert np.isclose(area, 3.99e-4, rtol=0.01)


def test_golombek_population_model() -> None:
    sc = Scenario.model_validate(
        {
            "site": {
                "extent_m": (0, 60, 0, 60),
                "rocks": {"model": "golombek", "abundance_k": 0.05, "on_path": 0},
            },
            "mission": {"target_m": (50, 50)},
        }
    )
    expect = golombek_rapp_count(sc.site.rocks, 60 * 60)
    site = build_site(sc)
    assert expect > 10 and 0.8 * expect <= len(site.rocks) <= expect
