"""The GTSAM example loader (datasets/gtsam_data.py) against GTSAM's own parser, real file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from roverslam.datasets import DatasetError
from roverslam.datasets import open as open_dataset
from roverslam.datasets.gtsam_data import (
    compose_paper,
    compose_pose2,
    example_file,
    open_gtsam,
    parse_planar_graph,
    polar_covariance,
)

from tests.conftest import numerical_jacobian

gtsam = pytest.importorskip("gtsam")
VP_POSES = 6969  # Victoria Park in the GTSAM wheel: 6,968 odometry lines, 3,640 landmark lines
VP_MEASUREMENTS = 3640
VP_LANDMARKS = 151


@pytest.fixture(scope="module")
def victoria():
    return open_gtsam("victoria_park")


def test_locates_the_same_file_as_gtsam_without_importing_it() -> None:
    assert example_file("victoria_park") == Path(gtsam.findExampleDataFile("victoria_park.txt"))


def test_victoria_park_frames_and_truth_stream(victoria) -> None:
    assert len(victoria) == VP_POSES
    assert sum(len(f.observations) for f in victoria) == VP_MEASUREMENTS
    assert victoria.n_landmarks == VP_LANDMARKS
    assert victoria.groundtruth is None
    ids = {i for k in range(len(victoria)) for i in victoria.frame_truth(k).observation_ids}
    assert len(ids) == VP_LANDMARKS
    first = victoria[0].odometry
    assert len(first) == 1 and first[0].dt == 0.0  # the IMU reference sample, no motion
    for k in (1, 500, 6968):
        (s,) = victoria[k].odometry
        assert s.dt == 1.0 and len(victoria.frame_truth(k).observation_ids) == len(
            victoria[k].observations
        )
    m = victoria.odometry_model
    # the file's COV diag(1e-4, 4e-6, 4e-6): sigma_x 1 cm, sigma_theta 2 mrad per step
    assert m.sigma_d_m == pytest.approx(0.01, rel=1e-3)
    assert m.sigma_yaw_rad == pytest.approx(0.002, rel=1e-9)
    assert m.sigma_lateral_m == pytest.approx(0.002, rel=1e-3)
    # the chord-along-midpoint-heading model against composing the Pose2 steps exactly
    assert victoria.conversion["max_dead_reckoning_gap_m"] < 0.5
    assert victoria.conversion["path_length_m"] == pytest.approx(4026.6, abs=1.0)


def test_same_factors_as_gtsam_load2D() -> None:
    n = 600
    ds = open_gtsam("victoria_park", max_poses=n, measurement_covariance="gtsam")
    g = ds.graph
    graph, _ = gtsam.load2D(str(g.path), maxIndex=int(g.pose_ids[-1]))
    between, br = [], []
    for i in range(graph.size()):
        f = graph.at(i)
        if isinstance(f, gtsam.BetweenFactorPose2):
            if f.keys()[1] <= g.pose_ids[-1]:
                between.append(f)
        elif isinstance(f, gtsam.BearingRangeFactor2D):
            br.append(f)
    assert len(between) == len(g.odometry) == n - 1
    for k, f in enumerate(between):
        assert list(f.keys()) == [g.pose_ids[k], g.pose_ids[k + 1]]
        m = f.measured()
        assert_allclose([m.x(), m.y(), m.theta()], g.odometry[k], atol=1e-12)
        assert_allclose(f.noiseModel().covariance(), g.odometry_cov[k], rtol=1e-9)
    assert len(br) == len(g.meas_lines)
    # our measurements, frame by frame, in file order
    ours = [(k, o) for k in range(len(ds)) for o in ds[k].observations]
    ids = [i for k in range(len(ds)) for i in ds.frame_truth(k).observation_ids]
    L = gtsam.symbol_shorthand.L
    for f, (k, o), lid in zip(br, ours, ids, strict=True):
        assert list(f.keys()) == [g.pose_ids[k], L(lid)]
        assert f.measured().bearing().theta() == pytest.approx(o.bearing, abs=1e-12)
        assert f.measured().range() == pytest.approx(o.range, abs=1e-12)
        # GTSAM orders (bearing, range); ours is (range, bearing)
        assert_allclose(f.noiseModel().covariance()[::-1, ::-1], o.covariance, rtol=1e-9)


def test_polar_covariance_is_the_jacobian_of_the_files_xy_covariance(victoria) -> None:
    g = victoria.graph
    for m in (0, 1000, 3639):
        xy, C = g.meas_xy[m], g.meas_xy_cov[m]
        J = numerical_jacobian(lambda p: np.array([np.hypot(*p), np.arctan2(p[1], p[0])]), xy)
        assert_allclose(polar_covariance(xy[None], C[None])[0], J @ C @ J.T, rtol=1e-6, atol=1e-9)
    k = int(g.meas_pose[0])
    o = victoria[k].observations[0]
    # isotropic 0.4 m^2: sigma_r 0.63 m, sigma_beta 0.63 m / r
    assert_allclose(np.diag(o.covariance), [0.4, 0.4 / o.range**2], rtol=1e-9)


def test_paper_inputs_follow_the_pose2_steps_on_an_arc() -> None:
    # an arc of radius 10 m: the chord points along the midpoint heading, both models agree
    dth = 0.1
    step = np.array([[10 * np.sin(dth), 10 * (1 - np.cos(dth)), dth]] * 20)
    d = np.hypot(step[:, 0], step[:, 1])
    assert_allclose(compose_paper(d, step[:, 2]), compose_pose2(step), atol=1e-12)


def test_loader_hook_and_prefix() -> None:
    ds = open_dataset("gtsam:victoria_park", max_poses=100)
    assert len(ds) == 100 and ds.name == "victoria_park"


BAD = [
    ("ODOMETRY 0 1 0.1 0 0 0.0001 0 0 4e-06 0 4e-06\nODOMETRY 1 2 0.1 0\n", 2, "truncated"),
    ("ODOMETRY 0 1 0.1 0 0 0.0001 0 0 4e-06 0 4e-06\nLANDMARK 1 5 1.0 x 0.4 0 0.4\n", 2, "number"),
    (
        "ODOMETRY 0 1 0.1 0 0 0.0001 0 0 4e-06 0 4e-06\nODOMETRY 3 4 0.1 0 0 1 0 0 1 0 1\n",
        2,
        "chain",
    ),
    ("ODOMETRY 0 1 0.1 0 0 0.0001 0.5 0 4e-06 0 4e-06\n", 1, "layout"),
    ("ODOMETRY 0 1 0.1 0 0 0.0001 0 0 4e-06 0 4e-06\nLANDMARK 0 5 1 1 0.4 0 0.4\n", 2, "latest"),
    ("ODOMETRY 0 1 0.1 0 0 0.0001 0 0 4e-06 0 4e-06\nODOMETRX 1 2\n", 2, "unknown tag"),
    ("ODOMETRY 0 1 nan 0 0 0.0001 0 0 4e-06 0 4e-06\n", 1, "non-finite"),
]


@pytest.mark.parametrize(("text", "line", "what"), BAD)
def test_bad_lines_name_file_and_line(tmp_path: Path, text: str, line: int, what: str) -> None:
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(DatasetError, match=rf"bad\.txt:{line}: .*{what}"):
        parse_planar_graph(p)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="no such GTSAM dataset"):
        open_dataset(f"gtsam:{tmp_path / 'none.txt'}")


# Plaza1 / Plaza2 in the GTSAM wheel: rows of NAME_DR.txt and NAME_TD.txt, beacons in NAME_.mat
PLAZA_ROWS = {"plaza1": (9657, 3529), "plaza2": (4090, 1816)}


@pytest.mark.parametrize("name", sorted(PLAZA_ROWS))
def test_plaza_loader_keeps_the_truth_apart(name: str) -> None:
    from roverslam.datasets.gtsam_data import open_plaza

    d = open_plaza(name)
    n_odo, n_rng = PLAZA_ROWS[name]
    assert d.odometry.shape == (n_odo, 3) and d.truth_xy.shape == (n_odo + 1, 3)
    assert d.ranges.shape == (n_rng, 2) and d.beacon_ids.shape == (n_rng,)
    assert set(d.beacon_ids.tolist()) == set(d.beacons[:, 0].astype(int).tolist())
    assert len(d.beacons) == 4 and np.all(np.diff(d.ranges[:, 0]) >= 0)
    assert_allclose(d.start[:2], d.truth_xy[0, 1:])  # the start is the truth's first fix
    # the start heading is the direction of travel: the first metres of the truth go that way
    far = np.flatnonzero(np.hypot(*(d.truth_xy[:, 1:] - d.truth_xy[0, 1:]).T) > 2.0)[0]
    step = d.truth_xy[far, 1:] - d.truth_xy[0, 1:]
    dpsi = np.arctan2(step[1], step[0]) - d.start[2] - d.odometry[:far, 2].sum() / 2
    assert abs((dpsi + np.pi) % (2 * np.pi) - np.pi) < 0.3


def test_plaza_bad_row_names_file_and_line(tmp_path: Path) -> None:
    import shutil

    from roverslam.datasets.gtsam_data import gtsam_data_folder, open_plaza

    for suffix in ("_DR.txt", "_TD.txt", "_.mat"):
        shutil.copy(gtsam_data_folder() / f"Plaza2{suffix}", tmp_path / f"Plaza2{suffix}")
    lines = (tmp_path / "Plaza2_TD.txt").read_text().splitlines()
    lines[4] = lines[4].rsplit(maxsplit=1)[0]  # a truncated row: three values
    (tmp_path / "Plaza2_TD.txt").write_text("\n".join(lines) + "\n")
    with pytest.raises(DatasetError, match=r"Plaza2_TD\.txt:5: expected 4 values, got 3"):
        open_plaza("plaza2", folder=tmp_path)
    with pytest.raises(DatasetError, match="no such range-only dataset"):
        open_plaza("plaza9")
