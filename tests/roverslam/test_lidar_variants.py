"""The LIDAR-odometry variants in the bench: scenario options reach KISS-ICP; ekf-lo (the EKF
with kiss-icp-noground-odom's poses as measurements) and ekf-lo-inc (its increments as the
motion input), from the same pass over the scans, are scored like every variant, and
skipped without scans, naming why."""

from __future__ import annotations

import numpy as np
import pytest
from kiss_icp.threshold import FixedThreshold
from roverslam.datasets.config import Scenario
from roverslam.sim.kinematic import Relief
from roverslam.slam.lidar_odometry import KissOdometry, KissOptions

from roverslam.bench import LO_POSE, kiss_options, run_bench
from roverslam.synthetic import synthetic_dataset


@pytest.fixture(scope="module")
def dataset():
    sc = Scenario.model_validate(
        {"site": {"extent_m": (-60, 60, -20, 100), "rocks": {"count": 150}}}
    )
    return synthetic_dataset(
        sc,
        seed=1,
        scans=True,
        n_epochs=8,
        relief=Relief(1.0, (23.0, 11.0, 5.0)),
        scan_kwargs={"n_rings": 24, "n_azimuth": 360, "elevation_deg": (-35.0, 15.0)},
        waypoints=((0.0, 200.0),),
    )


@pytest.mark.slow
def test_ekf_lo_runs_on_the_lidar_poses_and_ekf_lo_inc_on_the_increments(dataset) -> None:
    names = ["ekf", "ekf-lo", "ekf-lo-inc", "kiss-icp-noground-odom"]
    v = run_bench(dataset, names, association="jcbb", figures=False)["variants"]
    assert set(v) == {"ekf-jcbb", "ekf-lo-jcbb", "ekf-lo-inc-jcbb", "kiss-icp-noground-odom"}
    lo, inc, ekf = v["ekf-lo-jcbb"], v["ekf-lo-inc-jcbb"], v["ekf-jcbb"]
    # the inputs they took are the checked registrations of kiss-icp-noground-odom (the
    # first scan has none; nor have scans with too few rock returns) that agree with the
    # wheels (the chi-square gate), and they changed the estimate
    notes = v["kiss-icp-noground-odom"]["notes"]
    unregistered = notes["odometry_fallbacks"] + notes["no_ground_fallbacks"]
    for est, used in ((lo, "lidar_poses"), (inc, "lidar_increments")):
        registered = est["notes"]["lidar_registered"]
        assert registered == len(dataset) - 1 - unregistered
        assert registered >= est["notes"][used] > 0
        assert est["final_error_m"] != ekf["final_error_m"]
        assert np.isfinite(est["nees_mean"])
    # metrics.json says what each input was made of
    used_lo, used_inc = lo["notes"]["lidar_odometry"], inc["notes"]["lidar_odometry"]
    assert used_lo["stream"] == used_inc["stream"] == "kiss-icp-noground-odom"
    assert used_lo["fusion"] == "pose" and used_inc["fusion"] == "fuse"
    assert used_lo["measurement_sigma"] == pytest.approx(
        [*LO_POSE.measurement_sigma[:2], np.rad2deg(LO_POSE.measurement_sigma[2])]
    )
    assert used_lo["components"] == LO_POSE.components == "yaw"
    assert used_inc["floor"] == pytest.approx([0.03, 0.03, 0.1])
    pose = lo["notes"]["lidar_pose"]  # the filter's own count: every accepted pose updated
    assert pose["updates"] == lo["notes"]["lidar_poses"] and pose["nis_dof"] == 1  # the yaw
    assert lo["notes"]["options"]["lo_frame"] and not inc["notes"]["options"]["lo_frame"]


def test_ekf_lo_alone_streams_the_scans_and_is_skipped_without_them() -> None:
    m = run_bench(synthetic_dataset(n_epochs=5), ["dr", "ekf-lo"], figures=False)
    assert set(m["variants"]) == {"dr"} and "no scans" in m["skipped"]["ekf-lo-jcbb"]


def test_scenario_options_reach_kiss_icp_through_the_bench() -> None:
    sc = Scenario.model_validate(
        {
            "estimation": {
                "lidar_odometry": {
                    "voxel_size_m": 0.45,
                    "fixed_threshold_m": 0.3,
                    "max_points_per_voxel": 6,
                    "min_constraint": 0.002,
                }
            }
        }
    )
    odo = KissOdometry(kiss_options("kiss-icp-odom", sc), ground_mask=lambda p: p[:, 2] < -1.6)
    cfg = odo.config
    assert (cfg.mapping.voxel_size, cfg.mapping.max_points_per_voxel) == (0.45, 6)
    assert cfg.adaptive_threshold.fixed_threshold == 0.3
    assert isinstance(odo.icp.adaptive_threshold, FixedThreshold)
    assert odo.icp.adaptive_threshold.get_threshold() == 0.3
    assert odo.opt.guess == "odometry" and odo.opt.min_constraint == 0.002
    assert odo.opt.notes()["fixed_threshold_m"] == 0.3  # what metrics.json records
    # the car default is KISS-ICP's, whatever the scenario says
    assert kiss_options("kiss-icp-car", sc) == KissOptions.car_default()
    assert kiss_options("kiss-icp", None) == KissOptions.rover()
    # the variant's own map density, unless the scenario gives one (above: 6)
    assert kiss_options("kiss-icp-odom", None).max_points_per_voxel == 2


def test_the_rock_registrations_tilt_gate_takes_the_scenarios_imu_noise() -> None:
    sc = Scenario.model_validate({"sensors": {"imu": {"sigma_tilt_deg": 0.5}}})
    opt = kiss_options("kiss-icp-noground-odom", sc)
    assert (opt.tilt_gate_sigma, opt.imu_tilt_sigma_deg) == (3.0, 0.5)
    assert kiss_options("kiss-icp-odom", sc).tilt_gate_sigma == float("inf")  # whole scans
    lo = {"estimation": {"lidar_odometry": {"tilt_gate_sigma": 4.0}}}
    assert kiss_options("kiss-icp-noground-odom", Scenario.model_validate(lo)).tilt_gate_sigma == 4
