"""Landmark extraction and the ideal sensor on exact scenes and small sites."""

from __future__ import annotations

import math

import numpy as np
import pytest
from roverslam.datasets.config import Lidar, Scenario
from roverslam.datasets.geometry import rpy_to_matrix, se3, se3_from_planar
from roverslam.datasets.records import Landmark, Mesh
from roverslam.perception.evaluation import observation_ids
from roverslam.perception.ground import ground_mask
from roverslam.perception.ideal import ideal_observations, visible_rocks
from roverslam.perception.landmarks import (
    ExtractParams,
    _fit,
    _one_ring,
    _size_of,
    behind_centroid,
    cluster_tops,
    clutter_floor,
    debias_centre,
    detect_rocks,
    extract_landmarks,
    extract_observations,
    fit_circle,
    fit_sphere,
    fit_sphere_centres,
    level_from_pose,
    scan_rings,
    size_posterior,
    truncated_exponential_scale,
)
from roverslam.perception.lidar import PRESETS
from roverslam.perception.renderer import LidarRenderer
from roverslam.perception.scene import LidarScene
from roverslam.sim.terrain import build_site, terrain_height

from tests.perception.conftest import plane_mesh, sphere_mesh

H_M = 1.8  # Rover.lidar_height_m
MODEL = PRESETS["paper"]
# the low-clutter tests on, as the registry's ``ours-rocks-low-clutter``
LOW_CLUTTER = ExtractParams(
    clutter_budget=1.0, low_clutter_covariance_scale=1.2, height_aware_depth=True
)


def _rock(k: int, x: float, y: float, r: float) -> tuple[Mesh, Landmark]:
    """A rock buried by a quarter of its diameter in the plane z = 0 (as build_site seats it)."""
    c = np.array([x, y, 0.5 * r])
    return sphere_mesh(c, r, k, subdivisions=3), Landmark(k, c, r)


def _render(meshes, seed: int = 0, pose=None):
    """The scan and (truth) its point labels."""
    scene = LidarScene([plane_mesh(0.0), *meshes])
    res = LidarRenderer(scene, MODEL).render_full(
        se3(t=[0, 0, H_M]) if pose is None else pose, rng=np.random.default_rng(seed), truth=False
    )
    return res.scan, res.labels


def _scan(meshes, seed: int = 0, pose=None):
    return _render(meshes, seed, pose)[0]


def test_a_single_sphere_on_a_plane_is_found_once_at_its_centre() -> None:
    mesh, rock = _rock(1, 8.0, 3.0, 0.5)
    scan, labels = _render([mesh])
    obs, supports = extract_observations(scan, MODEL)
    assert len(obs) == 1
    (z,) = obs
    assert observation_ids(supports, labels) == (1,)  # joined with the truth only here
    # the near-side centroid is ~R/2 short; the sphere fit removes that bias
    assert z.range == pytest.approx(math.hypot(8.0, 3.0), abs=0.05)
    assert z.bearing == pytest.approx(math.atan2(3.0, 8.0), abs=0.005)
    (det,) = detect_rocks(scan, MODEL)
    assert det.radius == pytest.approx(0.5, abs=0.05)


@pytest.mark.parametrize(("x_m", "r_m"), [(28.0, 0.2), (30.0, 0.25)])
def test_a_rock_of_few_returns_is_found_with_its_foot(x_m: float, r_m: float) -> None:
    # a small rock far out takes 5-9 returns, a few of them at its foot, lower above the
    # ground than the ground threshold: they join the rock's cluster (grow_height_m);
    # without them the cluster is smaller
    mesh, rock = _rock(1, x_m, 2.0, r_m)
    scan, labels = _render([mesh])
    assert 5 <= (labels == 1).sum() < 10
    (det,) = detect_rocks(scan, MODEL)
    assert np.hypot(*(det.centre[:2] - rock.centre[:2])) < 0.1  # [m]
    assert (labels[det.support] == 1).all()
    footless = ExtractParams(grow_height_m=np.inf)
    assert all(len(d.support) < len(det.support) for d in detect_rocks(scan, MODEL, footless))
    assert ground_mask(scan.points, ExtractParams().ground)[det.support].any()


def test_three_returns_on_two_rings_make_a_rock_one_ring_does_not() -> None:
    # a 0.5 m rock at 55 m leaves 3 returns above its foot over several rings: a multi-ring
    # cluster (min_points_rings); asking five returns of it (and of a tall one) drops it
    mesh, rock = _rock(1, 55.0, 2.0, 0.25)
    scan, labels = _render([mesh])
    (det,) = detect_rocks(scan, MODEL)
    assert len(det.support) < 5 and len(np.unique(scan.ring[det.support])) >= 2
    assert np.hypot(*(det.centre[:2] - rock.centre[:2])) < 0.2  # [m]
    assert detect_rocks(scan, MODEL, ExtractParams(min_points_rings=5, min_points_tall=5)) == []


def test_two_touching_rocks_are_two_clusters() -> None:
    (m1, r1), (m2, r2) = _rock(1, 9.0, 0.6, 0.6), _rock(2, 9.0, -0.6, 0.6)  # touch at y = 0
    scan, labels = _render([m1, m2])
    dets = detect_rocks(scan, MODEL)
    assert len(dets) == 2
    found = sorted(dets, key=lambda d: -d.centre[1])
    for d, truth in zip(found, (r1, r2), strict=True):
        assert np.hypot(*(d.centre[:2] - truth.centre[:2])) < 0.1
        assert len(d.support) == d.n_points and d.support.dtype == np.int64
        assert observation_ids([d.support], labels) == (truth.id,)
    assert not set(found[0].support) & set(found[1].support)


@pytest.mark.parametrize(
    "slope_deg, roughness_m, wavelength_m",
    [(15.0, 0.1, 40.0), (25.0, 0.1, 20.0), (0.0, 0.15, 40.0)],
)
def test_bare_slopes_and_rolling_terrain_give_no_landmark(
    slope_deg, roughness_m, wavelength_m
) -> None:
    sc = Scenario.model_validate(
        {
            "site": {
                "extent_m": (-60.0, 60.0, -60.0, 60.0),
                "slope_deg": slope_deg,
                "roughness_m": roughness_m,
                "roughness_wavelength_m": wavelength_m,
                "rocks": {"count": 0, "on_path": 0},
            },
            "seed": 4,
        }
    )
    site = build_site(sc)
    z = float(terrain_height(site.heightfield, 0.0, 0.0)) + H_M
    T = se3_from_planar(0.0, 0.0, 0.3, z)
    scan = LidarRenderer(LidarScene.from_site(site), MODEL).render(T, rng=np.random.default_rng(1))
    assert len(scan) > 20000
    assert extract_landmarks(scan, MODEL, T_level_lidar=level_from_pose(T)) == []
    # nor with the low-clutter tests: the terrain's own bumps set their floor
    assert extract_landmarks(scan, MODEL, LOW_CLUTTER, T_level_lidar=level_from_pose(T)) == []


@pytest.mark.parametrize(("x_m", "r_m"), [(50.0, 0.2), (60.0, 0.2), (70.0, 0.25)])
def test_the_low_clutter_tests_find_a_far_rock_of_two_to_four_returns(x_m, r_m) -> None:
    # two to four returns over one or two rings: fewer than the default tests ask for; on a
    # bare plane the scan's clutter floor lets the low-clutter tests take it
    mesh, rock = _rock(1, x_m, 2.0, r_m)
    scan, labels = _render([mesh])
    assert 2 <= (labels == 1).sum() <= 4
    assert detect_rocks(scan, MODEL) == []
    (det,) = detect_rocks(scan, MODEL, LOW_CLUTTER)
    assert (labels[det.support] == 1).all()
    e = det.centre[:2] - rock.centre[:2]
    assert np.hypot(*e) < 0.25  # [m]
    assert float(e @ np.linalg.solve(det.cov_xy, e)) < 13.8  # inside chi^2_2 0.999


def test_a_centre_behind_returns_above_it_sits_at_the_depth_their_height_leaves() -> None:
    # two returns on a sphere's near side 0.6 R above its centre, seen from the origin: their
    # horizontal distance to the centre's axis is sqrt(R^2 - lat^2 - dz^2), not sqrt(R^2 - lat^2)
    R, c = 0.3, np.array([40.0, 1.0, 0.15])
    u = c[:2] / np.hypot(*c[:2])
    v = np.array([-u[1], u[0]])
    dz = np.array([0.6 * R, 0.6 * R])
    lat = np.array([-0.05, 0.05])
    depth = np.sqrt(R**2 - lat**2 - dz**2)
    P = np.column_stack([c[:2] - depth[:, None] * u + lat[:, None] * v, c[2] + dz])
    got, *_ = behind_centroid(P, R, 0.05, 0.05, dz)
    assert np.hypot(*(got[:2] - c[:2])) < 1e-9
    flat, *_ = behind_centroid(P, R, 0.05, 0.05)  # without the heights: a radius behind
    along = float((flat[:2] - c[:2]) @ u)
    assert along == pytest.approx(float(np.mean(np.sqrt(R**2 - lat**2)) - depth.mean()))
    assert along > 0.05  # [m] too far along the ray


def test_a_rocks_cluster_top_is_its_highest_return_above_the_ground(tmp_path) -> None:
    # a 0.5 m rock buried by a quarter of its diameter stands 1.5 R = 0.375 m on the plane
    # z = 0; its cluster's top is its highest return's height above the local ground the
    # segmentation fits there, within a few centimetres of its height above the plane
    mesh, rock = _rock(1, 12.0, 1.0, 0.25)
    scan, labels = _render([mesh])
    tops = cluster_tops(scan, MODEL)
    highest = float(scan.points[labels == 1, 2].max()) + H_M  # the sensor at H_M, level
    assert highest <= 0.375 + 0.005
    assert highest - 0.05 < tops.max() <= highest + 0.01
    assert (tops < 0.2).sum() == len(tops) - 1  # the rest: ground noise at its foot
    from roverslam.perception.viz import plot_clutter_floor

    out = plot_clutter_floor({"one rock": tops}, {"one rock": 0.15}, {"one rock": (10.0, 0.03)},
                             (0.06, 0.16), tmp_path / "floor.png")  # fmt: skip
    assert out.stat().st_size > 1000


def test_the_truncated_exponential_scale_is_its_maximum_likelihood() -> None:
    # Deemer & Votaw (1955): the MLE solves lam - W / (exp(W / lam) - 1) = mean(x); draws of
    # an exponential of scale 0.03 m truncated to [0, 0.1) m give back the scale
    rng = np.random.default_rng(0)
    x = rng.exponential(0.03, 200_000)
    x = x[x < 0.1]
    lam = truncated_exponential_scale(x, 0.1)
    assert lam == pytest.approx(0.03, rel=0.02)
    m = float(np.mean(x))
    assert lam - 0.1 / math.expm1(0.1 / lam) == pytest.approx(m, rel=1e-9)
    assert truncated_exponential_scale(rng.uniform(0.0, 0.1, 1000), 0.1) == math.inf
    assert truncated_exponential_scale(np.zeros(5), 0.1) == pytest.approx(1e-7)


def test_the_clutter_floor_holds_the_budget_above_it() -> None:
    # N tops of an exponential tail from lo: above lo + lam ln(N / B), B of them are expected
    rng = np.random.default_rng(1)
    lo, lam, n = 0.06, 0.03, 40_000
    tops = lo + rng.exponential(lam, n)
    floor = clutter_floor(tops, 4.0, (lo, 0.16))
    assert floor == pytest.approx(lo + lam * math.log(n / 4.0), abs=0.005)
    # over many scans the tops above the floor average the budget
    above = [
        int((t > clutter_floor(t, 4.0, (lo, 0.16))).sum())
        for t in (lo + rng.exponential(lam, 2_000) for _ in range(400))
    ]
    assert np.mean(above) == pytest.approx(4.0, abs=0.5)
    # a heavier tail (rough terrain) raises the floor; tops that do not decay leave no floor
    rough = lo + rng.exponential(2 * lam, n)
    assert clutter_floor(rough, 4.0, (lo, 0.16)) > floor + 0.1
    assert clutter_floor(rng.uniform(lo, 0.16, 100), 1.0, (lo, 0.16)) == math.inf
    # too few tops to fit: the window's foot; a tail within the budget: the same
    assert clutter_floor(np.array([0.07, 0.5]), 1.0, (lo, 0.16)) == lo
    assert clutter_floor(lo + rng.exponential(lam, 3), 10.0, (lo, 0.16)) == lo


def test_covariances_are_symmetric_positive_definite_and_seeded(small_scenario) -> None:
    site = build_site(small_scenario)
    z = float(terrain_height(site.heightfield, 10.0, 10.0)) + H_M
    T = se3_from_planar(10.0, 10.0, 0.7, z)
    renderer = LidarRenderer(LidarScene.from_site(site), MODEL)
    renders = [renderer.render_full(T, 5.0, np.random.default_rng(3)) for _ in range(2)]
    runs = [extract_observations(r.scan, MODEL) for r in renders]
    ids = [observation_ids(sup, r.labels) for (_, sup), r in zip(runs, renders, strict=True)]
    assert len(runs[0][0]) >= 3
    assert ids[0] == ids[1]
    assert [(z.range, z.bearing) for z in extract_landmarks(renders[0].scan, MODEL)] == [
        (z.range, z.bearing) for z in runs[0][0]
    ]
    for a, b in zip(runs[0][0], runs[1][0], strict=True):
        assert (a.range, a.bearing, a.t) == (b.range, b.bearing, 5.0)
        np.testing.assert_array_equal(a.covariance, b.covariance)
        np.testing.assert_array_equal(a.covariance, a.covariance.T)
        assert np.all(np.linalg.eigvalsh(a.covariance) > 0)


def test_the_ideal_sensor_never_reports_an_occluded_rock() -> None:
    big, big_r = _rock(1, 10.0, 0.0, 1.0)
    hidden, hidden_r = _rock(2, 16.0, 0.0, 0.3)  # straight behind the big one
    open_, open_r = _rock(3, 16.0, 6.0, 0.3)  # in the open
    # a terrain ridge (label 0): a vertical wall 2.5 m high across the line of sight to rock 4
    ridge_v = np.array([[-7.0, -3.0, 0.0], [-3.0, -7.0, 0.0], [-3.0, -7.0, 2.5], [-7.0, -3.0, 2.5]])
    ridge = Mesh(ridge_v, np.array([[0, 1, 2], [0, 2, 3]], np.int32), np.zeros(2, np.int32))
    behind_ridge, ridge_r = _rock(4, -10.0, -10.0, 0.3)
    far, far_r = _rock(5, 85.0, 0.0, 0.5)  # beyond 80 m
    scene = LidarScene([plane_mesh(0.0), big, hidden, open_, ridge, behind_ridge, far])
    rocks = (big_r, hidden_r, open_r, ridge_r, far_r)
    T = se3(t=[0.0, 0.0, H_M])
    np.testing.assert_array_equal(
        visible_rocks(scene, T, rocks, Lidar()), [True, False, True, False, False]
    )
    obs, ids = ideal_observations(scene, T, rocks, Lidar(), 60.0, np.random.default_rng(0))
    assert ids == [1, 3] and len(obs) == 2
    assert obs[1].range == pytest.approx(math.hypot(16.0, 6.0), abs=0.1)
    np.testing.assert_allclose(obs[0].covariance, np.diag([0.02**2, math.radians(0.3) ** 2]))


def test_ideal_observations_same_seed_same_bits_and_noise_level() -> None:
    meshes, rocks = zip(
        *(
            _rock(k + 1, 20.0 * math.cos(a), 20.0 * math.sin(a), 0.4)
            for k, a in enumerate(np.linspace(0, 2 * np.pi, 12, endpoint=False))
        ),
        strict=True,
    )
    scene = LidarScene([plane_mesh(0.0), *meshes])
    yaw = 0.4
    T = se3_from_planar(0.0, 0.0, yaw, H_M)
    (a, ids_a), (b, ids_b) = (
        ideal_observations(scene, T, rocks, Lidar(), 0.0, np.random.default_rng(9))
        for _ in range(2)
    )
    assert len(a) == 12 and ids_a == ids_b == [r.id for r in rocks]
    assert [(o.range, o.bearing) for o in a] == [(o.range, o.bearing) for o in b]
    # bearings relative to the heading, counter-clockwise
    for o, rock in zip(a, rocks, strict=True):
        true_b = math.atan2(rock.centre[1], rock.centre[0]) - yaw
        assert math.remainder(o.bearing - true_b, 2 * math.pi) == pytest.approx(0.0, abs=0.03)


def test_scans_without_rings_are_clustered_from_their_elevations() -> None:
    from dataclasses import replace

    mesh, rock = _rock(1, 8.0, 3.0, 0.5)
    scan = _scan([mesh])
    bare = replace(scan, ring=np.zeros_like(scan.ring))  # e.g. a KITTI .bin without rings
    a, b = extract_landmarks(scan, MODEL), extract_landmarks(bare, MODEL)
    assert len(a) == len(b) == 1
    assert a[0].range == pytest.approx(b[0].range, abs=1e-9)


def test_a_tilted_rover_observes_from_its_base_not_its_leaning_mast() -> None:
    """Rolled by 5 deg, the 1.8 m mast leans the LIDAR 0.16 m sideways; the paper's Eq. (8)
    observes from the base, so both sensors must report the base-to-rock range and bearing."""
    from roverslam.perception.landmarks import lidar_offset_xy

    mesh, rock = _rock(1, 8.0, 3.0, 0.5)
    T_wb = se3(rpy_to_matrix(math.radians(5.0), 0.0, 0.0), [0.0, 0.0, 0.0])
    T_wl = T_wb @ se3(t=[0, 0, H_M])
    offset = lidar_offset_xy(T_wl, T_wb)
    assert offset[1] == pytest.approx(-H_M * math.sin(math.radians(5.0)), abs=1e-12)
    scan = _scan([mesh], pose=T_wl)
    (z,) = extract_landmarks(
        scan, MODEL, T_level_lidar=level_from_pose(T_wl, T_wb), offset_xy=offset
    )
    true_range_m, true_bearing = math.hypot(8.0, 3.0), math.atan2(3.0, 8.0)
    assert z.range == pytest.approx(true_range_m, abs=0.05)
    assert z.bearing == pytest.approx(true_bearing, abs=0.005)
    scene = LidarScene([plane_mesh(0.0), mesh])
    quiet = Lidar(sigma_r_m=0.0, sigma_beta_deg=0.0)
    (zi,), ids = ideal_observations(
        scene, T_wl, (rock,), quiet, 0.0, np.random.default_rng(0), T_world_base=T_wb
    )
    assert ids == [1]
    assert zi.range == pytest.approx(true_range_m, abs=1e-9)
    assert zi.bearing == pytest.approx(true_bearing, abs=1e-12)


def _ring_scene(n: int = 12, radius_m: float = 20.0):
    meshes, rocks = zip(
        *(
            _rock(k + 1, radius_m * math.cos(a), radius_m * math.sin(a), 0.4)
            for k, a in enumerate(np.linspace(0, 2 * np.pi, n, endpoint=False))
        ),
        strict=True,
    )
    return LidarScene([plane_mesh(0.0), *meshes]), rocks


def test_the_ideal_sensor_takes_sigma_beta_from_the_scenario() -> None:
    scene, rocks = _ring_scene()
    T = se3_from_planar(0.0, 0.0, 0.0, H_M)
    true_b = np.array([math.atan2(r.centre[1], r.centre[0]) for r in rocks])
    spread = {}
    for sigma_deg in (0.3, 2.0):
        cfg = Lidar(sigma_beta_deg=sigma_deg, sigma_r_m=0.05)
        err = []
        for seed in range(25):
            obs, ids = ideal_observations(scene, T, rocks, cfg, 0.0, np.random.default_rng(seed))
            assert ids == [r.id for r in rocks]
            for z in obs:
                np.testing.assert_allclose(
                    z.covariance, np.diag([0.05**2, math.radians(sigma_deg) ** 2]), rtol=1e-12
                )
            err += [
                math.remainder(z.bearing - b, 2 * math.pi) for z, b in zip(obs, true_b, strict=True)
            ]
        # 300 draws: the sample std has a relative standard error 1/sqrt(600) ~ 4 %, so 20 % is 5
        spread[sigma_deg] = float(np.std(err))
        assert spread[sigma_deg] == pytest.approx(math.radians(sigma_deg), rel=0.20)
    assert spread[2.0] > 4.0 * spread[0.3]


def test_the_ideal_sensor_refuses_a_lidar_model() -> None:
    # sigma_beta is a scenario figure; a beam table has none to give
    scene, rocks = _ring_scene(4)
    with pytest.raises(TypeError, match="sensors.lidar"):
        ideal_observations(scene, np.eye(4), rocks, MODEL, 0.0, np.random.default_rng(0))


MOUNTS = {
    "mast": se3(t=[0.0, 0.0, H_M]),
    "tilted": se3(rpy_to_matrix(0.03, -0.2, 0.4), [0.3, -0.1, 1.6]),
}


@pytest.mark.parametrize("mount", sorted(MOUNTS))
@pytest.mark.parametrize(
    ("yaw", "pitch", "roll"),
    [(0.0, 0.0, 0.0), (0.7, 0.1, -0.05), (-2.9, -0.25, 0.3), (3.1, 0.4, 0.0), (1.2, 0.0, -0.4)],
)
def test_the_imus_attitude_levels_as_the_true_pose_does(mount, yaw, pitch, roll) -> None:
    from roverslam.perception.landmarks import (
        level_from_attitude,
        lidar_offset_xy,
        offset_from_attitude,
    )

    T_bl = MOUNTS[mount]
    T_wb = se3(rpy_to_matrix(roll, pitch, yaw), [12.0, -3.0, 4.0])  # R = Rz Ry Rx (ZYX)
    T_wl = T_wb @ T_bl
    np.testing.assert_allclose(
        level_from_attitude(roll, pitch, T_bl), level_from_pose(T_wl, T_wb), atol=1e-12
    )
    np.testing.assert_allclose(
        offset_from_attitude(roll, pitch, T_bl), lidar_offset_xy(T_wl, T_wb), atol=1e-12
    )


def test_no_attitude_measured_means_level() -> None:
    from roverslam.perception.landmarks import level_from_attitude, offset_from_attitude

    T_bl = MOUNTS["tilted"]
    nan = float("nan")
    for roll, pitch in ((nan, nan), (nan, 0.0), (0.0, nan)):
        L = level_from_attitude(roll, pitch, T_bl)
        assert np.all(np.isfinite(L))
        np.testing.assert_allclose(L[:3, :3], T_bl[:3, :3], atol=1e-15)
        np.testing.assert_allclose(L[:3, 3], 0.0)
        np.testing.assert_allclose(offset_from_attitude(roll, pitch, T_bl), T_bl[:2, 3], atol=1e-15)
    # one angle missing: the other still applies
    np.testing.assert_allclose(
        level_from_attitude(nan, 0.2, T_bl), level_from_attitude(0.0, 0.2, T_bl), atol=1e-15
    )
    assert not np.allclose(level_from_attitude(0.0, 0.2, T_bl), level_from_attitude(0, 0, T_bl))


def _cap_returns(R: float, dist: float, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Returns of a ray grid on the near side of a perfect sphere at (dist, 0, 0), range noise
    ``sigma`` [m] along each ray (the renderer's noise model), sensor at the origin."""
    ang = np.linspace(-R / dist, R / dist, 30) + rng.uniform(-0.5, 0.5) * 2 * R / dist / 30
    el = np.linspace(-R / dist, R / dist, 10) + rng.uniform(-0.5, 0.5) * 2 * R / dist / 10
    A, E = np.meshgrid(ang, el)
    u = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
    b = u[:, 0] * dist
    disc = b**2 - (dist**2 - R**2)
    u, b, disc = u[disc > 0], b[disc > 0], disc[disc > 0]
    return u * (b - np.sqrt(disc) + rng.normal(0.0, sigma, len(b)))[:, None]


def test_the_bootstrap_removes_the_sphere_fits_range_bias() -> None:
    """A geometric sphere fit to one side of a sphere, with range noise along the rays, puts
    the centre a few mm short however many returns it has; ``debias_centre`` removes that."""
    R, dist, sigma = 0.3, 10.0, 0.02
    rng = np.random.default_rng(7)

    def fit(P):
        return fit_sphere_centres(P, R, 0.3 * R + 0.02, sigma, 8)

    plain, debiased = [], []
    for _ in range(60):
        P = _cap_returns(R, dist, sigma, rng)
        c = fit_sphere(P, R, 0.3 * R + 0.02, sigma, 8)[0]
        plain.append(math.hypot(c[0], c[1]) - dist)
        d = debias_centre(P, c, R, sigma, fit, 16, np.random.default_rng(0))
        debiased.append(math.hypot(d[0], d[1]) - dist)
    se = np.std(plain) / math.sqrt(len(plain))
    assert np.mean(plain) < -5.0 * se  # the bias the fit has (about -6 mm here)
    assert abs(np.mean(debiased)) < 0.3 * abs(np.mean(plain))
    assert np.std(debiased) < 1.5 * np.std(plain)  # no noise bought for it


def test_the_sphere_fits_scale_calibrates_the_returns_share_alone() -> None:
    """``fit_sphere``'s ``data_scale`` scales the returns' information and keeps the radius
    prior's: its covariance is inv(J^T J / s + the prior's information), never below s times
    the unscaled covariance, and above it along the ray where a few far returns leave the
    centre's depth to the prior (scaling the whole covariance made those fits overconfident)."""
    rng = np.random.default_rng(2)
    P = _cap_returns(0.3, 45.0, 0.0, rng)  # no noise: rms ~ 0
    P = P[(np.abs(P[:, 1]) < 0.08) & (np.abs(P[:, 2]) < 0.08)]  # a small patch: depth ~ the prior's
    P = P[:: max(1, len(P) // 8)]
    assert 3 <= len(P) <= 16
    s, sigma_pr, sigma_pt = 0.35, 0.06, 0.02
    c, R, rms, cov = fit_sphere(P, 0.3, sigma_pr, sigma_pt, 8, s)
    assert rms < sigma_pt  # the residual does not widen it
    d = P - c
    J = np.column_stack([-d / np.linalg.norm(d, axis=1)[:, None], -np.ones(len(P))]) / sigma_pt
    info = J.T @ J / s
    info[3, 3] += sigma_pr**-2
    assert np.allclose(cov, np.linalg.inv(info), rtol=1e-6, atol=1e-12)
    cov1 = fit_sphere(P, 0.3, sigma_pr, sigma_pt, 8, 1.0)[3]
    assert np.linalg.eigvalsh(cov - s * cov1).min() > -1e-12  # cov >= s cov1
    u = c[:2] / np.linalg.norm(c[:2])  # along the ray: the depth, the prior's
    assert u @ cov[:2, :2] @ u > 2.0 * s * (u @ cov1[:2, :2] @ u)


def test_the_batched_fit_is_the_single_fits_centre() -> None:
    rng = np.random.default_rng(5)
    sets = np.stack([_cap_returns(0.3, 9.0, 0.02, rng)[:60] for _ in range(4)])
    got = fit_sphere_centres(sets, 0.3, 0.11, 0.02, 8)
    for P, c in zip(sets, got, strict=True):
        assert np.allclose(c, fit_sphere(P, 0.3, 0.11, 0.02, 8)[0], atol=1e-6)


def test_debias_leaves_a_centre_without_enough_hits_and_is_seeded() -> None:
    P = np.array([[10.0, 0.0, 0.0], [10.0, 0.1, 0.0]])
    c = np.array([10.3, 0.05, 0.0])
    assert debias_centre(P, c, 0.3, 0.02, lambda Q: Q.mean(1), 8, np.random.default_rng(0)) is c
    Q = _cap_returns(0.4, 12.0, 0.02, np.random.default_rng(1))

    def fit(X):
        return fit_sphere_centres(X, 0.4, 0.14, 0.02, 8)

    c = fit_sphere(Q, 0.4, 0.14, 0.02, 8)[0]
    a = debias_centre(Q, c, 0.4, 0.02, fit, 4, np.random.default_rng(3))
    b = debias_centre(Q, c, 0.4, 0.02, fit, 4, np.random.default_rng(3))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert debias_centre(Q, c, 0.4, 0.02, fit, 0, np.random.default_rng(3)) is c


def test_the_debiased_extractor_finds_the_same_rock_and_the_same_bits_twice() -> None:
    mesh, rock = _rock(1, 12.0, -4.0, 0.4)
    scan = _scan([mesh], seed=3)
    p = ExtractParams(debias_draws=8)
    (plain,) = detect_rocks(scan, MODEL, ExtractParams(debias_draws=0))
    (a,) = detect_rocks(scan, MODEL, p)
    (b,) = detect_rocks(scan, MODEL, p)
    assert np.array_equal(a.centre, b.centre)
    assert not np.array_equal(a.centre, plain.centre)
    assert np.hypot(*(a.centre[:2] - rock.centre[:2])) < 0.05
    assert a.radius == plain.radius and np.array_equal(a.cov_xy, plain.cov_xy)


def test_the_size_posterior_follows_the_columns_near_and_the_site_far() -> None:
    """Many columns: the silhouette's width (n spacing / 2), the site's law aside; two columns
    a wide spacing apart: shrunk toward the law's common small rocks; a silhouette outside the
    law's diameters: the returns' extent alone."""
    near = size_posterior(20, 0.05, 0.05, (0.4, 2.0))
    assert near.chord_m == pytest.approx(0.5, abs=0.02)  # 20 columns of 5 cm
    assert near.radius_m >= near.chord_m  # a ring's chord is no wider than the rock
    far = size_posterior(2, 0.35, 0.05, (0.4, 2.0))
    assert 0.2 <= far.radius_m < 0.35  # the extent would say 0.35 m
    assert far.radius_sigma_m > near.radius_sigma_m
    rich = size_posterior(2, 0.35, 0.3, (0.4, 2.0))  # a site of more large rocks
    assert rich.radius_m > far.radius_m
    out = size_posterior(3, 2.0, 0.05, (0.4, 2.0))  # 6 m wide: no rock of the law
    assert out.radius_m == pytest.approx(3.0) and out.chord_m == pytest.approx(3.0)


def test_a_rock_reaches_its_highest_return() -> None:
    """One column 0.35 m wide hits a rock whose top return stands 0.5 m above the ground: of
    the law's rocks (buried a quarter of their diameter) only those of D >= 0.5 / 0.75 m stand
    that high, where without the height the posterior is the site's typical small rock."""
    free = size_posterior(1, 0.35, 0.05, (0.4, 2.0))
    tall = size_posterior(1, 0.35, 0.05, (0.4, 2.0), top_m=0.5)
    assert free.radius_m < 0.3
    assert tall.radius_m >= 0.5 / 0.75 / 2.0
    assert size_posterior(1, 0.35, 0.05, (0.4, 2.0), top_m=0.1) == free  # every rock is taller


def test_a_circle_fit_finds_an_arcs_centre() -> None:
    rng = np.random.default_rng(2)
    ang = np.linspace(np.pi - 0.9, np.pi + 0.9, 12)  # the side facing the origin
    c = np.array([12.0, 3.0])
    xy = c + 0.4 * np.column_stack([np.cos(ang), np.sin(ang)]) + rng.normal(0, 0.002, (12, 2))
    P = np.column_stack([xy, np.full(12, -1.5)])
    got, w, rms, cov = fit_circle(P, 0.35, 0.1, 0.01)
    assert got[:2] == pytest.approx(c, abs=0.01) and w == pytest.approx(0.4, abs=0.01)
    assert got[2] == pytest.approx(-1.5) and cov[2, 2] == 1e6 and rms < 0.005


def test_one_rings_rock_is_centred_off_the_beams_plane() -> None:
    """A VLP-16-like ring looking down at a rock above its centre: the chord's circle lies
    beyond the rock's axis; the step off the plane brings the centre back onto it."""
    mesh, rock = _rock(1, 9.0, 0.0, 0.45)
    scan, labels = _render([mesh], pose=se3(t=[0, 0, H_M]))
    ring = scan_rings(scan, MODEL)
    k = labels > 0
    rings, counts = np.unique(ring[k], return_counts=True)
    P = scan.points[k & (ring == rings[np.argmax(counts)])].astype(np.float64)
    above = P[:, 2] + H_M  # the plane z = 0 is the ground
    p = ExtractParams()
    size = size_posterior(len(P), 9.0 * 2 * np.pi / MODEL.columns, 0.05, (0.4, 2.0))
    c, rms, cov = _one_ring(P, above, size, 2 * np.pi / MODEL.columns, MODEL.sigma_r_m, p)
    assert np.hypot(*(c[:2] - rock.centre[:2])) < 0.03
    assert np.all(np.linalg.eigvalsh(cov[:2, :2]) > 0)


def _one_column_returns(rng: np.random.Generator, dist: float, R: float):
    """Returns of one column of the paper preset's rings on a rock ``dist`` [m] ahead (buried a
    quarter of its diameter in the plane 1.8 m below the sensor), its centre anywhere across
    the column, the column's plane tilted by a roll of up to 3.4 deg (a levelled scan of a
    leaning rover), range noise along the rays: (returns, their rings, true centre) or None
    when fewer than three rays hit."""
    el = np.sort(np.asarray(MODEL.elevation_rad))
    d_az = 2 * np.pi / MODEL.columns
    c = np.array([dist, rng.uniform(-0.3, 0.3) * dist * d_az, -H_M + 0.5 * R])
    a = rng.uniform(-0.06, 0.06)
    u = np.stack([np.cos(el), -np.sin(el) * math.sin(a), np.sin(el) * math.cos(a)], 1)
    b = u @ c
    disc = b * b - (c @ c - R * R)
    hit = disc > 0
    if hit.sum() < 3:
        return None
    t = b[hit] - np.sqrt(disc[hit]) + rng.normal(0.0, MODEL.sigma_r_m, int(hit.sum()))
    return u[hit] * t[:, None], np.flatnonzero(hit), c


def test_a_rock_one_column_hits_stays_on_the_columns_plane() -> None:
    """Far out one column hits a small rock on a few rings. A sphere fit there puts the centre
    to one side of the column's plane or the other, by as much as the rock's radius, with a
    covariance that does not see it (NIS well above chi^2(2)'s mean of 2, many times the
    share beyond its 0.99 point that a Gaussian leaves there); the column's branch
    of ``_fit`` keeps the centre on the plane, with the column's spread across it."""
    rng = np.random.default_rng(3)
    p, d_az, sigma = ExtractParams(), 2 * np.pi / MODEL.columns, MODEL.sigma_r_m
    ours, sphere = [], []
    while len(ours) < 200:
        got = _one_column_returns(rng, 50.0, 0.22)
        if got is None:
            continue
        P, rings, c = got
        centre, _, _, cov = _fit(P, d_az, sigma, p, rings, P[:, 2] + H_M)
        e = centre[:2] - c[:2]
        ours.append(e @ np.linalg.solve(cov[:2, :2], e))
        size = _size_of(P, d_az, p, rings)
        c2, _, _, cov2 = fit_sphere(
            P, size.radius_m, math.hypot(size.radius_sigma_m, 0.02), sigma, 8, p.covariance_scale
        )
        e2 = c2[:2] - c[:2]
        sphere.append(e2 @ np.linalg.solve(cov2[:2, :2], e2))
    beyond = 9.21  # chi^2(2) 0.99
    assert np.mean(sphere) > 3.0  # what the column's branch replaces
    assert np.mean(np.array(sphere) > beyond) > 0.05
    assert np.mean(ours) < 2.6
    assert np.mean(np.array(ours) > beyond) < 0.03
