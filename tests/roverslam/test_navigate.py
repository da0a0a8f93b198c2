"""The closed loop: on the known map with the true pose it ends where the open-loop traverse
ends; on the perceived map and an estimated pose it arrives without collision, and reads no
truth (the scramble test); its truth-side metrics are in range, its files are written, and the
modes without a step interface exit 2."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from roverslam.datasets.config import Scenario
from roverslam.datasets.errors import ConfigError
from roverslam.datasets.records import Landmark
from roverslam.sim.terrain import build_site
from roverslam.sim.traverse import simulate_traverse
from typer.testing import CliRunner

from roverslam.cli import app
from roverslam.navigate import (
    REPLAN_MIN_GAIN_M,
    check_modes,
    navigate,
    replan_reason,
)
from tests.roverslam.conftest import tiny_scenario

runner = CliRunner()
TINY = tiny_scenario("tiny", seed=3)
ATOL_M = 0.01  # [m] the closed loop's arrival against the open-loop traverse's


@pytest.fixture(scope="module")
def tiny() -> Scenario:
    return Scenario.model_validate(TINY)


@pytest.fixture(scope="module")
def runs(tiny: Scenario):
    site = build_site(tiny)
    return simulate_traverse(tiny, site), navigate(tiny, site=site)


def test_known_map_and_true_pose_end_where_the_traverse_ends(runs) -> None:
    trav, nav = runs
    open_loop = np.array(trav.summary["final_position_m"])
    closed = np.array(nav.metrics["final_position_m"])
    assert np.hypot(*(closed - open_loop)) <= ATOL_M
    assert len(nav.cycles) > 5  # really replanned epoch after epoch
    assert nav.cycles[0].reason == "start" and nav.metrics["replans"] == 0


def test_metrics_keys_and_ranges(tiny: Scenario, runs) -> None:
    trav, nav = runs
    m = nav.metrics
    assert m["mode"] == {"map": "known", "pose": "truth"}
    assert m["success"] is True and m["collision"] is False and m["arrived"] is True
    assert m["success_radius_m"] == 1.0
    assert 0.0 <= m["arrival_error_m"] <= 0.5  # guidance stops within 0.15-0.5 m
    target = np.array(tiny.mission.target_m)
    assert m["arrival_error_m"] == pytest.approx(
        np.hypot(*(trav.truth.positions_xyz[-1, :2] - target))
    )
    assert m["min_clearance_m"] == min(m["min_rock_clearance_m"], m["min_body_clearance_m"])
    assert 0.0 < m["min_body_clearance_m"] <= m["belly_height_m"] + 0.2
    # the clearance to the meshes' enclosing circles is at most the one to the nominal radii
    assert 0.0 < m["min_rock_clearance_m"] <= trav.summary["min_clearance_m"] + 1e-9
    assert m["path_length_m"] == pytest.approx(trav.summary["path_length_m"])
    assert 0.9 < m["path_length_ratio"] < 1.2  # corners cut by pure pursuit: below 1 is fine
    assert 0.0 < m["spl"] <= 1.0
    assert m["spl"] == pytest.approx(
        m["optimal_path_length_m"] / max(m["path_length_m"], m["optimal_path_length_m"])
    )
    v_max_m_per_h = tiny.rover.v_max_m_per_h
    assert 0.0 < m["drive_rate_m_per_h"] <= v_max_m_per_h
    assert m["sim_time_s"] <= m["time_budget_s"] and m["within_time_budget"]
    period = tiny.sensors.lidar.period_s
    assert m["cycles"] == math.ceil(m["sim_time_s"] / period)  # one per epoch from t = 0
    assert 0.0 <= m["planning_time_s_median"] <= m["planning_time_s_max"]
    assert m["plan_failures"] == 0


def test_a_via_point_survives_the_replanning(tiny: Scenario) -> None:
    """The stops left after each epoch are replanned through: the loop still drives the
    open-loop route through the via point."""
    mission = tiny.mission.model_copy(update={"via_m": ((12.0, 4.0),)})
    sc = tiny.model_copy(update={"mission": mission})
    site = build_site(sc)
    trav, nav = simulate_traverse(sc, site), navigate(sc, site=site)
    xy = nav.traverse.truth.positions_xyz[:, :2]
    assert np.hypot(*(xy - (12.0, 4.0)).T).min() < 1.0
    closed, open_loop = np.array(nav.metrics["final_position_m"]), trav.summary["final_position_m"]
    assert np.hypot(*(closed - open_loop)) <= ATOL_M


def test_replan_reason() -> None:
    assert replan_reason(True, 0.0, 50.0, 60.0) == "blocked"
    assert replan_reason(False, 6.0, 50.0, 50.0) == "off-path"
    assert replan_reason(False, 0.5, 50.0, 49.0) is None  # 2 % shorter: keep driving
    assert replan_reason(False, 0.5, 50.0, 40.0) == "shorter"
    assert replan_reason(False, 0.5, 8.0, 8.0 - 0.9 * REPLAN_MIN_GAIN_M) is None


@pytest.mark.parametrize(
    ("map_", "pose", "named"),
    [
        ("nowhere", "truth", "--map nowhere: unknown"),
        ("perceived", "lm", "--pose lm: LM is a batch smoother"),
        ("known", "isam2-oracle", "--pose isam2-oracle: the oracle association reads the truth"),
        ("known", "kiss-icp", "--pose kiss-icp: the kiss variants have no incremental step"),
        ("known", "ekf-lo", "--pose ekf-lo: the LIDAR-odometry EKFs need a KISS-ICP stream"),
        ("known", "ekf-oracle", "--pose ekf-oracle: the oracle association reads the truth"),
        ("known", "nothing", "unknown variant 'nothing'"),
    ],
)
def test_modes_without_a_step_interface_are_config_errors(map_: str, pose: str, named: str) -> None:
    with pytest.raises(ConfigError, match=named):
        check_modes(map_, pose)


def test_the_modes_that_run() -> None:
    for pose in ("truth", "dr", "ekf", "ekf-all-fej", "ekf-slip-nn", "isam2", "isam2-dogleg-nn"):
        check_modes("perceived", pose)


# the tiny site with the paper's LIDAR (dense near the rover, where the hazard map is made),
# a scan every 120 s: the perceived map sees the rock placed on the straight line
PERCEIVED = tiny_scenario("tiny-perceived", seed=3) | {
    "sensors": {"lidar": {"preset": "paper", "period_s": 120.0, "max_range_m": 40.0}}
}


def _scrambled(site):
    """The site with its rock list (the truth stream: ids, centres, radii) scrambled; the
    meshes the LIDAR sees and the terrain unchanged."""
    rng = np.random.default_rng(0)
    rocks = [
        Landmark(id=r.id, centre=r.centre + rng.normal(0.0, 3.0, 3), radius=2.0 * r.radius)
        for r in site.rocks
    ]
    rocks = [rocks[k] for k in rng.permutation(len(rocks))]
    return type(site)(site.terrain, site.heightfield, tuple(rocks), site.rock_mesh,
                      site.soil_map, site.extent)  # fmt: skip


@pytest.fixture(scope="module")
def perceived():
    sc = Scenario.model_validate(PERCEIVED)
    site = build_site(sc)
    nav = navigate(sc, site=site, map="perceived", pose="ekf-all-fej", figure=False)
    return sc, site, nav


@pytest.mark.slow
def test_the_perceived_map_and_the_ekf_pose_arrive_without_collision(perceived) -> None:
    sc, _, nav = perceived
    m = nav.metrics
    assert m["mode"] == {"map": "perceived", "pose": "ekf-all-fej-jcbb"}
    assert m["success"] and not m["collision"] and m["arrived"]
    assert m["min_rock_clearance_m"] > 0.5  # the hazards grown by the planner's margin
    assert m["arrival_error_m"] <= 0.5 and m["path_length_ratio"] <= 1.25
    # the estimator's own figures on the driven trajectory, and guidance steered on them
    assert 0.0 < m["estimate_final_error_m"] < 0.5 and m["estimate_nees_mean"] > 0.0
    truth = nav.traverse.truth
    gaps = [
        np.hypot(c.pose_xy_yaw[0] - np.interp(c.t_s, truth.times, truth.positions_xyz[:, 0]),
                 c.pose_xy_yaw[1] - np.interp(c.t_s, truth.times, truth.positions_xyz[:, 1]))
        for c in nav.cycles[1:]
    ]  # fmt: skip
    assert max(gaps) > 0.0  # the cycles' pose is the estimate, not the truth
    g = nav.hazard_map
    assert g.known.any() and g.hazard().any()  # the rock on the line, among others
    assert len(nav.traverse.odometry) >= len(nav.cycles)  # the stream the EKF read


@pytest.mark.slow
def test_the_loop_reads_no_truth_scrambled_rocks_give_the_same_drive(perceived) -> None:
    sc, site, nav = perceived
    again = navigate(sc, site=_scrambled(site), map="perceived", pose="ekf-all-fej", figure=False)
    assert len(again.cycles) == len(nav.cycles)
    for a, b in zip(nav.cycles, again.cycles, strict=True):
        assert a.pose_xy_yaw == b.pose_xy_yaw and a.reason == b.reason
        np.testing.assert_array_equal(a.plan, b.plan)
    np.testing.assert_array_equal(again.traverse.truth.poses, nav.traverse.truth.poses)
    # ... while the scoring, which reads the rocks, sees the scrambled ones
    assert again.metrics["min_rock_clearance_m"] != nav.metrics["min_rock_clearance_m"]


@pytest.fixture(scope="module")
def tiny_yaml(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("nav") / "tiny.yaml"
    path.write_text(yaml.safe_dump(json.loads(json.dumps(TINY))))
    return path


def test_the_command_writes_metrics_cycles_and_the_figure(
    tiny_yaml: Path, tmp_path: Path, runs
) -> None:
    out = tmp_path / "nav"
    res = runner.invoke(app, ["navigate", str(tiny_yaml), "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    printed = json.loads(res.stdout)
    written = json.loads((out / "metrics.json").read_text())
    assert printed["final_position_m"] == runs[1].metrics["final_position_m"]
    assert written["spl"] == printed["spl"]
    rows = (out / "cycles.csv").read_text().splitlines()
    assert rows[0].startswith("t_s,") and len(rows) == 1 + printed["cycles"]
    assert (out / "navigate.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = runner.invoke(app, ["navigate", str(tiny_yaml), "--out", str(out), "--no-figure"])
    assert again.exit_code == 2 and "--force" in again.output  # an earlier run is kept


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["--pose", "lm"], "--pose lm: LM is a batch smoother"),
        (["--map", "hazard"], "--map hazard: unknown"),
    ],
)
def test_a_bad_map_or_pose_exits_2_naming_it(
    tiny_yaml: Path, tmp_path: Path, args: list[str], named: str
) -> None:
    out = tmp_path / "nav"
    res = runner.invoke(app, ["navigate", str(tiny_yaml), "--out", str(out), *args])
    assert res.exit_code == 2, res.output
    assert named in res.output and "Traceback" not in res.output
    assert not out.exists()  # refused before any work or any folder


def test_a_foreign_folder_is_refused(tiny_yaml: Path, tmp_path: Path) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("not roverslam's")
    res = runner.invoke(app, ["navigate", str(tiny_yaml), "--out", str(out), "--force"])
    assert res.exit_code == 2
    assert (out / "notes.txt").read_text() == "not roverslam's"


def test_the_command_runs_an_estimated_pose(tiny_yaml: Path, tmp_path: Path) -> None:
    out = tmp_path / "nav-dr"
    args = ["navigate", str(tiny_yaml), "--out", str(out), "--pose", "dr", "--no-figure"]
    res = runner.invoke(app, [*args, "--json"])
    assert res.exit_code == 0, res.output
    m = json.loads(res.stdout)
    assert m["mode"] == {"map": "known", "pose": "dr"} and "estimate_final_error_m" in m
    assert json.loads((out / "metrics.json").read_text())["spl"] == m["spl"]


@pytest.mark.slow
def test_the_command_runs_the_isam2_pose_to_the_end(tmp_path: Path) -> None:
    """``--pose isam2`` (roverslam/navigate_graph.py): the graph stepped once per epoch steers
    the rover to the target, and its online estimate is scored like the EKF's."""
    out = tmp_path / "nav-isam2"
    tiny = Path(__file__).resolve().parents[2] / "scenarios" / "tiny.yaml"
    args = ["navigate", str(tiny), "--out", str(out), "--pose", "isam2", "--no-figure"]
    res = runner.invoke(app, [*args, "--json"])
    assert res.exit_code == 0, res.output
    m = json.loads(res.stdout)
    assert m["mode"] == {"map": "known", "pose": "isam2-jcbb"} and m["arrived"]
    assert 0.0 < m["estimate_final_error_m"] < 1.0 and m["estimate_nees_mean"] > 0.0
    assert (out / "poses" / "isam2-jcbb_cov.csv").is_file()


@pytest.mark.slow
def test_the_perceived_run_writes_its_hazard_map_figure(perceived, tmp_path: Path) -> None:
    from roverslam.navigate_io import write_navigation

    sc, site, nav = perceived
    files = write_navigation(nav, sc, site, tmp_path, figure=True)
    assert files["figure"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = files["cycles"].read_text().splitlines()
    assert len(rows) == 1 + len(nav.cycles)
