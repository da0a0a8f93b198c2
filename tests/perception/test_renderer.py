"""The renderer on exact geometry: a plane at known height, a sphere at known range."""

from __future__ import annotations

import numpy as np
import pytest
from roverslam.datasets.geometry import se3
from roverslam.datasets.records import Trajectory
from roverslam.perception.lidar import PRESETS
from roverslam.perception.renderer import LidarRenderer, interpolate_poses
from roverslam.perception.scene import LidarScene

from tests.perception.conftest import fan_model, plane_mesh, sphere_mesh, wall_mesh

H_M = 1.8  # sensor above the plane


def _plane_scene(*extra) -> LidarScene:
    return LidarScene([plane_mesh(0.0), *extra])


def test_flat_plane_returns_minus_h_and_upward_rays_return_nothing() -> None:
    model = fan_model(np.linspace(-30, 30, 21), max_range_m=200.0)
    res = LidarRenderer(_plane_scene(), model).render_full(se3(t=[3.0, -2.0, H_M]))
    scan = res.scan
    np.testing.assert_allclose(scan.points[:, 2], -H_M, atol=1e-4)
    el = model.elevation_rad[scan.ring]
    assert np.all(el < 0)
    # every downward ray hits: 10 downward beams x 360 columns (the lowest reach is 103 m)
    assert len(scan) == 10 * 360
    assert res.labels.shape == (len(scan),)
    np.testing.assert_array_equal(res.labels, 0)


def test_max_range_is_enforced() -> None:
    model = fan_model([-1.0, -3.0, -5.0, -10.0], max_range_m=30.0)
    scan = LidarRenderer(_plane_scene(), model).render(se3(t=[0, 0, H_M]))
    r = np.linalg.norm(scan.points, axis=1)
    assert r.max() <= 30.0
    # plane intercepts: 103 m, 34.4 m, 20.7 m, 10.4 m -> only the two steep beams return
    assert set(np.degrees(model.elevation_rad[np.unique(scan.ring)]).round(3)) == {-5.0, -10.0}


def test_sphere_at_known_range_and_labels_equal_the_rock_hit() -> None:
    scene = _plane_scene(
        sphere_mesh([10.0, 0.0, H_M], 1.0, label=3), sphere_mesh([0.0, -6.0, H_M], 0.5, label=5)
    )
    model = fan_model([0.0, -20.0], columns=720)
    res = LidarRenderer(scene, model).render_full(se3(t=[0.0, 0.0, H_M]))
    scan, label = res.scan, res.labels
    # the horizontal ray at azimuth 0 hits the sphere's near pole at 9 m (icosphere: -2 mm)
    az = np.arctan2(scan.points[:, 1], scan.points[:, 0])
    front = (np.abs(az) < 1e-6) & (model.elevation_rad[scan.ring] == 0.0)
    assert front.sum() == 1
    assert np.linalg.norm(scan.points[front]) == pytest.approx(9.0, abs=2e-3)
    d3 = np.linalg.norm(scan.points - [10.0, 0.0, 0.0], axis=1)
    d5 = np.linalg.norm(scan.points - [0.0, -6.0, 0.0], axis=1)
    np.testing.assert_array_equal(label == 3, d3 < 1.01)
    np.testing.assert_array_equal(label == 5, d5 < 0.51)
    assert np.all(np.abs(scan.points[label == 0, 2] + H_M) < 1e-4)
    assert (label == 3).sum() > 10 and (label == 5).sum() > 10
    # render() is the same scan without the truth
    plain = LidarRenderer(scene, model).render(se3(t=[0.0, 0.0, H_M]))
    np.testing.assert_array_equal(plain.points, scan.points)


def test_range_noise_std_is_sigma_r() -> None:
    sigma_r = 0.02
    model = fan_model(np.linspace(-40, -5, 30), range_noise=True).with_(sigma_r_m=sigma_r)
    res = LidarRenderer(_plane_scene(), model).render_full(
        se3(t=[0, 0, H_M]), rng=np.random.default_rng(1)
    )
    err = np.linalg.norm(res.scan.points.astype(np.float64), axis=1) - res.range_true_m
    assert len(err) == 30 * 360
    assert abs(err.mean()) < 3 * sigma_r / np.sqrt(len(err))
    assert err.std() == pytest.approx(sigma_r, rel=0.10)


def test_same_seed_same_scan_and_another_seed_differs() -> None:
    renderer = LidarRenderer(_plane_scene(sphere_mesh([6, 2, 1], 1.0, 1)), PRESETS["VLP-16"])
    T = se3(t=[0, 0, H_M])
    ra, rb = (renderer.render_full(T, rng=np.random.default_rng(7)) for _ in range(2))
    a, b = ra.scan, rb.scan
    c = renderer.render(T, rng=np.random.default_rng(8))
    for f in ("points", "intensity", "ring", "time_offset"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    np.testing.assert_array_equal(ra.labels, rb.labels)
    assert len(a) != len(c) or not np.array_equal(a.points, c.points)


def test_random_dropout_rate_and_grazing_dropout() -> None:
    model = fan_model(np.linspace(-40, -5, 30), dropout=True, dropout_prob=0.3)
    scan = LidarRenderer(_plane_scene(), model).render(
        se3(t=[0, 0, H_M]), rng=np.random.default_rng(2)
    )
    assert len(scan) / (30 * 360) == pytest.approx(0.7, abs=0.02)
    # grazing: incidence above 80 deg (elevations shallower than -10 deg) is lost
    model = fan_model([-5.0, -8.0, -20.0], grazing_dropout=True, grazing_max_incidence_deg=80.0)
    scan = LidarRenderer(_plane_scene(), model).render(se3(t=[0, 0, H_M]))
    assert set(np.unique(scan.ring)) == {0}  # ring 0 = -20 deg


def test_intensity_falls_with_range_and_is_normalised() -> None:
    model = fan_model([-40.0, -10.0])
    scan = LidarRenderer(_plane_scene(), model).render(se3(t=[0, 0, H_M]))
    near, far = scan.intensity[scan.ring == 0], scan.intensity[scan.ring == 1]
    assert np.all((scan.intensity >= 0) & (scan.intensity <= 1))
    assert near.min() > far.max()


def test_zero_speed_trajectory_gives_the_static_scan() -> None:
    scene = _plane_scene(sphere_mesh([5.0, 1.0, 1.0], 1.0, 2))
    model = PRESETS["OS1-64"].ideal()
    T = se3(t=[0.0, 0.0, H_M])
    traj = Trajectory(np.array([0.0, 1.0]), np.stack([T, T]))
    renderer = LidarRenderer(scene, model)
    ra, rb = renderer.render_full(T, 0.2), renderer.render_full(traj, 0.2)
    a, b = ra.scan, rb.scan
    for f in ("points", "intensity", "ring", "time_offset"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    np.testing.assert_array_equal(ra.labels, rb.labels)


def test_known_speed_gives_the_known_shear() -> None:
    wall_x_m, v = 20.0, 10.0  # sensor drives at 10 m/s towards a wall 20 m ahead
    model = PRESETS["OS1-64"].ideal()  # all beams of a column fire together
    times = np.array([0.0, 1.0])
    poses = np.stack([se3(t=[0.0, 0.0, 0.0]), se3(t=[v, 0.0, 0.0])])
    res = LidarRenderer(LidarScene([wall_mesh(wall_x_m)]), model).render_full(
        Trajectory(times, poses), t=0.0
    )
    scan = res.scan
    assert len(scan) > 1000
    # each return is measured from where the sensor was at its firing time
    np.testing.assert_allclose(scan.points[:, 0] + v * scan.time_offset, wall_x_m, atol=2e-4)
    np.testing.assert_allclose(res.undistorted[:, 0], wall_x_m, atol=2e-4)
    assert np.ptp(scan.time_offset) > 0.05  # the sweep spans the forward half-revolution


def test_interpolate_poses_is_linear_and_holds_outside() -> None:
    poses = np.stack([se3(t=[0, 0, 0]), se3(t=[2.0, 4.0, 0])])
    out = interpolate_poses(Trajectory(np.array([1.0, 3.0]), poses), np.array([0.0, 2.0, 5.0]))
    np.testing.assert_allclose(out[:, :3, 3], [[0, 0, 0], [1, 2, 0], [2, 4, 0]])


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_sees_a_plane_at_minus_h(name: str) -> None:
    model = PRESETS[name].ideal()
    res = LidarRenderer(_plane_scene(), model).render_full(se3(t=[0, 0, H_M]))
    scan = res.scan
    assert len(scan) > 0
    np.testing.assert_allclose(scan.points[:, 2], -H_M, atol=2e-4)
    assert np.linalg.norm(scan.points, axis=1).max() <= model.max_range_m
    assert scan.points.dtype == np.float32 and res.labels.dtype == np.uint32


def test_interpolated_rotations_are_scipy_slerp() -> None:
    from scipy.spatial.transform import Rotation, Slerp

    R = Rotation.from_rotvec([[0.0, 0.0, 0.1], [0.2, 0.1, 0.4], [0.0, -0.3, -0.3]])
    poses = np.stack([se3(r) for r in R.as_matrix()])
    times, q = np.array([0.0, 1.0, 3.0]), np.linspace(0.0, 3.0, 31)
    out = interpolate_poses(Trajectory(times, poses), q)
    np.testing.assert_allclose(out[:, :3, :3], Slerp(times, R)(q).as_matrix(), atol=1e-12)


def test_a_tile_scene_renders_what_the_whole_site_renders(small_scenario) -> None:
    from roverslam.perception.scene import SceneTiles
    from roverslam.sim.terrain import build_site, terrain_height

    site = build_site(small_scenario)
    tiles = SceneTiles(site, tile_m=20.0, margin_m=10.0)
    x, y = 15.0, 12.0
    tile = tiles.scene_at(x, y)
    full = LidarScene.from_site(site)
    assert tile.n_triangles < full.n_triangles / 2
    assert tiles.scene_at(x + 1.0, y) is tile  # same tile, cached
    model = PRESETS["VLP-16"].ideal().with_(max_range_m=10.0)  # stays inside the tile
    T = se3(t=[x, y, float(terrain_height(site.heightfield, x, y)) + H_M])
    ra, rb = LidarRenderer(full, model).render_full(T), LidarRenderer(tile, model).render_full(T)
    a, b = ra.scan, rb.scan
    assert len(a) == len(b) > 500
    np.testing.assert_array_equal(ra.labels, rb.labels)
    np.testing.assert_allclose(a.points, b.points, atol=1e-4)
