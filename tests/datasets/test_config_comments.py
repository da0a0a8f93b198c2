"""Every scenario default names its source (``json_schema_extra["source"]``), and
``config dump --comments`` prints it as YAML comments that load back to the same scenario."""

from __future__ import annotations

import types
import typing
from pathlib import Path
from typing import Any

import pytest
from pydantic import BaseModel, Field
from roverslam.datasets.config import (
    Lidar,
    LidarBeam,
    Scenario,
    Soil,
    dump_commented_yaml,
    dump_yaml,
    field_source,
    load_scenario,
    load_yaml,
    scenario_from_dict,
)
from roverslam.datasets.config.base import _Model, cite
from typer.testing import CliRunner

from roverslam.cli import app

SCENARIOS = sorted((Path(__file__).resolve().parents[2] / "scenarios").glob("*.yaml"))
# Models whose fields have no default: a soil is given whole (its presets cite paper Table II
# on ``Scenario.soils``), a beam row's elevation always
REQUIRED = {(Soil, name) for name in Soil.model_fields} | {(LidarBeam, "elevation_deg")}


def _models(tp: Any) -> list[type[BaseModel]]:
    """The models named by annotation ``tp`` (``X``, ``X | None``, ``tuple[X, ...]``, ...)."""
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return [tp]
    if isinstance(tp, types.UnionType) or typing.get_origin(tp) is not None:
        return [m for a in typing.get_args(tp) for m in _models(a)]
    return []


def uncited(model: type[BaseModel], seen: set[type] | None = None) -> list[str]:
    """``Model.field`` of every field under ``model`` with a default and no source."""
    seen = set() if seen is None else seen
    if model in seen:
        return []
    seen.add(model)
    missing = []
    for name, info in model.model_fields.items():
        if (model, name) not in REQUIRED and not field_source(model, name):
            missing.append(f"{model.__name__}.{name}")
        for sub in _models(info.annotation):
            missing += uncited(sub, seen)
    return missing


def test_every_default_of_the_scenario_names_its_source() -> None:
    assert uncited(Scenario) == []


def test_the_source_check_finds_a_field_without_one() -> None:
    class Inner(_Model):
        cited: float = Field(1.0, json_schema_extra=cite("a table"))
        bare: float = 2.0

    class Outer(_Model):
        inner: Inner = Field(Inner(), json_schema_extra=cite("a section"))
        seed: int = 0

    assert sorted(uncited(Outer)) == ["Inner.bare", "Outer.seed"]
    assert field_source(Inner, "cited") == "a table" and field_source(Inner, "bare") is None


def test_known_sources() -> None:
    # paper Table I: the rover's mass m = 310 kg; Table II: the soil presets; Sec. IV: sigma_d
    assert "Table I" in field_source(Scenario.model_fields["rover"].annotation, "mass_kg")
    assert "Table II" in field_source(Scenario, "soils")
    assert "Sec. IV" in field_source(Scenario.model_fields["sensors"].annotation, "lidar")
    text = dump_commented_yaml(Scenario())
    assert "  mass_kg: 310.0  # paper Table I" in text
    assert "    sigma_d_m: 0.03  # paper Sec. IV" in text


def _same_scenario(text: str, scenario: Scenario) -> None:
    assert scenario_from_dict(load_yaml(text, "dump")) == scenario
    assert load_yaml(text, "dump") == load_yaml(dump_yaml(scenario), "plain dump")


def test_the_commented_dump_loads_back_to_the_papers_scenario() -> None:
    text = dump_commented_yaml(Scenario())
    _same_scenario(text, Scenario())
    lines = [line for line in text.splitlines() if not line.startswith("#")]
    # every field's line carries its source but the soils' (cited on their section)
    bare = [line for line in lines if "#" not in line]
    assert bare and all(line.startswith("  ") and not line.startswith("     ") for line in bare)
    assert len(bare) == 3 + 3 * len(Soil.model_fields)  # the three presets' names and fields


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.name for p in SCENARIOS])
def test_the_commented_dump_of_each_scenario_file_loads_back(path: Path) -> None:
    scenario = load_scenario(path)
    _same_scenario(dump_commented_yaml(scenario), scenario)


def test_blocks_beams_odd_names_and_via_points_load_back() -> None:
    beams = tuple(LidarBeam(elevation_deg=e, azimuth_offset_deg=1.5) for e in (-15.0, 0.0, 15.0))
    scenario = Scenario(
        name="a: scenario # with YAML's own characters",
        soils={"my soil": Soil(**(Scenario().soil.model_dump() | {"c_Pa": 300.0}))},
        site=Scenario().site.model_copy(update={"soil": "my soil"}),
        sensors=Scenario().sensors.model_copy(
            update={"lidar": Lidar(beams=beams, columns=360, rotation_hz=10.0)}
        ),
        mission=Scenario().mission.model_copy(update={"via_m": ((10.0, 20.0), (30.0, 40.0))}),
    )
    scenario = scenario_from_dict(scenario.model_dump(mode="python"))
    text = dump_commented_yaml(scenario)
    _same_scenario(text, scenario)
    assert "# unset: the preset's value" in text  # the beams' note above their block


def test_config_dump_comments_in_process() -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["config", "dump", "--comments"])
    assert res.exit_code == 0, res.output
    assert res.stdout == dump_commented_yaml(Scenario())
    plain = runner.invoke(app, ["config", "dump"])
    assert plain.exit_code == 0 and plain.stdout == dump_yaml(Scenario())
    assert "#" not in plain.stdout
