"""Sensor models: presets against their published tables, config overrides, the mount."""

from __future__ import annotations

import numpy as np
import pytest
from roverslam.datasets.config import Scenario, scenario_from_dict
from roverslam.datasets.errors import ConfigError
from roverslam.perception.lidar import (
    PRESETS,
    lidar_model,
    mount_from_config,
    ray_directions,
    ray_times,
)


def test_presets_match_their_published_beam_tables() -> None:
    # Velodyne VLP-16 manual: 16 beams, -15..+15 deg in 2 deg steps, fired 2.304 us apart
    vlp = PRESETS["VLP-16"]
    np.testing.assert_allclose(np.degrees(vlp.elevation_rad), np.arange(-15, 16, 2), atol=1e-9)
    assert vlp.beam_time_s.max() == pytest.approx(15 * 2.304e-6)
    # Velodyne HDL-32E manual: -30.67..+10.67 deg in 1.33 deg steps
    hdl = PRESETS["HDL-32E"]
    np.testing.assert_allclose(np.diff(np.degrees(hdl.elevation_rad)), 1.333, atol=0.01)
    # Ouster OS1 Rev 7: 45 deg uniform vertical field of view
    for name, n in (("OS1-64", 64), ("OS1-128", 128)):
        el = np.degrees(PRESETS[name].elevation_rad)
        assert len(el) == n and el[0] == pytest.approx(-22.5) and el[-1] == pytest.approx(22.5)
    # the paper's sensor (Sec. IV): 80 m, sigma_r 2 cm, lowest ground beam reaches 80 m at 1.8 m
    paper = PRESETS["paper"]
    assert paper.max_range_m == 80.0 and paper.sigma_r_m == 0.02
    below = paper.elevation_rad[paper.elevation_rad < np.radians(-1.1)]
    assert 1.8 / np.tan(-below.max()) == pytest.approx(80.0, rel=1e-6)
    assert all(m.source for m in PRESETS.values())


def test_ray_tables_are_column_major_unit_vectors() -> None:
    m = PRESETS["VLP-16"]
    d = ray_directions(m)
    assert d.shape == (m.n_rays, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-6)
    t = ray_times(m)
    assert t[m.n_beams] == pytest.approx(m.sweep_s / m.columns)  # column 1, beam 0


def test_config_overrides_and_custom_beams() -> None:
    sc = scenario_from_dict(
        {
            "sensors": {
                "lidar": {
                    "preset": "VLP-16",
                    "max_range_m": 60.0,
                    "sigma_r_m": 0.05,
                    "range_noise": False,
                    "columns": 900,
                }
            }
        }
    )
    m = lidar_model(sc.sensors.lidar)
    assert (m.n_beams, m.columns, m.max_range_m, m.sigma_r_m) == (16, 900, 60.0, 0.05)
    assert not m.range_noise and m.dropout
    sc = scenario_from_dict(
        {
            "sensors": {
                "lidar": {
                    "beams": [
                        {"elevation_deg": 5.0},
                        {"elevation_deg": -5.0, "azimuth_offset_deg": 1.5},
                    ],
                    "columns": 10,
                    "rotation_hz": 5.0,
                }
            }
        }
    )
    m = lidar_model(sc.sensors.lidar)
    np.testing.assert_allclose(np.degrees(m.elevation_rad), [-5.0, 5.0])
    np.testing.assert_allclose(np.degrees(m.azimuth_offset_rad), [1.5, 0.0])
    assert m.sweep_s == pytest.approx(0.2)


def test_unknown_preset_is_a_config_error_naming_the_field() -> None:
    with pytest.raises(ConfigError, match="sensors.lidar.preset"):
        scenario_from_dict({"sensors": {"lidar": {"preset": "VLP-32"}}})  # at check time
    with pytest.raises(ConfigError, match="beams"):
        scenario_from_dict({"sensors": {"lidar": {"beams": []}}})


def test_mount_is_the_mast_height_by_default_plus_the_offset() -> None:
    expected = np.eye(4)
    expected[2, 3] = 1.8  # Rover.lidar_height_m
    np.testing.assert_allclose(mount_from_config(Scenario()), expected)
    sc = scenario_from_dict(
        {"sensors": {"lidar": {"mount_xyz_m": [0.2, 0.0, 0.1], "mount_rpy_deg": [0.0, 0.0, 90.0]}}}
    )
    T = mount_from_config(sc)
    np.testing.assert_allclose(T[:3, 3], [0.2, 0.0, 1.9])
    np.testing.assert_allclose(T[:3, 0], [0.0, 1.0, 0.0], atol=1e-12)
