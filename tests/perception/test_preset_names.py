"""Preset names in any case: the lookup, the scenario's stored name, and the one list of names."""

from __future__ import annotations

import pytest
from roverslam.datasets.card import dataset_card
from roverslam.datasets.config import LIDAR_PRESET_NAMES, scenario_from_dict
from roverslam.datasets.errors import ConfigError
from roverslam.perception.lidar import PRESETS, lidar_model, preset


def test_the_config_knows_the_preset_names_of_perception() -> None:
    assert LIDAR_PRESET_NAMES == tuple(PRESETS)


@pytest.mark.parametrize("name", list(PRESETS))
def test_every_preset_is_found_in_any_case(name: str) -> None:
    for typed in (name, name.lower(), name.upper(), name.swapcase()):
        assert preset(typed) is PRESETS[name] and preset(typed).name == name
        sc = scenario_from_dict({"sensors": {"lidar": {"preset": typed}}})
        assert sc.sensors.lidar.preset == name and lidar_model(sc.sensors.lidar).name == name


def test_an_unknown_name_still_lists_the_presets() -> None:
    with pytest.raises(ConfigError, match=r"unknown LIDAR 'os2-128' \(known: paper, .*OS1-128"):
        preset("os2-128")


def test_the_dataset_card_and_scenario_yaml_show_the_canonical_name() -> None:
    sc = scenario_from_dict(
        {"sensors": {"lidar": {"preset": "hdl-64e"}}, "site": {"soil": "MIXED"}}
    )
    keys = "frames duration_s path_length_m points_per_scan_mean points_per_scan_min rocks"
    keys += " extracted_observations ideal_observations odometry_samples"
    figures = dict.fromkeys(keys.split(), 0)
    card = dataset_card(sc, 0, figures)
    assert "`HDL-64E` beams" in card and "mixed soil" in card
    assert "hdl-64e" not in card and "MIXED" not in card
    assert "preset: HDL-64E" in sc.to_yaml() and "soil: mixed" in sc.to_yaml()
