"""The bag's /odom is slam's dead reckoning (the ``dr`` variant), from the composition root."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from roverslam.datasets.format import write_dataset
from roverslam.slam.dead_reckoning import run_dead_reckoning
from roverslam.slam.estimate import epochs_from_frames
from typer.testing import CliRunner

from roverslam.bench import initial_covariance, noise_from_scenario
from roverslam.cli import app
from roverslam.export import bag_odometry
from roverslam.synthetic import synthetic_dataset


def test_bag_odometry_is_the_dr_variant_at_every_epoch() -> None:
    ds = synthetic_dataset(seed=3, n_epochs=30)
    sc = ds.scenario
    q0 = np.array([*sc.mission.start_m, np.deg2rad(sc.mission.start_heading_deg)])
    dr = run_dead_reckoning(
        epochs_from_frames(ds), q0, initial_covariance(sc), noise_from_scenario(sc)
    )
    odom = bag_odometry(ds)
    assert len(odom.poses) == len(ds.odometry)
    # the sample that closes each epoch carries that epoch's dead reckoning
    last = {f.index: ds.odometry.index(f.odometry[-1]) for f in ds if f.odometry}
    for k, i in last.items():
        assert_allclose(odom.poses[i], dr.poses[k], rtol=0, atol=1e-12)
        assert_allclose(odom.covariances[i], dr.covariances[k], rtol=1e-12, atol=0)


def test_export_command_writes_the_dead_reckoning(tmp_path: Path) -> None:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ds = synthetic_dataset(seed=3, n_epochs=6, scans=True, scan_kwargs={"n_azimuth": 90})
    write_dataset(ds, tmp_path / "data", ds.scenario)
    res = CliRunner().invoke(app, ["export", str(tmp_path / "data"), "--out", str(tmp_path / "b")])
    assert res.exit_code == 0, res.output
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Reader(tmp_path / "b") as reader:
        conns = [c for c in reader.connections if c.topic == "/odom"]
        got = [ts.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    want = bag_odometry(ds).poses
    xy = np.array([(m.pose.pose.position.x, m.pose.pose.position.y) for m in got])
    assert_allclose(xy, want[:, :2], atol=1e-9)


def _topics(path: Path) -> dict[str, list[bytes]]:
    """Each topic's raw CDR messages, in order."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list[bytes]] = {}
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(bytes(raw))
    return out


def _truth_scrambled(ds):
    """The truth wall's scramble (ids permuted, point labels shuffled) with the true poses
    moved too: the sensor stream untouched."""
    from dataclasses import replace

    from roverslam.datasets.geometry import rpy_to_matrix, se3
    from roverslam.datasets.records import Trajectory

    from tests.roverslam.test_truth_wall import _scrambled

    s = _scrambled(ds, 11)
    kick = se3(rpy_to_matrix(0.0, 0.0, 0.3), [1.5, -2.0, 0.1])
    gt = Trajectory(ds.groundtruth.times, kick @ ds.groundtruth.poses)
    truths = tuple(replace(t, T_world_base=kick @ t.T_world_base) for t in s.truths)
    return replace(s, groundtruth=gt, truths=truths)


@pytest.mark.slow
def test_no_topic_but_the_truths_depends_on_the_truth_stream(tmp_path: Path) -> None:
    from roverslam.datasets.exporters import TRUTH_TOPICS

    from roverslam.export import export_dataset

    ds = synthetic_dataset(seed=3, n_epochs=6, scans=True, scan_kwargs={"n_azimuth": 90})
    scrambled = _truth_scrambled(ds)
    export_dataset(ds, tmp_path / "a", labels=True)
    export_dataset(scrambled, tmp_path / "b", labels=True)
    a, b = _topics(tmp_path / "a"), _topics(tmp_path / "b")
    assert (
        a.keys()
        == b.keys()
        == {
            "/lidar/points",
            "/odom",
            "/imu",
            "/tf",
            "/tf_static",
            "/groundtruth",
            "/groundtruth/labels",
        }
    )
    sensors = sorted(a.keys() - set(TRUTH_TOPICS))
    assert [k for k in sensors if a[k] != b[k]] == []
    # the scramble reached the bag: the truth topics, and only they, changed
    assert all(a[k] != b[k] for k in TRUTH_TOPICS)


@pytest.mark.slow
def test_export_command_writes_labels_only_when_asked(tmp_path: Path) -> None:
    ds = synthetic_dataset(seed=3, n_epochs=4, scans=True, scan_kwargs={"n_azimuth": 60})
    write_dataset(ds, tmp_path / "data", ds.scenario)
    runner = CliRunner()
    for flag, name in (([], "plain"), (["--labels"], "labelled")):
        res = runner.invoke(
            app, ["export", str(tmp_path / "data"), "--out", str(tmp_path / name), *flag]
        )
        assert res.exit_code == 0, res.output
    assert "/groundtruth/labels" not in _topics(tmp_path / "plain")
    assert len(_topics(tmp_path / "labelled")["/groundtruth/labels"]) == len(ds)
    assert (tmp_path / "plain" / "plain.mcap").is_file()  # Foxglove on plain/*.mcap finds it
    res = runner.invoke(
        app,
        ["export", str(tmp_path / "data"), "-f", "ply", "--labels", "--out", str(tmp_path / "p")],
    )
    assert res.exit_code == 2 and "--labels" in res.stderr
