"""KISS-ICP: options into its config, our driver against its own, odometry guesses, the
degeneracy check, the planar motion covariance, and drift on a short synthetic scene."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from kiss_icp.kiss_icp import KissICP
from numpy.testing import assert_allclose
from roverslam.datasets.config import Scenario
from roverslam.datasets.geometry import planar_from_se3, rpy_to_matrix, se3, se3_from_planar
from roverslam.datasets.records import OdometryStep, Scan
from roverslam.sim.kinematic import Relief
from roverslam.slam import metrics as M
from roverslam.slam.lidar_odometry import (
    KissOdometry,
    KissOptions,
    kiss_config,
    lidar_motion,
    needs_deskew,
    odometry_motion,
    planar_motion,
    registration_quality,
    residual_jacobian,
    run_kiss_icp,
    seeded_increment,
)

from roverslam.synthetic import synthetic_dataset


def _box_room(rng: np.random.Generator, n: int = 3000) -> np.ndarray:
    """Points on a floor and two walls: every direction constrained."""
    floor = np.column_stack([rng.uniform(-10, 10, (n, 2)), np.full(n, -1.8)])
    wall_x = np.column_stack([np.full(n, 8.0), rng.uniform(-10, 10, n), rng.uniform(-1.8, 2, n)])
    wall_y = np.column_stack([rng.uniform(-10, 10, n), np.full(n, 9.0), rng.uniform(-1.8, 2, n)])
    return np.vstack([floor, wall_x, wall_y])


def _level_ground_mask(points: np.ndarray) -> np.ndarray:
    return points[:, 2] < -1.6  # the test scenes' ground lies 1.8 m below a level sensor


@pytest.fixture(scope="module")
def scene():
    # 8 scans 0.63 m apart over 1 m sinusoidal relief with 150 rocks on 120 m x 120 m (a
    # 40 m range stays inside it)
    sc = Scenario.model_validate(
        {"site": {"extent_m": (-60, 60, -20, 100), "rocks": {"count": 150}}}
    )
    return synthetic_dataset(
        sc,
        seed=0,
        scans=True,
        n_epochs=8,
        relief=Relief(1.0, (23.0, 11.0, 5.0)),
        scan_kwargs={"n_rings": 24, "n_azimuth": 360, "elevation_deg": (-35.0, 15.0)},
        waypoints=((0.0, 200.0),),
    )


def test_options_reach_kiss_icps_own_config() -> None:
    opt = KissOptions(
        max_range_m=33.0,
        min_range_m=1.5,
        voxel_size_m=0.35,
        initial_threshold_m=0.7,
        min_motion_m=0.05,
        max_points_per_voxel=7,
        max_iterations=42,
        convergence=2e-4,
        max_threads=1,
    )
    cfg = KissOdometry(opt).config
    assert (cfg.data.max_range, cfg.data.min_range, cfg.data.deskew) == (33.0, 1.5, False)
    assert (cfg.mapping.voxel_size, cfg.mapping.max_points_per_voxel) == (0.35, 7)
    assert (cfg.registration.max_num_iterations, cfg.registration.max_num_threads) == (42, 1)
    assert cfg.registration.convergence_criterion == 2e-4
    assert cfg.adaptive_threshold.initial_threshold == 0.7
    assert cfg.adaptive_threshold.min_motion_th == 0.05
    car = kiss_config(KissOptions.car_default(), deskew=True)
    # KISS-ICP's own rule for a car: voxel = max_range / 100
    assert (car.mapping.voxel_size, car.data.max_range, car.data.deskew) == (0.8, 80.0, True)
    assert car.adaptive_threshold.initial_threshold == 2.0
    assert KissOptions.rover() == KissOptions()
    assert KissOptions().notes()["voxel_size_m"] == KissOptions().voxel_m


def test_without_a_guess_our_driver_is_kiss_icp_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    room = _box_room(rng)
    # one thread: KISS-ICP's parallel reduction sums in a load-dependent order
    opt = KissOptions(max_range_m=30.0, voxel_size_m=0.5, max_threads=1)
    ours, theirs = KissOdometry(opt), KissICP(kiss_config(opt, deskew=False))
    for k in range(4):
        T = se3_from_planar(-0.3 * k, 0.1 * k, 0.02 * k)
        pts = (room - T[:3, 3]) @ T[:3, :3]  # the room seen from pose T
        ours.register(pts)
        theirs.register_frame(pts, np.array([]))
        assert np.array_equal(ours.icp.last_pose, theirs.last_pose)
    assert_allclose(planar_from_se3(ours.icp.last_pose), [-0.9, 0.3, 0.06], atol=0.02)
    assert ours.last_registration is None and ours.odometry_fallbacks == 0


def test_a_guessed_registration_is_checked_and_kept_when_constrained() -> None:
    room = _box_room(np.random.default_rng(5))
    opt = KissOptions(max_range_m=30.0, voxel_size_m=0.5, guess="wheel", max_deviation_m=0.15)
    odo = KissOdometry(opt)
    step = se3_from_planar(-0.3, 0.1, 0.02)
    T = np.eye(4)
    for k in range(4):
        pts = (room - T[:3, 3]) @ T[:3, :3]
        odo.register(pts, initial_guess=None if k == 0 else step @ se3(t=[0.05, 0.0, 0.0]))
        T = T @ step
    reg = odo.last_registration
    assert reg is not None and not reg.fallback and reg.constraint > 0.1
    assert odo.odometry_fallbacks == 0
    assert_allclose(planar_from_se3(odo.icp.last_pose), [-0.9, 0.3, 0.06], atol=0.02)
    # a guess 1 m off along the wall is more than the registration may move: rejected
    odo.register((room - T[:3, 3]) @ T[:3, :3], initial_guess=step @ se3(t=[0.0, 1.0, 0.0]))
    assert odo.odometry_fallbacks == 1 and odo.last_registration.fallback


def _tilted_mount() -> np.ndarray:
    return se3(rpy_to_matrix(0.1, -0.3, 0.4), [0.4, -0.1, 1.8])


def test_the_tilt_gate_holds_a_tipped_pose_to_the_imu_and_the_map_frames_tilt() -> None:
    """Poses tilted a constant c off the IMU (the map frame's own tilt) pass the gate; a
    pose tipped 2 deg more takes the IMU's tilt plus the running mean of c, its yaw and
    position kept."""
    M = _tilted_mount()
    opt = KissOptions(tilt_gate_sigma=3.0, imu_tilt_sigma_deg=0.2)
    odo = KissOdometry(opt, T_base_lidar=M)
    imu0 = (0.02, -0.01)  # the first scan's IMU tilt: its level frame
    level0 = se3(rpy_to_matrix(*imu0, 0.0)) @ M
    assert odo._levelled(np.eye(4), imu0) is not None
    t, yaw, c = np.array([3.0, -1.0, 0.2]), 0.7, np.radians([0.3, -0.2])

    def pose(roll: float, pitch: float) -> np.ndarray:  # T_lidar0_lidark of a base attitude
        return np.linalg.inv(level0) @ se3(rpy_to_matrix(roll, pitch, yaw), t) @ M

    for k in range(5):
        imu = np.array([0.03, 0.05]) + 0.01 * k
        p = pose(*(imu + c))
        assert odo._levelled(p, tuple(imu)) is p
    assert odo.tilt_resets == 0
    mean = 5 * c / 6  # the first scan's d (zero) and five of c
    imu = np.array([0.08, 0.10])
    tipped = pose(*(imu + c + np.radians([0.0, 2.0])))
    assert_allclose(odo._levelled(tipped, tuple(imu)), pose(*(imu + mean)), atol=1e-12)
    assert odo.tilt_resets == 1
    off = KissOdometry(KissOptions(), T_base_lidar=M)  # the default: no gate
    off._levelled(np.eye(4), imu0)
    assert off._levelled(tipped, tuple(imu)) is tipped and off.tilt_resets == 0


def test_a_registration_that_tips_is_levelled_by_the_imu() -> None:
    """The box room registers level, the IMU says the base pitched 2 deg: the pose takes
    the IMU's pitch (the room's points cannot tell, the pose's yaw and position stay)."""
    room = _box_room(np.random.default_rng(8))
    opt = KissOptions(max_range_m=30.0, guess="odometry", tilt_gate_sigma=3.0)
    odo, free = KissOdometry(opt), KissOdometry(dataclasses.replace(opt, tilt_gate_sigma=np.inf))
    step = se3_from_planar(-0.3, 0.1, 0.02)
    for o in (odo, free):
        o.register(room, initial_guess=None, roll_pitch=(0.0, 0.0))
        o.register((room - step[:3, 3]) @ step[:3, :3], None, None, step, (0.0, np.radians(2)))
    assert odo.tilt_resets == 1 and free.tilt_resets == 0
    pitch = float(np.arcsin(-odo.icp.last_pose[2, 0]))
    assert pitch == pytest.approx(np.radians(2.0), abs=1e-9)
    assert_allclose(planar_from_se3(odo.icp.last_pose), planar_from_se3(free.icp.last_pose))
    assert_allclose(odo.icp.last_pose[:3, 3], free.icp.last_pose[:3, 3])


def test_the_seed_keeps_constant_velocity_unless_the_imu_turns_or_the_speed_changes() -> None:
    v = se3_from_planar(0.6, 0.0, 0.001)
    # the odometry 1 deg off the prediction (inside 3 sigma of the IMU): the prediction kept
    o = se3_from_planar(0.62, 0.01, np.radians(1.0))
    assert np.array_equal(seeded_increment(v, o, 2.4, 0.5), v)
    # a turn begins (5 deg): the odometry's rotation, the prediction's translation
    o = se3_from_planar(0.62, 0.01, np.radians(5.0))
    inc = seeded_increment(v, o, 2.4, 0.5)
    assert_allclose(inc[:3, :3], o[:3, :3])
    assert_allclose(inc[:3, 3], v[:3, 3])
    # starting from rest: the prediction stands still, the wheels moved 0.6 m
    start = se3_from_planar(0.6, 0.0, 0.0)
    assert_allclose(seeded_increment(np.eye(4), start, 2.4, 0.5), start)
    # yaw is compared about the base's z axis: a LIDAR mounted pitched 90 deg (its own z
    # axis horizontal) sees the base's 5 deg turn as a rotation about its x axis
    pitched = se3(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]), [0.5, 0, 1.8])
    v_l, o_l = (lidar_motion(se3_from_planar(0.6, 0.0, a), pitched) for a in (0.0, 0.087))
    assert_allclose(seeded_increment(v_l, o_l, 2.4, 0.5, pitched)[:3, :3], o_l[:3, :3])
    o_small = lidar_motion(se3_from_planar(0.6, 0.0, 0.02), pitched)
    assert np.array_equal(seeded_increment(v_l, o_small, 2.4, 0.5, pitched), v_l)


def _step(t: float, dt: float, d: float, yaw: float) -> OdometryStep:
    return OdometryStep(t=t, dt=dt, distance=d, yaw=yaw)


def test_odometry_motion_straight_arc_and_reference_sample() -> None:
    ref = _step(0.0, 0.0, 0.0, 1.0)  # a reference reading: heading 1 rad, no motion
    straight = odometry_motion([ref, _step(60.0, 60.0, 0.6, 1.0)])
    assert_allclose(straight, se3(t=[0.6, 0.0, 0.0]), atol=1e-12)
    # one sample of d along a turn of dpsi: chord at the mid heading (Eq. 6)
    d, dpsi = 0.6, 0.2
    arc = odometry_motion([_step(60.0, 60.0, d, 1.0 + dpsi)], previous=ref)
    expected = [d * np.cos(dpsi / 2), d * np.sin(dpsi / 2), dpsi]
    assert_allclose(planar_from_se3(arc), expected, atol=1e-12)
    # across the +-pi seam the increment stays small
    seam = odometry_motion(
        [_step(60.0, 60.0, d, -np.pi + 0.05)], previous=_step(0, 0, 0, np.pi - 0.05)
    )
    assert_allclose(planar_from_se3(seam)[2], 0.1, atol=1e-12)
    assert_allclose(odometry_motion([]), np.eye(4))
    assert_allclose(odometry_motion([ref]), np.eye(4), atol=1e-15)


def test_lidar_motion_of_a_turn_under_an_offset_mount() -> None:
    T_base_lidar = se3(t=[0.5, 0.0, 1.8])
    turn = se3_from_planar(0.0, 0.0, np.pi / 2)  # the base turns in place
    T = lidar_motion(turn, T_base_lidar)
    # the LIDAR, 0.5 m ahead of the turning axis, moves from (0.5, 0) to (0, 0.5) in base
    # coordinates: by (-0.5, 0.5) in its own start frame, and turns 90 deg
    assert_allclose(planar_from_se3(T), [-0.5, 0.5, np.pi / 2], atol=1e-12)


def test_the_degeneracy_check_sees_sliding_on_a_plane() -> None:
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(2)
    room = _box_room(rng)
    floor = room[:3000]
    for pts, constrained in ((room, True), (floor, False)):
        target = pts + 0.005 * rng.standard_normal(pts.shape)
        reg = registration_quality(pts[::3], np.eye(4), target, cKDTree(target), 1.0)
        assert (reg.constraint > KissOptions().min_constraint) == constrained, reg.constraint
        assert reg.sigma2_m2 < 0.01**2


def _exp_right(T: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """T exp(xi) for xi = (v, w), exactly (Rodrigues), the perturbation ``residual_jacobian``
    differentiates."""
    from scipy.spatial.transform import Rotation

    out = T.copy()
    out[:3, :3] = T[:3, :3] @ Rotation.from_rotvec(xi[3:]).as_matrix()
    out[:3, 3] = T[:3, 3] + T[:3, :3] @ xi[:3]
    return out


@pytest.mark.parametrize("metric", ["plane", "point"])
def test_residual_jacobian_against_central_differences(metric: str) -> None:
    rng = np.random.default_rng(5)
    p = rng.uniform(-20.0, 20.0, (7, 3))
    q = rng.uniform(-20.0, 20.0, (7, 3))  # fixed correspondences
    n_w = rng.standard_normal((7, 3))
    n_w /= np.linalg.norm(n_w, axis=1, keepdims=True)  # world-frame normals
    T = se3(rpy_to_matrix(0.1, -0.2, 0.7), [1.0, -2.0, 0.5])
    R = T[:3, :3]

    def residual(xi: np.ndarray) -> np.ndarray:
        Tx = _exp_right(T, xi)
        e = p @ Tx[:3, :3].T + Tx[:3, 3] - q
        if metric == "plane":
            return np.einsum("mi,mi->m", e, n_w)
        return (e @ R).ravel()  # in the scan's frame at T (what registration_quality uses)

    J = residual_jacobian(p, n_w @ R if metric == "plane" else None).reshape(-1, 6)
    h = 1e-6
    num = np.column_stack([(residual(h * e) - residual(-h * e)) / (2 * h) for e in np.eye(6)])
    assert_allclose(J, num, atol=1e-6)


def test_point_to_point_quality_sees_points_on_one_line() -> None:
    """The rocks alone: point-to-point residuals; spread rocks constrain every direction,
    returns on one line through the sensor leave the rotation about it free."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(6)
    rocks = np.vstack(  # eight 1 m rocks at 8-40 m, 12 returns each
        [c + 0.4 * rng.standard_normal((12, 3)) for c in rng.uniform(-40, 40, (8, 3))]
    )
    line = np.outer(np.linspace(5.0, 40.0, 60), [0.6, 0.8, 0.0])
    for pts, constrained in ((rocks, True), (line, False)):
        target = pts + 0.01 * rng.standard_normal(pts.shape)
        reg = registration_quality(pts, np.eye(4), target, cKDTree(target), 1.0, "point")
        assert (reg.constraint > KissOptions().min_constraint) == constrained, reg.constraint
        assert reg.n == len(pts)
    # point-to-point: 1/3 of the rows constrain each translation
    assert reg.H[0, 0] == pytest.approx(reg.n)


def test_planar_motion_and_its_covariance() -> None:
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(3)
    room = _box_room(rng)
    target = room + 0.01 * rng.standard_normal(room.shape)
    reg = registration_quality(room[::2], np.eye(4), target, cKDTree(target), 1.0)
    T_base_lidar = se3(t=[0.0, 0.0, 1.8])
    inc = se3_from_planar(0.6, 0.02, 0.01)
    u, P = planar_motion(inc, reg, T_base_lidar)
    assert_allclose(u, [0.6, 0.02, 0.01], atol=1e-12)
    assert np.all(np.linalg.eigvalsh(P) > 0) and np.all(np.isfinite(P))
    # the point-to-plane information of 4500 points at sigma 1 cm: far below a centimetre,
    # so the floor (1 cm, 0.05 deg) dominates
    assert np.sqrt(P[0, 0]) == pytest.approx(0.01, rel=0.2)
    _, P_none = planar_motion(inc, None, T_base_lidar)
    assert np.all(np.isinf(np.diag(P_none)))


def test_a_scan_without_rocks_dead_reckons_on_the_odometry() -> None:
    """No rock left after the ground filter: the pose moves by this scan's odometry increment
    (not the constant velocity, which would repeat the last increment)."""
    pts = _box_room(np.random.default_rng(7))
    odo = KissOdometry(
        KissOptions(no_ground=True, guess="odometry"), ground_mask=lambda p: np.ones(len(p), bool)
    )
    a, b = se3_from_planar(0.6, 0.01, 0.05), se3_from_planar(0.5, -0.02, -0.03)
    assert_allclose(odo.register(pts), np.eye(4))
    assert_allclose(odo.register(pts, initial_guess=a), a, atol=1e-12)
    assert_allclose(odo.register(pts, initial_guess=b), a @ b, atol=1e-12)
    assert odo.fallbacks == 3 and odo.registrations == [None, None, None]
    # without a guess (KISS-ICP's own mode) the prediction is its constant velocity
    cv = KissOdometry(KissOptions(no_ground=True), ground_mask=lambda p: np.ones(len(p), bool))
    cv.icp.last_delta = a.copy()
    assert_allclose(cv.register(pts), a, atol=1e-12)


def test_the_ground_filter_is_injected_and_sees_level_points() -> None:
    with pytest.raises(ValueError, match="ground_mask"):
        KissOdometry(KissOptions(no_ground=True))
    seen = []
    pitched = se3(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]))
    pts_level = _box_room(np.random.default_rng(4))

    def mask(points: np.ndarray) -> np.ndarray:
        seen.append(points)
        return _level_ground_mask(points)

    # a LIDAR mounted pitched 90 deg: its points are levelled by the mount before the mask
    odo = KissOdometry(
        KissOptions(no_ground=True, max_range_m=30.0), ground_mask=mask, T_base_lidar=pitched
    )
    odo.register(pts_level @ pitched[:3, :3])
    assert_allclose(seen[0], pts_level[np.linalg.norm(pts_level, axis=1) <= 30.0], atol=1e-9)
    assert odo.fallbacks == 0
    odo.register(pts_level[:3000] @ pitched[:3, :3])  # floor only: nothing left, registered whole
    assert odo.fallbacks == 1


# the test scene's own settings (24 rings on 40 m, not the paper's LIDAR): KISS-ICP's map
# density and convergence test, a 0.5 m voxel
SCENE = dict(
    max_range_m=40.0,
    voxel_size_m=0.5,
    initial_threshold_m=0.5,
    max_points_per_voxel=20,
    convergence=1e-4,
)


@pytest.mark.parametrize(
    "options",
    [
        KissOptions(**SCENE),
        KissOptions(**SCENE, no_ground=True),
        KissOptions(**SCENE, guess="odometry"),
        KissOptions(**SCENE, guess="wheel", max_deviation_m=0.15),
        KissOptions(**SCENE, no_ground=True, guess="odometry"),
    ],
    ids=["kiss-icp", "noground", "odom", "wheel", "noground-odom"],
)
def test_kiss_icp_drift_on_a_short_scene_with_relief(scene, options: KissOptions) -> None:
    truth = scene.groundtruth.planar
    est = run_kiss_icp(
        scene.frames, truth[0], scene.T_base_lidar, options, ground_mask=_level_ground_mask
    )
    travelled_m = M.distance_travelled(truth)[-1]
    drift_fraction = 0.10  # stated drift: final error under 10 % of the 4.4 m travelled
    err = M.position_errors(est.poses, truth)
    assert err[-1] < drift_fraction * travelled_m, err
    # it moved (not the "standing still" failure): estimated path length within 10 %
    assert M.distance_travelled(est.poses)[-1] == pytest.approx(travelled_m, rel=0.1)
    assert est.notes["kiss_options"]["voxel_size_m"] == 0.5
    assert est.notes["no_ground_fallbacks"] == 0


def test_deskew_only_when_sweeps_span_the_scan_interval() -> None:
    n = 500
    pts = np.random.default_rng(1).uniform(-20, 20, (n, 3)).astype(np.float32)

    def scan(sweep_s: float) -> Scan:
        return Scan(
            t=0.0,
            points=pts,
            intensity=np.ones(n, np.float32),
            ring=np.zeros(n, np.uint16),
            time_offset=np.linspace(0, sweep_s, n).astype(np.float32),
        )

    assert needs_deskew(scan(0.1), 0.1) and not needs_deskew(scan(0.1), 60.0)
    assert not needs_deskew(scan(0.0), 0.1)
    # equal per-point times make KISS-ICP's normalisation divide by zero: they are not passed
    odo = KissOdometry(KissOptions(), deskew=True)
    T = odo.register(pts, np.zeros(n), 0.0)
    assert np.all(np.isfinite(T))
