"""KISS-ICP on a short synthetic scene with relief, and the ground filter."""

from __future__ import annotations

import numpy as np
import pytest
from roverslam.datasets.config import Scenario
from roverslam.datasets.synthetic import Relief, synthetic_dataset
from roverslam.slam import metrics as M
from roverslam.slam.lidar_odometry import KissOptions, ground_mask, run_kiss_icp


@pytest.fixture(scope="module")
def scene():
    # 12 scans 0.63 m apart over 1 m sinusoidal relief with 150 rocks on 120 m x 120 m
    sc = Scenario.model_validate(
        {"site": {"extent_m": (-60, 60, -20, 100), "rocks": {"count": 150}}}
    )
    return synthetic_dataset(
        sc,
        seed=0,
        scans=True,
        n_epochs=12,
        relief=Relief(1.0, (23.0, 11.0, 5.0)),
        scan_kwargs={"n_rings": 24, "n_azimuth": 480, "elevation_deg": (-35.0, 15.0)},
        waypoints=((0.0, 200.0),),
    )


@pytest.mark.parametrize("no_ground", [False, True])
def test_kiss_icp_drift_on_a_short_scene_with_relief(scene, no_ground: bool) -> None:
    truth = scene.truth.planar
    est = run_kiss_icp(
        scene.frames,
        truth[0],
        scene.T_base_lidar,
        KissOptions(no_ground=no_ground, voxel_size_m=0.5),
    )
    travelled_m = M.distance_travelled(truth)[-1]
    drift_fraction = 0.10  # stated drift: final error under 10 % of the 7.6 m travelled
    err = M.position_errors(est.poses, truth)
    assert err[-1] < drift_fraction * travelled_m, err
    # it moved (not the "standing still" failure): estimated path length within 10 %
    assert M.distance_travelled(est.poses)[-1] == pytest.approx(travelled_m, rel=0.1)


def test_ground_mask_drops_a_plane_and_keeps_a_box() -> None:
    rng = np.random.default_rng(0)
    ground = np.column_stack(
        [rng.uniform(-20, 20, (4000, 2)), -1.8 + 0.02 * rng.standard_normal(4000)]
    )
    box = np.column_stack([rng.uniform(5, 6, (300, 2)), rng.uniform(-1.8, -0.8, 300)])
    keep = ground_mask(np.vstack([ground, box]), cell_m=2.0, band_m=0.25)
    assert keep[:4000].mean() < 0.01
    assert keep[4000:].mean() > 0.6  # all of the box above the band


def test_deskew_only_when_sweeps_span_the_scan_interval() -> None:
    from roverslam.datasets.records import Scan
    from roverslam.slam.lidar_odometry import KissOdometry, needs_deskew

    n = 500
    pts = np.random.default_rng(1).uniform(-20, 20, (n, 3)).astype(np.float32)

    def scan(sweep_s: float) -> Scan:
        return Scan(
            t=0.0,
            points=pts,
            intensity=np.ones(n, np.float32),
            ring=np.zeros(n, np.uint16),
            time_offset=np.linspace(0, sweep_s, n).astype(np.float32),
            label=np.zeros(n, np.uint32),
        )

    assert needs_deskew(scan(0.1), 0.1) and not needs_deskew(scan(0.1), 60.0)
    assert not needs_deskew(scan(0.0), 0.1)
    # equal per-point times make KISS-ICP's normalisation divide by zero: they are not passed
    odo = KissOdometry(KissOptions(), deskew=True)
    T = odo.register(pts, np.zeros(n), 0.0)
    assert np.all(np.isfinite(T))
