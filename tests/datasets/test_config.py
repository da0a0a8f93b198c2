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
from roverslam.datasets.errors import ConfigError


def test_defaults_are_the_papers_scenario() -> None:
    sc = Scenario()
    # Paper Table I
    r = sc.rover
    assert (r.mass_kg, r.p_gr_Pa, r.wheel_radius_m, r.wheel_width_m) == (310, 14600, 0.1425, 0.12)
    assert (r.wheelbase_m, r.track_m, r.v_max_m_per_h, r.v_c_m_per_h) == (1.35, 1.2, 100, 40)
    assert r.n_wheels == 6 and sc.planet.gravity_m_s2 == 3.71
    # Paper Table II
    assert SOIL_PRESETS["cloddy"].c_Pa == 170 and SOIL_PRESETS["drift"].phi_deg == 26.4
    assert SOIL_PRESETS["mixed"].rho_kg_m3 == 1350 and SOIL_PRESETS["mixed"].phi_deg == 33.1
    assert {s.k_phi for s in SOIL_PRESETS.values()} == {820000}
    # Paper Sec. III and IV
    assert sc.mission.target_m == (100.0, 350.0) and sc.mission.v0_m_per_h == 38
    assert sc.sensors.odometry.sigma_d_m == 0.03 and sc.sensors.imu.sigma_yaw_deg == 0.8
    lid = sc.sensors.lidar
    assert (lid.sigma_r_m, lid.sigma_beta_deg, lid.max_range_m, lid.period_s) == (0.02, 0.3, 80, 60)
    ic = sc.initial_covariance
    assert (ic.sigma_x_m, ic.sigma_y_m, ic.sigma_yaw_deg) == (5.0, 5.0, 0.001)
    x0, x1, y0, y1 = sc.site.extent_m
    assert (x1 - x0, y1 - y0) == (400.0, 400.0) and sc.site.resolution_m <= 0.5


def test_round_trip_dump_load_equal(tmp_path: Path) -> None:
    sc = Scenario.model_validate({"site": {"slope_deg": 12.5, "soil": "drift"}, "seed": 9})
    path = tmp_path / "s.yaml"
    path.write_text(dump_yaml(sc))
    back = load_scenario(path)
    assert back == sc and back.digest() == sc.digest()
    assert dump_yaml(back) == dump_yaml(sc)


def test_digest_changes_with_content() -> None:
    assert Scenario().digest() != Scenario(seed=1).digest()


@pytest.mark.parametrize(
    ("data", "field", "reason"),
    [
        ({"rover": {"mas_kg": 300}}, "rover.mas_kg", "unknown field"),
        ({"rover": {"mass_kg": -310}}, "rover.mass_kg", "greater than 0"),
        ({"site": {"slope_deg": 95}}, "site.slope_deg", "less than 60"),
        ({"site": {"soil": "sand"}}, "site.soil", "unknown soil 'sand'"),
        ({"sensors": {"lidar": {"min_range_m": 90}}}, "sensors.lidar", "below max_range_m"),
        ({"rover": {"v_c_m_per_h": 200}}, "rover", "must not exceed v_max"),
    ],
)
def test_bad_input_names_the_field(data: dict, field: str, reason: str) -> None:
    with pytest.raises(ConfigError) as info:
        scenario_from_dict(data, "bad.yaml")
    msg = str(info.value)
    assert msg.startswith("bad.yaml: ") and field in msg and reason in msg


def test_custom_soil_can_be_added() -> None:
    soil = dict(SOIL_PRESETS["drift"].model_dump(), c_Pa=100.0)
    sc = scenario_from_dict({"soils": {"mine": soil}, "site": {"soil": "mine"}})
    assert sc.soil.c_Pa == 100.0


def test_unreadable_and_invalid_yaml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_scenario(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("site: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_scenario(bad)
    bad.write_text(yaml.safe_dump([1, 2]))
    with pytest.raises(ConfigError, match="must be a mapping"):
        load_scenario(bad)
