"""The closed loop, known map and true pose: it ends where the open-loop traverse ends, its
truth-side metrics are in range, its files are written, and the modes of later steps exit 2."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from roverslam.datasets.config import Scenario
from roverslam.datasets.errors import ConfigError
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
        ("perceived", "truth", "--map perceived: not yet available; it comes with step 2"),
        ("nowhere", "truth", "--map nowhere: unknown"),
        ("known", "ekf", "--pose ekf: not yet available"),
    ],
)
def test_modes_of_later_steps_are_config_errors(map_: str, pose: str, named: str) -> None:
    with pytest.raises(ConfigError, match=named):
        check_modes(map_, pose)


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
        (["--map", "perceived"], "--map perceived"),
        (["--pose", "ekf-all-fej"], "--pose ekf-all-fej"),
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
