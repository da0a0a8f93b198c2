"""Scenario YAML read strictly and checked for what would break a run, each refusal naming the
file and the line or the field (datasets/config/)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from roverslam.datasets.config import (
    SOIL_PRESETS,
    Scenario,
    dump_yaml,
    load_scenario,
    scenario_from_dict,
)
from roverslam.datasets.errors import ConfigError, DatasetError
from roverslam.datasets.loaders import _read_scenario

# 9 levels of 9 aliases: 9^9 (387 M) values once expanded, 440 bytes on disk
BOMB = "seed: &a9 [" + ", ".join(["*a8"] * 9) + "]\n"
BOMB = (
    "".join(
        f"l{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 9) + "]\n" if k else 'l0: &a0 ["lol"]\n'
        for k in range(9)
    )
    + BOMB
)


def _load(tmp_path: Path, text: str | bytes) -> Scenario:
    path = tmp_path / "s.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return load_scenario(path)


def _refusal(tmp_path: Path, text: str | bytes) -> str:
    with pytest.raises(ConfigError) as info:
        _load(tmp_path, text)
    return str(info.value)


# --- the YAML --------------------------------------------------------------------------------


def test_an_alias_bomb_is_refused_at_once_without_its_expansion(tmp_path: Path) -> None:
    assert len(BOMB) < 600
    import tracemalloc

    tracemalloc.start()
    try:
        msg = _refusal(tmp_path, BOMB)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 50e6  # refused before expanding: 1.6 GB before
    assert "expands to more than 100,000 values" in msg and "line " in msg
    assert len(msg) < 300 and "lol" not in msg


def test_a_datasets_scenario_yaml_takes_the_same_path(tmp_path: Path) -> None:
    (tmp_path / "scenario.yaml").write_text(BOMB)
    with pytest.raises(DatasetError, match="expands to more than"):
        _read_scenario(tmp_path / "scenario.yaml")
    (tmp_path / "scenario.yaml").write_text("")
    with pytest.raises(DatasetError, match="empty"):
        _read_scenario(tmp_path / "scenario.yaml")


@pytest.mark.slow
def test_a_self_referring_alias_and_deep_nesting_are_refused(tmp_path: Path) -> None:
    assert "refers to its own anchor" in _refusal(tmp_path, "seed: &a [*a]\n")
    assert "nested" in _refusal(tmp_path, "seed: " + "[" * 50 + "]" * 50 + "\n")
    assert "nested" in _refusal(tmp_path, "seed: " + "[" * 5000 + "]" * 5000 + "\n")


@pytest.mark.parametrize("text", ["", "\n\n", "# only a comment\n"])
def test_an_empty_file_is_refused_not_read_as_the_paper(tmp_path: Path, text: str) -> None:
    msg = _refusal(tmp_path, text)
    assert "s.yaml: empty" in msg and "{}" in msg
    assert "null" in _refusal(tmp_path, "~\n")
    assert _load(tmp_path, "{}\n") == Scenario()  # the explicit empty mapping is the paper's


def test_a_key_given_twice_is_refused_naming_key_and_lines(tmp_path: Path) -> None:
    msg = _refusal(tmp_path, "seed: 1\nrover:\n  mass_kg: 300\n  mass_kg: 400\n")
    assert msg == f"{tmp_path / 's.yaml'}: line 4: duplicate key 'mass_kg' (first on line 3)"
    # a merge key's fields may be overridden, as YAML defines
    text = "rover:\n  <<: {mass_kg: 300, track_m: 1.0}\n  mass_kg: 250\n"
    assert _load(tmp_path, text).rover.mass_kg == 250


def test_a_non_utf8_file_names_the_line(tmp_path: Path) -> None:
    msg = _refusal(tmp_path, b"name: ok\nseed: 1\nrover: \xe9\n")
    assert "s.yaml: line 3: not UTF-8 text (byte 0xe9" in msg


def test_a_file_that_is_not_regular_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not a regular file"):
        load_scenario("/dev/zero")
    with pytest.raises(ConfigError, match="is a folder"):
        load_scenario(tmp_path)


def test_messages_never_echo_a_long_value(tmp_path: Path) -> None:
    msg = _refusal(tmp_path, "name: " + "x" * 10_000 + "\nseed: " + "y" * 10_000 + "\n")
    assert "seed" in msg and len(msg) < 400


# --- the semantic checks ---------------------------------------------------------------------


def _field_refusal(data: dict) -> str:
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data, "s.yaml")
    return str(info.value)


@pytest.mark.parametrize(
    ("mission", "field"),
    [
        ({"target_m": [1e5, 1e5]}, "mission.target_m: (100000, 100000) m is off the site"),
        ({"start_m": [-151.0, 0.0]}, "mission.start_m: (-151, 0) m is off the site"),
        ({"via_m": [[10.0, 10.0], [0.0, 400.0]]}, "mission.via_m.1: (0, 400) m is off the site"),
    ],
)
def test_mission_points_must_lie_on_the_site(mission: dict, field: str) -> None:
    msg = _field_refusal({"mission": mission})
    assert msg.startswith(f"s.yaml: {field}") and "x -150 to 250 m, y -25 to 375 m" in msg


@pytest.mark.parametrize(
    ("data", "start", "figure"),
    [
        ({"sensors": {"lidar": {"period_s": 1e-6}}}, "sensors.lidar.period_s: 1e-06 s", "6e+10"),
        ({"dynamics": {"dt_s": 1e-9}}, "dynamics.dt_s: 1e-09 s", "60,000,000,000,000"),
        ({"sensors": {"odometry": {"period_s": 1e-4}}}, "sensors.odometry.period_s", "600,000,000"),
    ],
)
def test_periods_giving_unbounded_samples_are_refused_with_the_figure(
    data: dict, start: str, figure: str
) -> None:
    msg = _field_refusal(data)
    assert msg.startswith(f"s.yaml: {start}") and figure.replace("6e+10", "") in msg
    assert "dynamics.max_time_s 60000 s" in msg and "the limit is" in msg


def test_the_planner_grid_is_bounded() -> None:
    msg = _field_refusal({"dynamics": {"planner_resolution_m": 0.001}})
    assert msg.startswith("s.yaml: dynamics.planner_resolution_m: 0.001 m")
    assert "planner grid" in msg and "limit is 4 GiB" in msg


def test_rocks_that_cannot_fit_are_refused_saying_how_many_fit(small_scenario: Scenario) -> None:
    data = small_scenario.model_dump()
    data["site"]["rocks"]["count"] = 8000  # 4,202 (fewer than asked) silently before
    msg = _field_refusal(data)
    assert msg.startswith("s.yaml: site.rocks.count: 8,000 rocks")
    assert "jams at 54.7%" in msg and "at most about" in msg
    data["site"]["rocks"]["count"] = 1000  # fits
    assert scenario_from_dict(data).site.rocks.count == 1000


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"rover": {"mass_kg": 1e300}}, "rover.mass_kg: Input should be less than or equal to"),
        ({"rover": {"mass_kg": True}}, "rover.mass_kg: expected a number, got a boolean"),
        ({"site": {"rocks": {"count": True}}}, "site.rocks.count: expected a number"),
        ({"site": {"extent_m": [0, 10, True, 20]}}, "site.extent_m: expected a number"),
        ({"soils": {"cloddy": {"k_phi": 1e300}}}, "soils.cloddy.k_phi: Input should be less"),
        ({"soils": {"drift": {"rho_kg_m3": 1e6}}}, "soils.drift.rho_kg_m3: Input should be less"),
    ],
)
def test_numbers_are_strict_and_physical(data: dict, field: str) -> None:
    assert _field_refusal(data).startswith(f"s.yaml: {field}")


def test_booleans_stay_booleans() -> None:
    sc = scenario_from_dict({"sensors": {"lidar": {"dropout": False}}})
    assert sc.sensors.lidar.dropout is False


def test_an_unknown_lidar_preset_is_refused_at_check_time_listing_the_presets() -> None:
    msg = _field_refusal({"sensors": {"lidar": {"preset": "VLP-17"}}})
    assert msg.startswith("s.yaml: sensors.lidar.preset: unknown LIDAR preset 'VLP-17' (known: ")
    assert "VLP-16" in msg and "OS1-128" in msg


def test_user_soils_extend_the_presets() -> None:
    sand = dict(SOIL_PRESETS["drift"].model_dump(), c_Pa=50.0)
    sc = scenario_from_dict({"soils": {"sand": sand}, "site": {"soil": "sand"}})
    assert set(sc.soils) == {"cloddy", "mixed", "drift", "sand"}
    assert sc.soils["cloddy"] == SOIL_PRESETS["cloddy"] and sc.soil.c_Pa == 50.0


def test_one_field_of_a_preset_can_be_overridden() -> None:
    sc = scenario_from_dict({"soils": {"cloddy": {"c_Pa": 200}}})
    assert sc.soils["cloddy"] == SOIL_PRESETS["cloddy"].model_copy(update={"c_Pa": 200.0})
    assert sc.soils["drift"] == SOIL_PRESETS["drift"]
    msg = _field_refusal({"soils": {"cloddy": {"c_pa": 200}}})
    assert msg == "s.yaml: soils.cloddy.c_pa: unknown field (misspelled key?) (did you mean c_Pa?)"


def test_the_paper_scenario_round_trips_unchanged() -> None:
    text = dump_yaml(Scenario())
    sc = scenario_from_dict(yaml.safe_load(text))
    assert sc == Scenario() and dump_yaml(sc) == text and sc.digest() == Scenario().digest()
