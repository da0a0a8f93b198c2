"""Every estimator on a noise-free square loop with eight landmarks, and EKF properties."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose
from roverslam.datasets.config import Scenario
from roverslam.slam import metrics as M
from roverslam.slam.dead_reckoning import run_dead_reckoning
from roverslam.slam.ekf import EkfOptions, EkfSlam, run_ekf
from roverslam.slam.estimate import Epoch, epochs_from_frames
from roverslam.slam.graph import GraphOptions, body_to_world, run_graph, world_to_body
from roverslam.slam.motion import OdometryNoise
from scipy.stats import chi2

from roverslam.synthetic import synthetic_dataset
from tests.slam.loops import square_loop_dataset
from tests.slam.scoring import landmark_sources, truth_ids

P0 = np.diag([5.0**2, 5.0**2, np.deg2rad(0.001) ** 2])  # paper Sec. IV
NOISE = OdometryNoise()

EKF_OPTIONS = {
    "ekf-oracle": EkfOptions(association="oracle"),
    "ekf-jcbb-random": EkfOptions(),
    "ekf-all-oracle": EkfOptions(update="all", association="oracle"),
    "ekf-joseph-oracle": EkfOptions(joseph=True, association="oracle"),
    "ekf-update-first-oracle": EkfOptions(order="update-first", association="oracle"),
    "ekf-update-first-nn": EkfOptions(order="update-first", association="nn"),
    "ekf-all-jcbb": EkfOptions(association="jcbb", update="all"),
    "ekf-all-fej-oracle": EkfOptions(update="all", association="oracle", fej=True),
    "ekf-fej-jcbb": EkfOptions(fej=True),
}


@pytest.fixture(scope="module")
def loop():
    ds = square_loop_dataset(side_m=10.0, step_m=1.0, noise_free=True)
    return ds, epochs_from_frames(ds), ds.groundtruth.planar


def _run(name: str, epochs, q0, ids):
    if name == "dr":
        return run_dead_reckoning(epochs, q0, P0, NOISE)
    if name.startswith(("isam2", "lm")):
        solver, _, assoc = name.partition("-")
        return run_graph(epochs, q0, P0, NOISE, GraphOptions(solver, assoc or "jcbb"), ids=ids)
    return run_ekf(epochs, q0, P0, NOISE, EKF_OPTIONS[name], seed=1, ids=ids)


@pytest.mark.parametrize(
    "name", ["dr", *EKF_OPTIONS, "isam2", "lm", "isam2-oracle", "lm-oracle", "isam2-nn"]
)
def test_noise_free_square_loop_is_recovered_within_5_cm(loop, name: str) -> None:
    ds, epochs, truth = loop
    ids = truth_ids(ds)
    est = _run(name, epochs, truth[0], ids)
    atol_m = 0.05
    assert np.max(M.position_errors(est.poses, truth)) < atol_m
    if name != "dr":
        assert len(est.landmark_xy) == 8
        rocks = np.array([r.centre[:2] for r in ds.landmarks])
        rock_ids = np.array([r.id for r in ds.landmarks])
        source = landmark_sources(est, ids)
        assert sorted(source) == sorted(rock_ids)  # one map landmark per rock
        m = M.map_assignment(est.landmark_xy, rocks)
        assert m["map_assigned"] == 8 and m["map_unassigned"] == 0 and m["map_rmse_m"] < atol_m
        expected = "oracle" if "oracle" in name else "nn" if name.endswith("-nn") else "jcbb"
        assert est.notes["association"] == expected


def test_ekf_covariance_stays_symmetric_positive_definite() -> None:
    ds = synthetic_dataset(seed=4, n_epochs=120)
    ekf = EkfSlam(ds.groundtruth.planar[0], P0, NOISE, EkfOptions(update="all"))
    for ep in epochs_from_frames(ds):
        ekf.step(ep)
    assert_allclose(ekf.P, ekf.P.T, atol=0)
    assert np.linalg.eigvalsh(ekf.P).min() > 0


def test_same_seed_same_bits() -> None:
    ds = synthetic_dataset(seed=2, n_epochs=40)
    ep = epochs_from_frames(ds)
    ids, opt = truth_ids(ds), EkfOptions(association="oracle")
    q0 = ds.groundtruth.planar[0]
    a, b = (run_ekf(ep, q0, P0, NOISE, opt, seed=5, ids=ids) for _ in range(2))
    assert np.array_equal(a.poses, b.poses) and np.array_equal(a.nis, b.nis)
    c = run_ekf(ep, q0, P0, NOISE, opt, seed=6, ids=ids)
    assert not np.array_equal(a.poses, c.poses)  # the random landmark choice follows the seed
    d1, d2 = synthetic_dataset(seed=2, n_epochs=40), synthetic_dataset(seed=2, n_epochs=40)
    assert d1.odometry == d2.odometry


@pytest.mark.slow
def test_ekf_nis_stays_inside_its_chi2_bounds_in_a_small_monte_carlo() -> None:
    # 8 short runs of the paper's sensors (60 epochs each); the NIS mean over all updates of the
    # paper's EKF must sit inside the two-sided 99 % bounds of a chi^2_2 mean.
    sc = Scenario()
    nis = []
    for child in np.random.SeedSequence(11).spawn(8):
        data_seed, start_seed, choice_seed = (int(s) for s in child.generate_state(3))
        ds = synthetic_dataset(sc, seed=data_seed, n_epochs=60)
        rng = np.random.default_rng(start_seed)
        q0 = ds.groundtruth.planar[0] + rng.multivariate_normal(np.zeros(3), P0)
        est = run_ekf(
            epochs_from_frames(ds),
            q0,
            P0,
            NOISE,
            EkfOptions(association="oracle"),
            seed=choice_seed,
            ids=truth_ids(ds),
        )
        nis.append(est.nis)
    nis = np.concatenate(nis)
    n = len(nis)
    lo, hi = chi2.ppf(0.005, 2 * n) / n, chi2.ppf(0.995, 2 * n) / n
    assert lo < nis.mean() < hi, (nis.mean(), lo, hi)


def test_marginals_rotate_between_body_and_world() -> None:
    # along-track 1 m^2, cross-track 0.01 m^2 in the body frame of a rover heading north:
    # in the world frame x (east) is cross-track and y (north) is along-track
    body = np.diag([1.0, 0.01, 1e-4])
    world = body_to_world(body, np.pi / 2)
    assert_allclose(world, np.diag([0.01, 1.0, 1e-4]), atol=1e-15)
    assert_allclose(world_to_body(world, np.pi / 2), body, atol=1e-15)


def test_fej_propagation_takes_the_update_correction_into_the_displacement() -> None:
    """Huang, Mourikis & Roumeliotis (2010): Phi(k+1, k) from p_{k+1|k} - p_{k|k-1}, so the
    position an update moved the rover by joins the next propagation's displacement."""
    from roverslam.datasets.records import OdometryStep, RangeBearing
    from roverslam.slam.motion import motion_jacobians

    q0 = np.array([0.0, 0.0, 0.3])
    P = np.diag([0.5, 0.4, 0.01])
    for fej in (False, True):
        ekf = EkfSlam(q0, P, NOISE, EkfOptions(association="oracle", update="all", fej=fej))
        z = RangeBearing(0.0, 10.0, 0.2, np.diag([1e-4, 1e-5]))
        ekf.augment([z])
        ekf.book.l_fe.append(ekf.x[3:5].copy())
        ekf._P[3:5, :3] = ekf._P[:3, 3:5] = 0.0  # a landmark known apart from the pose
        ekf._P[3:5, 3:5] = np.eye(2) * 1e-4
        ekf.update([(RangeBearing(0.0, 10.3, 0.21, np.diag([1e-4, 1e-5])), 0)])
        dp = ekf._dp.copy() if fej else np.zeros(2)
        x, Pb = ekf.x.copy(), ekf.P.copy()
        u = np.array([0.7, 0.02])
        ekf.predict([OdometryStep(60.0, 60.0, 0.7, float(q0[2] + 0.02))])
        F_q, F_v = motion_jacobians(x[:3], u)
        F_q[0, 2] -= dp[1]
        F_q[1, 2] += dp[0]
        want = F_q @ Pb[:3, :3] @ F_q.T + F_v @ NOISE.V_at(0.7) @ F_v.T
        assert_allclose(ekf.P[:3, :3], want, atol=1e-12)
        if fej:
            assert np.linalg.norm(dp) > 1e-3  # the update did move the rover
            assert_allclose(ekf.P[:3, 3:5], F_q @ Pb[:3, 3:5], atol=1e-12)


@pytest.mark.slow
def test_fej_keeps_the_all_landmark_ekf_consistent_where_the_standard_one_is_not() -> None:
    """Sparse landmarks re-observed every epoch: the standard EKF's heading variance shrinks
    spuriously (Huang et al. 2010; Bailey et al. 2006), FEJ's does not."""
    nees = {}
    for fej in (False, True):
        vals = []
        for seed in range(3):
            ds = synthetic_dataset(seed=seed, n_epochs=150, scenario=_sparse())
            ep, truth = epochs_from_frames(ds), ds.groundtruth.planar
            opt = EkfOptions(update="all", association="oracle", fej=fej)
            est = run_ekf(ep, truth[0], P0, NOISE, opt, ids=truth_ids(ds))
            vals.append(M.nees(est.poses, est.covariances, truth).mean())
        nees[fej] = float(np.mean(vals))
    assert nees[True] < nees[False]
    assert nees[True] < chi2.ppf(0.99, 3 * 3) / 3  # mean of 3 runs' NEES (3 dof): in its band


def _sparse() -> Scenario:
    sc = Scenario()
    return sc.model_copy(
        update={
            "site": sc.site.model_copy(
                update={"rocks": sc.site.rocks.model_copy(update={"count": 25})}
            )
        }
    )


def test_ekf_slip_estimates_a_constant_slip_through_the_landmarks() -> None:
    """Wheel odometry 1 / (1 - s) long (Eq. 5 with s = 0.15): the slip state converges to s,
    and the position error stays below the slip-blind EKF's."""
    from dataclasses import replace

    ds = synthetic_dataset(seed=2, n_epochs=150, scenario=_sparse())
    s_true = 0.15
    epochs = [
        replace(
            e, odometry=tuple(replace(o, distance=o.distance / (1 - s_true)) for o in e.odometry)
        )
        for e in epochs_from_frames(ds)
    ]
    truth = ds.groundtruth.planar
    noise = OdometryNoise(slip_mean=0.0, slip_sigma=0.0, slip_walk=0.005)
    est = run_ekf(epochs, truth[0], P0, noise, EkfOptions(update="all", fej=True, slip_state=True))
    blind = run_ekf(epochs, truth[0], P0, noise, EkfOptions(update="all", fej=True))
    assert est.slip is not None and est.slip.shape == (len(epochs), 2)
    assert abs(est.slip[-50:, 0].mean() - s_true) < 0.02  # atol 0.02 in slip ratio
    assert np.all(est.slip[-50:, 1] < 0.05)  # and it knows it
    err = M.position_errors(est.poses, truth)
    err_blind = M.position_errors(blind.poses, truth)
    assert err.mean() < err_blind.mean()
    assert est.notes["options"]["slip_state"] is True
    assert M.nees(est.poses, est.covariances, truth).mean() < 3 * 3  # not overconfident


def test_landmark_walk_bounds_how_well_a_landmark_is_known() -> None:
    """``EkfOptions.landmark_walk_m``: a rock seen again and again from a known pose. Without
    the walk its variance along the line of sight falls as R / N; with it, it settles at the
    scalar Kalman steady state P = (-Q + sqrt(Q^2 + 4 Q R)) / 2 (Q = sigma_w^2, after the
    update; Bar-Shalom, Li & Kirubarajan 2001, Sec. 6.2), whatever the number of looks."""
    from roverslam.datasets.records import RangeBearing

    R = np.diag([0.03**2, np.deg2rad(0.5) ** 2])
    z = RangeBearing(t=0.0, range=10.0, bearing=0.0, covariance=R)
    P0 = np.diag([1e-12, 1e-12, 1e-14])  # the pose is known

    def looks(walk: float, n: int) -> EkfSlam:
        ekf = EkfSlam(np.zeros(3), P0, OdometryNoise(), EkfOptions(landmark_walk_m=walk))
        ekf.augment([z])
        for _ in range(n):
            ekf.update([(z, 0)])
        return ekf

    Q = 0.005**2
    steady = (-Q + np.sqrt(Q * Q + 4.0 * Q * R[0, 0])) / 2.0
    for n in (200, 400):
        assert looks(0.005, n).P[3, 3] == pytest.approx(steady, rel=1e-3)  # along the range
    assert looks(0.0, 400).P[3, 3] == pytest.approx(R[0, 0] / 401, rel=1e-3)
    assert looks(0.0, 400).P[3, 3] < 0.1 * steady


@pytest.mark.parametrize(("solver", "update_every"), [("isam2", 1), ("isam2", 3), ("lm", 1)])
def test_graph_landmark_walk_is_a_chain_with_the_linear_smoothers_marginal(
    solver: str, update_every: int
) -> None:
    """``GraphOptions(landmark_walk_m=...)``: a rock dead ahead (bearing 0), seen from a rover
    that stands still. Along x the problem is linear: poses x_k (prior sigma_0, between
    factors of ODOMETRY_FLOOR's 1 mm), the rock's variables l_k (a walk of sigma_w per
    re-observation) and ranges z_k = l_k - x_k. The last variable's x-variance is the
    information matrix's inverse there, built here by hand; without the walk, one variable.
    Held-back updates (``update_every``) change nothing on a linear problem."""
    from roverslam.datasets.records import RangeBearing
    from roverslam.slam.graph import ODOMETRY_FLOOR

    s0, sf, sr, sw = 0.01, float(np.sqrt(ODOMETRY_FLOOR[0, 0])), 0.03, 0.005
    R = np.diag([sr**2, np.deg2rad(0.5) ** 2])
    n = 30
    epochs = [
        Epoch(t=float(k), odometry=(), observations=(RangeBearing(float(k), 10.0, 0.0, R),))
        for k in range(n)
    ]
    P0 = np.diag([s0**2, s0**2, 1e-8])
    ids = [[7]] * n

    def linear_variance(walk: float) -> float:
        m = n if walk > 0 else 1  # rock variables
        A = np.zeros((n + m, n + m))  # information: x_0..x_{n-1}, then l_0..l_{m-1}
        A[0, 0] += s0**-2
        for k in range(1, n):
            d = np.zeros(n + m)
            d[k], d[k - 1] = 1.0, -1.0
            A += np.outer(d, d) / sf**2
        for k in range(n):
            d = np.zeros(n + m)
            d[n + min(k, m - 1)], d[k] = 1.0, -1.0
            A += np.outer(d, d) / sr**2
            if walk > 0 and k:
                d = np.zeros(n + m)
                d[n + k], d[n + k - 1] = 1.0, -1.0
                A += np.outer(d, d) / walk**2
        return float(np.linalg.inv(A)[-1, -1])

    for walk in (sw, 0.0):
        o = GraphOptions(solver, "oracle", landmark_walk_m=walk, update_every=update_every)
        est = run_graph(epochs, np.zeros(3), P0, NOISE, o, ids=ids)
        assert est.notes["walk_variables"] == (n - 1 if walk else 0)
        assert_allclose(est.landmark_xy, [[10.0, 0.0]], atol=1e-9)
        assert est.landmark_cov[0, 0, 0] == pytest.approx(linear_variance(walk), rel=1e-4)
    assert linear_variance(sw) > 1.5 * linear_variance(0.0)  # the walk bounds what is known


@pytest.mark.parametrize("walk", [0.0, 0.005])
def test_one_front_end_pass_gives_isam2_and_lm_as_their_own_runs(loop, walk: float) -> None:
    """``run_isam2_and_lm``: LM associates with the iSAM2 front end, so one pass serves both;
    each estimate is bit for bit what its own ``run_graph`` gives."""
    from roverslam.slam.graph import run_isam2_and_lm

    ds, epochs, truth = loop
    o = GraphOptions(association="jcbb", lm_init="isam2", landmark_walk_m=walk)
    both = run_isam2_and_lm(epochs, truth[0], P0, NOISE, o)
    for solver, est in zip(("isam2", "lm"), both, strict=True):
        alone = run_graph(epochs, truth[0], P0, NOISE, dataclasses.replace(o, solver=solver))
        assert est.notes["solver"] == solver
        assert np.array_equal(est.poses, alone.poses)
        assert np.array_equal(est.covariances, alone.covariances)
        assert np.array_equal(est.online, alone.online)
        assert np.array_equal(est.landmark_xy, alone.landmark_xy)
        assert np.array_equal(est.landmark_cov, alone.landmark_cov)
        assert all(map(np.array_equal, est.associations, alone.associations))
