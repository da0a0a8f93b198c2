"""The renderer on exact geometry: a plane at known height, a sphere at known range."""

from __future__ import annotations

import math
import time

import numba as nb
import numpy as np
import pytest
from roverslam.datasets.geometry import se3
from roverslam.datasets.records import Mesh, Trajectory
from roverslam.perception import raykernels as rk
from roverslam.perception.lidar import PRESETS
from roverslam.perception.renderer import LidarRenderer, interpolate_poses, uniform_labels
from roverslam.perception.scene import LidarScene
from scipy.spatial.transform import Rotation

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


# --- same bits on every thread count, and as the renderer before its kernels were split ---

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


@nb.njit(cache=True)
def _old_splitmix(key, i):  # pragma: no cover - numba
    z = key + (np.uint64(i) + np.uint64(1)) * _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@nb.njit(cache=True)
def _old_scan_returns(hits, tables, fx, want_truth, truth_offset, out):  # pragma: no cover
    """The return kernel as it stood before the split (commit 8361565), kept as the reference."""
    t_hit, normals, rays, geometry, primitive = hits
    albedo, label_table, label_offset, dirs_nominal, ring_all, time_all = tables
    rmin, rmax, cos_graze, min_intensity, r_ref2 = fx[0], fx[1], fx[2], fx[3], fx[4]
    drop_thr, drop_key, sigma_r, noise_key = fx[5], fx[6], fx[7], fx[8]
    points, r_true, intensity, ring, time_offset, label, truth_ref = out
    n = 0
    c0 = np.float32(0.0)
    s0 = np.float32(0.0)
    for i in range(t_hit.shape[0]):
        r = t_hit[i]
        if not (r >= rmin and r <= rmax):
            continue
        c = abs(
            normals[i, 0] * rays[i, 3] + normals[i, 1] * rays[i, 4] + normals[i, 2] * rays[i, 5]
        )
        g = geometry[i]
        inten = min(albedo[g] * c * r_ref2 / (r * r), np.float32(1.0))
        if c < cos_graze or inten < min_intensity:
            continue
        if drop_thr > 0 and (_old_splitmix(drop_key, i) >> np.uint64(40)) < drop_thr:
            continue
        rm = r
        if sigma_r > 0:
            if (n & 1) == 0:
                w = _old_splitmix(noise_key, n >> 1)
                u1 = np.float32((w >> np.uint64(40)) + np.uint64(1)) * np.float32(1.0 / (1 << 24))
                u2 = np.float32(w & np.uint64(0xFFFFFF)) * np.float32(1.0 / (1 << 24))
                rho = sigma_r * np.sqrt(np.float32(-2.0) * np.log(u1))
                ang = np.float32(2.0 * np.pi) * u2
                c0 = rho * np.cos(ang)
                s0 = rho * np.sin(ang)
                rm = r + c0
            else:
                rm = r + s0
        for k in range(3):
            points[n, k] = dirs_nominal[i, k] * rm
        if want_truth:
            for k in range(3):
                truth_ref[n, k] = np.float64(rays[i, k] + rays[i, 3 + k] * r) + truth_offset[k]
        r_true[n] = r
        intensity[n] = inten
        ring[n] = ring_all[i]
        time_offset[n] = time_all[i]
        label[n] = label_table[label_offset[g] + primitive[i]]
        n += 1
    return n


def _old_render_full(renderer: LidarRenderer, pose, t: float, rng) -> dict[str, np.ndarray]:
    """``render_full`` as it stood before the split: the same draws in the same order, the
    one-pass kernel above, the undistorted points by numpy's float64 matmul."""
    scene = renderer.scene
    T_cols, T_ref = renderer._poses(pose, t)
    R = np.ascontiguousarray(T_cols[:, :3, :3], dtype=np.float32)
    o = np.ascontiguousarray(T_cols[:, :3, 3] - scene.origin, dtype=np.float32)
    rays = np.empty_like(renderer._rays)
    C = renderer.model.columns
    rk.make_rays(renderer._cos_az, renderer._sin_az, *renderer._beam_factors(rng), R, o, rays, 0, C)
    hit = scene.cast_local(rays, 1)
    hits = rk.Hits(
        hit["t_hit"], hit["primitive_normals"], rays, hit["geometry_ids"], hit["primitive_ids"]
    )
    fx = renderer._effects(rng)
    n_rays = len(rays)
    out = (
        np.empty((n_rays, 3), np.float32),
        *(np.empty(n_rays, d) for d in (np.float32, np.float32, np.uint16, np.float32, np.uint32)),
        np.empty((n_rays, 3), np.float64),
    )
    tables = (scene.albedo_table, scene.label_table, scene.label_offsets, *renderer._beam_tables)
    n = _old_scan_returns(hits, tables, fx, True, scene.origin - T_ref[:3, 3], out)
    points, r_true, intensity, ring, time_offset, label, truth_ref = (a[:n] for a in out)
    undistorted = (truth_ref @ T_ref[:3, :3]).astype(np.float32)
    return dict(
        points=points,
        intensity=intensity,
        ring=ring,
        time_offset=time_offset,
        labels=label,
        undistorted=undistorted,
        range_true_m=r_true,
    )


def _fields(res) -> dict[str, np.ndarray]:
    s = res.scan
    return dict(
        points=s.points,
        intensity=s.intensity,
        ring=s.ring,
        time_offset=s.time_offset,
        labels=res.labels,
        undistorted=res.undistorted,
        range_true_m=res.range_true_m,
    )


def _assert_same_bits(a: dict, b: dict) -> None:
    for k in a:
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        assert a[k].tobytes() == b[k].tobytes(), k


def _rocky_scene() -> LidarScene:
    """A plane, a wall, six rocks of their own and two rocks in one mesh (labels 7 and 8, as
    a site's rock mesh holds them: the label looked up per triangle)."""
    rocks = [
        sphere_mesh([6.0 * np.cos(a), 6.0 * np.sin(a), 0.8], 1.0, k + 1)
        for k, a in enumerate(np.linspace(0.0, 2 * np.pi, 7)[:-1])
    ]
    a, b = sphere_mesh([12.0, 3.0, 1.0], 1.5, 7), sphere_mesh([-3.0, 12.0, 1.0], 1.5, 8)
    pair = Mesh(
        np.concatenate([a.vertices, b.vertices]),
        np.concatenate([a.triangles, b.triangles + len(a.vertices)]),
        np.concatenate([a.labels, b.labels]),
    )
    return LidarScene([plane_mesh(0.0), wall_mesh(40.0), *rocks, pair])


def test_uniform_labels_name_a_geometry_of_one_label_and_flag_a_mixed_one() -> None:
    scene = _rocky_scene()
    np.testing.assert_array_equal(uniform_labels(scene), [0, 0, 1, 2, 3, 4, 5, 6, -1])


@pytest.mark.parametrize("name", ["VLP-16", "OS1-64", "paper"])
@pytest.mark.parametrize("moving", [False, True])
def test_every_thread_count_renders_the_bits_of_the_renderer_before_the_split(
    name: str, moving: bool
) -> None:
    # a high dropout rate puts odd return counts at the part boundaries (a part that starts
    # on the second Gaussian of a noise word)
    model = PRESETS[name].with_(dropout_prob=0.2)
    scene = _rocky_scene()
    T = se3(Rotation.from_rotvec([0.01, -0.02, 0.7]).as_matrix(), [0.5, -0.3, H_M])
    pose = (
        Trajectory(
            np.array([0.0, 1.0]),
            np.stack(
                [T, T @ se3(Rotation.from_rotvec([0.0, 0.02, 0.3]).as_matrix(), [2.0, 0.5, 0.1])]
            ),
        )
        if moving
        else T
    )
    renderers = {k: LidarRenderer(scene, model, nthreads=k) for k in (1, 2, 3, 5)}
    for seed in (None, 11):

        def rng(seed=seed):
            return None if seed is None else np.random.default_rng(seed)

        ref_rng = rng()
        ref = _old_render_full(renderers[1], pose, 0.25, ref_rng)
        assert len(ref["points"]) > 1000
        for renderer in renderers.values():
            g = rng()
            _assert_same_bits(ref, _fields(renderer.render_full(pose, 0.25, g)))
            if seed is not None:  # the same draws from the caller's generator, no more
                assert g.bit_generator.state == ref_rng.bit_generator.state
        plain = renderers[3].render(pose, 0.25, rng())
        assert plain.points.tobytes() == ref["points"].tobytes()


def _one_pass_and_its_inputs():
    """A VLP-16 scan of the rocky scene by the one-pass kernels (its fields), with what its
    kernels took: the renderer (its rays left in it), the effects (the same draws, in
    render's order) and the cast's hits. Dropout makes odd counts at part boundaries."""
    model = PRESETS["VLP-16"].with_(dropout_prob=0.2)
    renderer = LidarRenderer(_rocky_scene(), model, nthreads=1)
    one = _fields(renderer.render_full(se3(t=[0.0, 0.0, H_M]), 0.0, np.random.default_rng(5)))
    g = np.random.default_rng(5)
    renderer._beam_factors(g)
    fx = renderer._effects(g)
    rays = renderer._rays
    hit = renderer.scene.cast_local(rays, 1)
    hits = rk.Hits(
        hit["t_hit"], hit["primitive_normals"], rays, hit["geometry_ids"], hit["primitive_ids"]
    )
    return renderer, one, fx, hits


def _returns_buffer(n: int) -> rk.Returns:
    return rk.Returns(
        np.empty((n, 3), np.float32),
        *(np.empty(n, d) for d in (np.float32, np.float32, np.uint16, np.float32, np.uint32)),
        np.empty((n, 3), np.float32),
    )


def _written(out: rk.Returns, n: int) -> dict:
    """The first ``n`` returns of ``out`` under ``_fields``' names."""
    return dict(
        points=out.points[:n],
        intensity=out.intensity[:n],
        ring=out.ring[:n],
        time_offset=out.time_offset[:n],
        labels=out.label[:n],
        range_true_m=out.r_true[:n],
    )


def test_a_part_starting_on_an_odd_return_writes_what_the_one_pass_kernel_wrote() -> None:
    renderer, one, fx, hits = _one_pass_and_its_inputs()
    rays, scene = renderer._rays, renderer.scene
    tables = renderer._tables(scene)
    kept, inten = np.empty(len(rays), np.int32), np.empty(len(rays), np.float32)
    n = rk.select_returns(hits, tables, fx, 0, len(rays), kept, inten)
    assert n == len(one["points"])
    split = int(kept[100]) + 1  # 101 returns before it: the second part starts on an odd one
    m0 = rk.select_returns(hits, tables, fx, 0, split, kept, inten)
    m1 = rk.select_returns(hits, tables, fx, split, len(rays), kept[split:], inten[split:])
    assert (m0, m0 + m1) == (101, n)
    out = _returns_buffer(n)
    head = (hits, tables, fx, True, scene.origin - scene.origin, np.eye(3))
    rk.write_returns(*head, kept[split : split + m1], inten[split : split + m1], m0, out)
    rk.write_returns(*head, kept[:m0], inten[:m0], 0, out)
    got = _written(out, n)
    _assert_same_bits({k: one[k] for k in got}, got)


@pytest.mark.parametrize("chunk", [1000, 4096, 7777])
def test_chunks_taken_by_any_threads_write_what_the_one_pass_kernels_wrote(chunk: int) -> None:
    import threading

    renderer, one, fx, hits = _one_pass_and_its_inputs()
    rays, scene = renderer._rays, renderer.scene
    K = -(-len(rays) // chunk)
    state, counts = np.zeros(4, np.int64), np.zeros(K, np.int64)
    out = _returns_buffer(len(rays))
    kept = np.empty(len(rays), np.int32), np.empty(len(rays), np.float32)
    args = (hits, renderer._tables(scene), fx, True, scene.origin - scene.origin, np.eye(3))
    args = (*args, *kept, chunk, state, counts, out)
    helpers = [threading.Thread(target=rk.returns_in_chunks, args=(*args, False)) for _ in "abc"]
    for h in helpers:
        h.start()
    n = rk.returns_in_chunks(*args, True)
    for h in helpers:
        h.join()
    assert n == len(one["points"]) and counts.sum() == n and list(state) == [K + 4, K, K + 4, K]
    got = _written(out, n)
    _assert_same_bits({k: one[k] for k in got}, got)
    # a helper that comes after: every chunk taken, it returns at once, writing nothing
    empty = rk.Returns(*(np.empty((0, *a.shape[1:]), a.dtype) for a in out))
    late = rk.returns_in_chunks(*args[:-1], empty, False)
    assert late == n and list(state) == [K + 5, K, K + 5, K]


def test_a_chunk_held_by_another_thread_is_waited_for() -> None:
    import threading

    r = LidarRenderer(_plane_scene(), fan_model([-10.0, -20.0], columns=8), nthreads=1)
    R, o = np.eye(3, dtype=np.float32)[None], np.zeros((1, 3), np.float32)
    beams = (r._cos_az, r._sin_az, *r._beam_factors(None), R, o, r._rays)
    rk.rays_in_chunks(None, beams, 2, np.array([4, 4], np.int64), True)  # compiled: all done
    state = np.array([4, 3], np.int64)  # 4 chunks of 2 columns, all taken, one not done

    def finish() -> None:  # the thread that holds it
        time.sleep(0.05)
        state[1] = 4

    holder = threading.Thread(target=finish)
    holder.start()
    t0 = time.perf_counter()
    rk.rays_in_chunks(None, beams, 2, state, True)  # takes none: waits for the held one
    waited = time.perf_counter() - t0
    holder.join()
    assert waited >= 0.04 and list(state) == [5, 4]


def test_rotate_rows_has_the_bits_of_numpys_matmul() -> None:
    # what ``truth_ref @ R_ref`` gave before the undistortion moved into the kernel (numpy on
    # OpenBLAS sums each entry with fused multiply-adds, in the order rotate_rows writes out)
    rng = np.random.default_rng(3)
    x = rng.normal(0.0, 80.0, (5000, 3))
    R = Rotation.random(random_state=4).as_matrix()
    out = np.empty_like(x)
    rk.rotate_rows(x, R, out)
    assert out.tobytes() == (x @ R).tobytes()


def test_rotvecs_are_scipys_on_rotations_and_on_a_matrix_off_orthogonal() -> None:
    from roverslam.perception.renderer import _rotvecs

    A = Rotation.random(2000, random_state=1).as_matrix()
    small = Rotation.from_rotvec(np.random.default_rng(2).normal(0.0, 0.01, (2000, 3)))
    M = np.swapaxes(A, 1, 2) @ (A @ small.as_matrix())  # key-to-key rotations, rounded
    assert _rotvecs(M).tobytes() == Rotation.from_matrix(M).as_rotvec().tobytes()
    skewed = M[:3].copy()
    skewed[1, 0, 1] += 1e-9  # past scipy's tolerance: scipy re-orthogonalises it
    assert _rotvecs(skewed).tobytes() == Rotation.from_matrix(skewed).as_rotvec().tobytes()


@pytest.mark.parametrize("n_keys", [1, 2, 7])
def test_column_poses_have_the_bits_of_interpolate_poses(n_keys: int) -> None:
    from roverslam.perception.renderer import _slerp_keys

    rng = np.random.default_rng(n_keys)
    times = np.cumsum(rng.uniform(0.05, 0.3, n_keys))
    rots = Rotation.from_rotvec(rng.normal(0.0, 0.4, (n_keys, 3))).as_matrix()
    poses = np.stack([se3(r, rng.normal(0.0, 30.0, 3)) for r in rots])
    traj = Trajectory(times, poses)
    # inside, on and outside the keys' span
    q = np.sort(np.concatenate([rng.uniform(times[0] - 0.1, times[-1] + 0.1, 300), times]))
    ref = interpolate_poses(traj, q)
    tt = np.clip(q, times[0], times[-1])
    times_k, pos_k, R_k, terms = _slerp_keys(traj, tt)
    terms = terms or (np.zeros((0, 9)),) * 3 + (np.zeros(0),)
    origin = np.array([3.0, -2.0, 1.0])
    T = np.zeros((len(q), 4, 4))
    T[:, 3, 3] = 1.0
    R, o = np.empty((len(q), 3, 3), np.float32), np.empty((len(q), 3), np.float32)
    for c0, c1 in ((0, 100), (100, len(q))):  # in two parts, as the renderer splits them
        rk.column_poses(tt, times_k, pos_k, R_k, *terms, origin, T, R, o, c0, c1)
    assert T.tobytes() == ref.tobytes()
    assert R.tobytes() == ref[:, :3, :3].astype(np.float32).tobytes()
    assert o.tobytes() == (ref[:, :3, 3] - origin).astype(np.float32).tobytes()


# --- the Box-Muller noise's logf and sincosf: glibc's bits, written out ---


def _glibc_on_fma_hardware() -> bool:
    """Whether numpy's float32 log/sin/cos in numba are glibc's FMA builds (x86-64 Linux,
    glibc >= 2.28, a CPU with FMA): the functions ``rk._logf`` and ``rk._sincosf`` copy."""
    import platform

    libc, version = platform.libc_ver()
    if platform.machine() != "x86_64" or libc != "glibc":
        return False
    if tuple(int(v) for v in version.split(".")[:2]) < (2, 28):
        return False
    try:
        with open("/proc/cpuinfo") as f:
            return " fma " in f.read()
    except OSError:
        return False


@nb.njit  # not cached: a cache would keep the rk kernels inlined when it was written
def _noise_inputs(k, which):  # pragma: no cover - numba
    """Input ``k`` of 2^24: u1 of Box-Muller (``which`` 0) or its angle 2 pi u2 (1)."""
    if which == 0:
        return np.float32(np.uint64(k) + np.uint64(1)) * np.float32(rk._U24)
    return np.float32(rk._TWO_PI) * (np.float32(np.uint64(k)) * np.float32(rk._U24))


@nb.njit  # not cached: a cache would keep the rk kernels inlined when it was written
def _libm_mismatches():  # pragma: no cover - numba
    """How many of the 2^24 inputs ``rk._logf`` and ``rk._sincosf`` (sin, cos) give other bits
    than the C library's logf, sinf and cosf (numpy's float32 log, sin and cos in numba)."""
    bad = np.zeros(3, np.int64)
    for k in range(1 << 24):
        u1 = _noise_inputs(k, 0)
        bad[0] += rk._f32_bits(rk._logf(u1)) != rk._f32_bits(np.log(u1))
    for k in range(1 << 24):
        ang = _noise_inputs(k, 1)
        bad[1] += rk._f32_bits(rk._sincosf(ang)[0]) != rk._f32_bits(np.sin(ang))
    for k in range(1 << 24):
        ang = _noise_inputs(k, 1)
        bad[2] += rk._f32_bits(rk._sincosf(ang)[1]) != rk._f32_bits(np.cos(ang))
    return bad


@nb.njit  # not cached: a cache would keep the rk kernels inlined when it was written
def _port_ulps(step):  # pragma: no cover - numba
    """The largest error of ``rk._logf`` and ``rk._sincosf`` (sin, cos) from float64 log, sin
    and cos, in units in the last place of float32, on every ``step``-th of their inputs."""
    worst = np.zeros(3)
    for k in range(0, 1 << 24, step):
        u1, ang = _noise_inputs(k, 0), _noise_inputs(k, 1)
        sn, cs = rk._sincosf(ang)
        for row, got, exact in (
            (0, rk._logf(u1), math.log(np.float64(u1))),
            (1, sn, math.sin(np.float64(ang))),
            (2, cs, math.cos(np.float64(ang))),
        ):
            _, e = math.frexp(abs(exact))
            ulp = 2.0 ** (max(e, -125) - 24)
            worst[row] = max(worst[row], abs(np.float64(got) - exact) / ulp)
    return worst


def test_noise_logf_and_sincosf_are_within_an_ulp() -> None:
    assert np.all(_port_ulps(16) < 1.0)


@pytest.mark.skipif(not _glibc_on_fma_hardware(), reason="the C library is not glibc on FMA")
def test_noise_logf_and_sincosf_have_glibcs_bits_on_every_input() -> None:
    np.testing.assert_array_equal(_libm_mismatches(), [0, 0, 0])
