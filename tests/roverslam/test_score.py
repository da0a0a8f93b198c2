"""``roverslam score``: bench's own poses scored again give bench's figures; bags, the LIDAR
frame, maps and covariances; every bad input exits 2 naming the file and line."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from roverslam.datasets import open as open_dataset
from roverslam.datasets import trajectory_io as tio
from roverslam.datasets.errors import DatasetError
from roverslam.datasets.format import DatasetWriter
from roverslam.datasets.geometry import se3_from_planar
from roverslam.datasets.tables import kitti_poses_text, tum_text
from roverslam.slam import metrics as M
from typer.testing import CliRunner

import roverslam.cli  # noqa: F401  (registers the commands)
from roverslam.bench import run_bench
from roverslam.cli.app import app
from roverslam.score import TrajectorySource, match_times, score_trajectories
from roverslam.synthetic import synthetic_dataset
from tests.datasets.test_trajectory_io import write_bag

runner = CliRunner()
TOL = 1e-9  # the brief's equality: bench's figures, re-scored from its written poses
# every trajectory figure bench writes (the keys of the one scorer's trajectory part)
TRAJECTORY_KEYS = sorted(M.trajectory_metrics(np.zeros((3, 3)), np.zeros((3, 3))))


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """The synthetic dataset of seed 4, 20 epochs, as a folder without point files."""
    ds = synthetic_dataset(seed=4, n_epochs=20)
    out = tmp_path_factory.mktemp("ds") / "ds"
    w = DatasetWriter(out, ds.scenario, seed=4, mount=ds.T_base_lidar, point_files=False)
    w.begin()
    for f in ds:
        w.write_frame(f, ds.frame_truth(f.index))
    w.finish(ds.times, ds.odometry, ds.groundtruth, ds.landmarks, "")
    return out


@pytest.fixture(scope="module")
def bench_run(folder: Path, tmp_path_factory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("bench")
    m = run_bench(open_dataset(folder, scans=False), ["dr", "ekf"], out, figures=False)
    return m, out


def _score(*args: str) -> tuple[int, dict | None, str]:
    res = runner.invoke(app, ["score", *args, "--json"])
    m = json.loads(res.stdout) if res.exit_code == 0 else None
    return res.exit_code, m, res.stderr


def _same(a, b, where: str) -> None:
    if isinstance(a, dict):
        assert set(a) == set(b), where
        for k in a:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{i}]")
    elif a is None or b is None:
        assert a is None and b is None, where
    else:
        assert abs(a - b) <= TOL, f"{where}: {a!r} != {b!r}"


@pytest.mark.slow
def test_bench_poses_scored_again_give_bench_figures(folder, bench_run, tmp_path) -> None:
    bench, out = bench_run
    poses = out / "poses"
    code, m, err = _score(
        str(folder),
        "--traj", f"dr={poses / 'dr_tum.txt'}",
        "--traj", f"ekf-jcbb={poses / 'ekf-jcbb_tum.txt'}",
        "--traj", f"ekf-kitti={poses / 'ekf-jcbb_kitti.txt'}",
        "--out", str(tmp_path / "s"),
    )  # fmt: skip
    assert code == 0, err
    assert "final_error_m" in TRAJECTORY_KEYS and "drift_t_pct_10m" in TRAJECTORY_KEYS
    for name, ref in (("dr", "dr"), ("ekf-jcbb", "ekf-jcbb"), ("ekf-kitti", "ekf-jcbb")):
        got, want = m["variants"][name], bench["variants"][ref]
        assert got["matched"] == 21 and got["unmatched_truth_frames"] == 0
        for k in [*TRAJECTORY_KEYS, "error_vs_distance"]:
            _same(got[k], want[k], f"{name}.{k}")
    assert m["variants"]["ekf-kitti"]["source"]["times"] == "frame times"
    assert m["variants"]["dr"]["runtime_s"] is None  # the other system's time is not known
    s = tmp_path / "s"
    assert (s / "fig7a_error.png").stat().st_size > 0
    assert "| ekf-kitti |" in (s / "metrics.md").read_text()
    scored, given = (tio.read_tum_trajectory(d / "dr_tum.txt") for d in (s / "poses", poses))
    assert_allclose(scored.poses, given.poses, atol=1e-12)  # the poses scored are written
    # a second run into its own folder takes --force; the file's header says it is a score run
    assert json.loads((s / "metrics.json").read_text())["command"] == "score"
    assert (s / "report.html").stat().st_size > 0
    code, _, err = _score(str(folder), "--traj", f"dr={poses / 'dr_tum.txt'}", "--out", str(s))
    assert code == 2 and "--force" in err, err
    code, _, err = _score(
        str(folder), "--traj", f"dr={poses / 'dr_tum.txt'}", "--out", str(s), "--force"
    )
    assert code == 0, err


def test_unmatched_frames_are_reported_and_left_out(folder, tmp_path) -> None:
    ds = open_dataset(folder, scans=False)
    gt = ds.groundtruth
    keep = np.r_[0:5, 8:21]  # frames 5, 6, 7 have no pose
    t = gt.times[keep] + 0.004  # within the 0.01 s tolerance
    p = tmp_path / "gap.txt"
    p.write_text(tum_text(t, gt.poses[keep]))
    m = score_trajectories(ds, {"gap": TrajectorySource(p)}, t_max_diff_s=0.01)
    v = m["variants"]["gap"]
    assert v["matched"] == 18 and v["unmatched_truth_indices"] == [5, 6, 7]
    assert v["ate_rmse_m"] == pytest.approx(0.0, abs=1e-12)  # truth against truth
    with pytest.raises(DatasetError, match=f"{p}: 0 of its stamps .* within 0.003 s"):
        score_trajectories(ds, {"gap": TrajectorySource(p)}, t_max_diff_s=0.003)


def test_match_times_is_nearest_within_the_tolerance_one_to_one() -> None:
    i, j = match_times(np.array([0.0, 0.9, 1.05, 3.0]), np.array([0.0, 1.0, 2.0, 3.02]), 0.1)
    assert i.tolist() == [0, 2, 3] and j.tolist() == [0, 1, 3]  # 1.05 is nearer 1.0 than 0.9
    i, j = match_times(np.array([1.0]), np.array([0.95, 1.02]), 0.1)  # one stamp, one frame
    assert i.tolist() == [0] and j.tolist() == [1]


def test_lidar_frame_file_scores_as_the_base_frame_file(folder, tmp_path) -> None:
    mount = se3_from_planar(0.4, -0.3, 0.7, 1.1)  # a yawed, offset LIDAR: the planar view moves
    ds = dataclasses.replace(synthetic_dataset(seed=4, n_epochs=20), mount=mount)
    gt = ds.groundtruth
    rng = np.random.default_rng(7)
    q = gt.planar + rng.normal(0.0, [0.3, 0.3, 0.02], gt.planar.shape)
    T_base = se3_from_planar(q[:, 0], q[:, 1], q[:, 2])
    (tmp_path / "base.txt").write_text(tum_text(gt.times, T_base))
    (tmp_path / "lidar.txt").write_text(tum_text(gt.times, T_base @ mount))
    base = score_trajectories(ds, {"x": TrajectorySource(tmp_path / "base.txt")})
    lidar = score_trajectories(ds, {"x": TrajectorySource(tmp_path / "lidar.txt")}, frame="lidar")
    as_base = score_trajectories(ds, {"x": TrajectorySource(tmp_path / "lidar.txt")})
    for k in TRAJECTORY_KEYS:
        _same(lidar["variants"]["x"][k], base["variants"]["x"][k], k)
    # the conversion matters: read as base poses, the LIDAR file is 0.5 m off everywhere
    assert as_base["variants"]["x"]["ate_rmse_m"] > base["variants"]["x"]["ate_rmse_m"] + 0.1
    assert lidar["variants"]["x"]["frame"] == "lidar"


def test_bags_score_as_their_tum_file_and_give_the_nees(folder, tmp_path) -> None:
    ds = open_dataset(folder, scans=False)
    gt = ds.groundtruth
    q = gt.planar + np.array([0.1, -0.05, 0.01])  # a constant error in the world frame
    T = se3_from_planar(q[:, 0], q[:, 1], q[:, 2])
    P = np.diag([0.01, 0.04, 1e-4])
    cov6 = np.zeros((len(q), 6, 6))
    cov6[:, [0, 1, 5], [0, 1, 5]] = np.diag(P)
    odo = write_bag(tmp_path / "odo", "/est", "nav_msgs/msg/Odometry", gt.times, T, covs=cov6)
    ps = write_bag(tmp_path / "ps", "/est", "geometry_msgs/msg/PoseStamped", gt.times, T)
    (tmp_path / "est.txt").write_text(tum_text(gt.times, T))
    code, m, err = _score(
        str(folder),
        "--traj", f"odo={odo}:/est",
        "--traj", f"ps={ps}:/est",
        "--traj", f"tum={tmp_path / 'est.txt'}",
        "--out", str(tmp_path / "s"),
    )  # fmt: skip
    assert code == 0, err
    v = m["variants"]
    for k in TRAJECTORY_KEYS:
        _same(v["odo"][k], v["tum"][k], k)
        _same(v["ps"][k], v["tum"][k], k)
    # e^T P^-1 e = 0.1^2/0.01 + 0.05^2/0.04 + 0.01^2/1e-4 = 1 + 0.0625 + 1 at every epoch
    assert v["odo"]["nees_mean"] == pytest.approx(2.0625, rel=1e-9)
    assert v["ps"]["nees_mean"] is None and v["odo"]["source"]["topic"] == "/est"


def test_a_map_gives_the_map_rmse(folder, tmp_path) -> None:
    ds = open_dataset(folder, scans=False)
    gt = ds.groundtruth
    (tmp_path / "t.txt").write_text(tum_text(gt.times, gt.poses))
    rocks = np.array([r.centre[:2] for r in ds.landmarks])
    rows = "".join(f"{float(x) + 0.1!r},{float(y)!r}\n" for x, y in rocks)  # every rock 0.1 m east
    (tmp_path / "map.csv").write_text("x,y\n" + rows)
    code, m, err = _score(
        str(folder),
        "--traj", f"t={tmp_path / 't.txt'}",
        "--map", f"t={tmp_path / 'map.csv'}",
        "--out", str(tmp_path / "s"),
    )  # fmt: skip
    assert code == 0, err
    v = m["variants"]["t"]
    assert v["map_rmse_m"] == pytest.approx(0.1, abs=1e-9) and v["map_assigned"] == len(rocks)


GOOD = "# t x y z qx qy qz qw\n0.0 0 0 0 0 0 0 1\n60.0 1 0 0 0 0 0 1\n120.0 2 0 0 0 0 0 1\n"
BAD_FILES = {
    "nan": (GOOD.replace("60.0 1", "60.0 nan"), "line 3: not finite"),
    "columns": (GOOD.replace("60.0 1 0 0", "60.0 1 0"), "line 3: expected 8 numbers"),
    "quaternion": (GOOD.replace("0 0 0 1\n120", "0 0 0 0.5\n120"), "line 3: quaternion norm"),
    "duplicate": (GOOD.replace("120.0", "60.0"), "line 4: time 60.0 s repeats"),
    "backwards": (GOOD.replace("120.0", "30.0"), "line 4: time 30.0 s is before"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_trajectory_files_exit_2_naming_file_and_line(folder, tmp_path, case) -> None:
    text, what = BAD_FILES[case]
    p = tmp_path / f"{case}.txt"
    p.write_text(text)
    code, _, err = _score(str(folder), "--traj", f"x={p}", "--out", str(tmp_path / "o"))
    assert code == 2 and f"{p}: {what}" in err and "Traceback" not in err, err


def test_no_overlap_in_time_exits_2(folder, tmp_path) -> None:
    p = tmp_path / "late.txt"
    p.write_text(GOOD.replace("0.0 0", "1e6 0").replace("60.0 1", "2e6 1").replace("120.0", "3e6"))
    code, _, err = _score(str(folder), "--traj", f"x={p}", "--out", str(tmp_path / "o"))
    assert code == 2 and f"{p}: 0 of its stamps" in err and "no overlap" in err, err


def test_bad_kitti_map_bag_cap_and_options_exit_2(folder, tmp_path, monkeypatch) -> None:
    ds = open_dataset(folder, scans=False)
    gt = ds.groundtruth
    good = tmp_path / "good.txt"
    good.write_text(tum_text(gt.times, gt.poses))
    o = ["--out", str(tmp_path / "o")]
    k = tmp_path / "k.txt"
    rows = kitti_poses_text(gt.poses).splitlines()
    k.write_text("\n".join(rows[:5]) + "\n")
    code, _, err = _score(str(folder), "--traj", f"k={k}", *o)
    assert code == 2 and f"{k}: KITTI poses carry no times: 5 poses for 21" in err, err
    bent = rows[2].split()
    bent[0] = "1.5"
    k.write_text("\n".join([*rows[:2], " ".join(bent), *rows[3:]]) + "\n")
    code, _, err = _score(str(folder), "--traj", f"k={k}", "--format", "kitti", *o)
    assert code == 2 and f"{k}: line 3: rotation not orthonormal" in err, err
    mp = tmp_path / "m.csv"
    mp.write_text("x,y,radius\n1,2,3\n")
    code, _, err = _score(str(folder), "--traj", f"t={good}", "--map", f"t={mp}", *o)
    assert code == 2 and f"{mp}: line 1: header x,y,radius" in err, err
    bag = write_bag(tmp_path / "bag", "/p", "geometry_msgs/msg/PoseStamped", gt.times, gt.poses)
    code, _, err = _score(str(folder), "--traj", f"b={bag}:/q", *o)
    assert code == 2 and f"{bag}: no topic '/q'" in err, err
    monkeypatch.setattr(tio, "MAX_TEXT_BYTES", 1024)
    code, _, err = _score(str(folder), "--traj", f"t={good}", *o)
    assert code == 2 and f"{good}: " in err and "over the 0 MiB cap" in err, err
    monkeypatch.undo()
    for args, what in (
        (["--traj", "noequals"], "--traj: expected NAME=FILE"),
        (["--traj", f"t={good}", "--map", f"u={mp}"], "--map: u names no --traj"),
        (["--traj", f"t={good}", "--traj", f"t={good}"], "given twice"),
        (["--traj", f"t={good}", "--frame", "camera"], "--frame: 'camera'"),
        (["--traj", f"t={good}", "--t-max-diff", "0"], "--t-max-diff"),
    ):
        code, _, err = _score(str(folder), *args, *o)
        assert code == 2 and what in err and "Traceback" not in err, (args, err)


def test_a_foreign_out_folder_is_refused_naming_its_files(folder, tmp_path) -> None:
    gt = open_dataset(folder, scans=False).groundtruth
    good = tmp_path / "good.txt"
    good.write_text(tum_text(gt.times, gt.poses))
    out = tmp_path / "theirs"
    out.mkdir()
    (out / "thesis.tex").write_text("mine")
    code, _, err = _score(str(folder), "--traj", f"t={good}", "--out", str(out))
    assert code == 2 and "thesis.tex" in err and "did not write" in err, err
    assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"]  # nothing written
    (out / "metrics.json").write_text('{"variants": {}}')  # with a results file beside it
    code, _, err = _score(str(folder), "--traj", f"t={good}", "--out", str(out), "--force")
    assert code == 2 and "thesis.tex" in err, err
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "thesis.tex"]


def test_lidar_covariance_carried_to_the_base_matches_central_differences() -> None:
    from roverslam.datasets.geometry import invert, planar_from_se3

    from roverslam.score import planar_base
    from tests.conftest import numerical_jacobian

    mount = se3_from_planar(0.4, -0.3, 0.7, 1.1)  # level: the first-order map is exact
    q_l = np.array([3.0, -2.0, 0.9])
    cov6 = np.zeros((1, 6, 6))
    P_l = np.array([[0.04, 0.01, 0.002], [0.01, 0.09, -0.001], [0.002, -0.001, 0.0004]])
    cov6[np.ix_([0], [0, 1, 5], [0, 1, 5])] = P_l
    T_l = se3_from_planar(*q_l)[None]
    tr = tio.TrajectoryFile(Path("x"), "bag", np.zeros(1), T_l, cov6, ("message 1",), "stamps")
    _, P_b = planar_base(tr, "lidar", mount)
    J = numerical_jacobian(
        lambda q: planar_from_se3(se3_from_planar(*q) @ invert(mount)), q_l, eps=1e-6
    )
    assert_allclose(P_b[0], J @ P_l @ J.T, atol=1e-10)
