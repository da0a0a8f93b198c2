"""The whole scenario, its sample limits, and reading it: validation errors one line per
field, ``scenario_from_dict`` and ``load_scenario``."""

from __future__ import annotations

import difflib
import hashlib
import types
import typing
from pathlib import Path
from typing import Any

from pydantic import BaseModel, Field, ValidationError, model_validator

from ..errors import ConfigError
from .base import (
    _REPR,
    OURS,
    PAPER_SEC_III,
    PAPER_SEC_IV,
    PAPER_TABLE_I,
    PAPER_TABLE_II,
    _Model,
    canonical_name,
    cite,
)
from .checks import run_refusal
from .estimation import Estimation, InitialCovariance
from .rover import Dynamics, Mission, Rover
from .sensors import Sensors
from .site import SOIL_PRESETS, Planet, SiteConfig, Soil
from .yaml_io import dump_yaml, read_yaml_file

# Samples a traverse may take over ``dynamics.max_time_s``: each is a Python-level step (the
# integration) or a record kept in memory and on disk (scans, odometry). Past these a run
# would not finish (the paper's traverse: 60,000 steps, 1,000 scans, 1,000 odometry samples).
MAX_DYNAMICS_STEPS = 10_000_000
MAX_SCANS = 100_000
MAX_ODOMETRY_SAMPLES = 10_000_000


def _count(n: float) -> str:
    return f"{n:,.0f}" if n < 1e15 else f"{n:.3g}"


class Scenario(_Model):
    """A whole scenario. ``Scenario()`` is the seed paper's."""

    name: str = Field("paper", json_schema_extra=cite("the seed paper's scenario"))
    rover: Rover = Field(Rover(), json_schema_extra=cite(PAPER_TABLE_I))
    planet: Planet = Field(Planet(), json_schema_extra=cite("Mars, the paper's planet"))
    soils: dict[str, Soil] = Field(
        default_factory=lambda: dict(SOIL_PRESETS), json_schema_extra=cite(PAPER_TABLE_II)
    )
    site: SiteConfig = Field(
        SiteConfig(), json_schema_extra=cite("roverslam's site about the traverse (Sec. III)")
    )
    sensors: Sensors = Field(Sensors(), json_schema_extra=cite(PAPER_SEC_IV))
    mission: Mission = Field(Mission(), json_schema_extra=cite(PAPER_SEC_III))
    initial_covariance: InitialCovariance = Field(
        InitialCovariance(), json_schema_extra=cite(PAPER_SEC_IV)
    )
    estimation: Estimation = Field(
        Estimation(), json_schema_extra=cite("roverslam's estimators beyond the paper's model")
    )
    dynamics: Dynamics = Field(
        Dynamics(), json_schema_extra=cite("roverslam's simulator (sim/), after paper Sec. II")
    )
    seed: int = Field(0, ge=0, json_schema_extra=cite(OURS))

    @model_validator(mode="before")
    @classmethod
    def _canonical_soil(cls, data: Any) -> Any:
        """``soils`` over the presets (an entry named like a preset changes only the fields it
        gives), then ``site.soil`` under the spelling of its entry in ``soils``, ignoring
        case."""
        if not isinstance(data, dict):
            return data
        if isinstance(data.get("soils"), dict):
            merged: dict[Any, Any] = {k: v.model_dump() for k, v in SOIL_PRESETS.items()}
            for k, v in data["soils"].items():
                preset = merged.get(k) if k in SOIL_PRESETS else None
                merged[k] = {**preset, **v} if preset and isinstance(v, dict) else v
            data = {**data, "soils": merged}
        site, soils = data.get("site"), data.get("soils", SOIL_PRESETS)
        if isinstance(site, dict) and isinstance(site.get("soil"), str) and isinstance(soils, dict):
            name = canonical_name(site["soil"], [k for k in soils if isinstance(k, str)])
            if name is not None and name != site["soil"]:
                data = {**data, "site": {**site, "soil": name}}
        return data

    @model_validator(mode="after")
    def _soil_known(self) -> Scenario:
        if self.site.soil not in self.soils:
            known = ", ".join(sorted(self.soils))
            raise ValueError(f"site.soil: unknown soil {self.site.soil!r} (known: {known})")
        return self

    @model_validator(mode="after")
    def _bounded_samples(self) -> Scenario:
        T = self.dynamics.max_time_s
        for field, period, limit, what in (
            ("dynamics.dt_s", self.dynamics.dt_s, MAX_DYNAMICS_STEPS, "integration steps"),
            ("sensors.lidar.period_s", self.sensors.lidar.period_s, MAX_SCANS, "scans"),
            (
                "sensors.odometry.period_s",
                self.sensors.odometry.period_s,
                MAX_ODOMETRY_SAMPLES,
                "odometry samples",
            ),
        ):
            n = T / period
            if n > limit:
                raise ValueError(
                    f"{field}: {period:g} s over dynamics.max_time_s {T:g} s is {_count(n)} "
                    f"{what}; the limit is {limit:,}: lengthen {field.rsplit('.', 1)[1]} or "
                    "shorten dynamics.max_time_s"
                )
        return self

    def soil_name(self, name: str, field: str = "soil") -> str:
        """The key of soil ``name`` (any case) in ``soils``; a ConfigError naming ``field`` (the
        option or key the name came from) when there is none."""
        canonical = canonical_name(name, self.soils)
        if canonical is None:
            known = ", ".join(sorted(self.soils))
            raise ConfigError(f"{field}: unknown soil {name!r} (known: {known})")
        return canonical

    @property
    def soil(self) -> Soil:
        return self.soils[self.site.soil]

    def to_yaml(self) -> str:
        return dump_yaml(self)

    def digest(self) -> str:
        """SHA-256 of the canonical YAML: the config hash written into dataset manifests."""
        return hashlib.sha256(self.to_yaml().encode()).hexdigest()


MAX_ERRORS_SHOWN = 20


def _field_names(tp: Any, seen: set[Any] | None = None) -> set[str]:
    """Every field name of the models under annotation ``tp``."""
    seen = set() if seen is None else seen
    if tp in seen:
        return set()
    seen.add(tp)
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        names = set(tp.model_fields)
        for f in tp.model_fields.values():
            names |= _field_names(f.annotation, seen)
        return names
    if isinstance(tp, types.UnionType) or typing.get_origin(tp) is not None:
        return {n for a in typing.get_args(tp) for n in _field_names(a, seen)}
    return set()


def _suggest(name: object, model: type[BaseModel]) -> str:
    """`` (did you mean X?)`` for a misspelled key, from every field name under ``model``."""
    if not isinstance(name, str):
        return ""
    known = sorted(_field_names(model))
    same = [k for k in known if k.casefold() == name.casefold()]
    close = same or difflib.get_close_matches(name, known, n=1, cutoff=0.8)
    return f" (did you mean {close[0]}?)" if close else ""


def format_errors(err: ValidationError, source: str, model: type[BaseModel] | None = None) -> str:
    """One line per error: the source, the dotted field, the reason, and the value given (cut
    short: never the whole input, which an alias may have expanded); a misspelled key gets the
    closest field name under ``model`` (default: ``Scenario``)."""
    lines = []
    errors = err.errors()
    for e in errors[:MAX_ERRORS_SHOWN]:
        loc = ".".join(str(p)[:40] for p in e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            key = e["loc"][-1] if e["loc"] else None
            msg = "unknown field (misspelled key?)" + _suggest(key, model or Scenario)
        inp = e.get("input")
        shown = e["type"] == "extra_forbidden" or isinstance(inp, (dict, list, tuple))
        got = "" if shown else f" (got {_REPR.repr(inp)})"
        where = f"{loc}: " if e["loc"] else ""
        lines.append(f"{source}: {where}{msg}{got}")
    if len(errors) > MAX_ERRORS_SHOWN:
        lines.append(f"{source}: ... and {len(errors) - MAX_ERRORS_SHOWN} more errors")
    return "\n".join(lines)


def scenario_from_dict(data: object, source: str = "scenario") -> Scenario:
    """Validate a mapping as a Scenario; raises ConfigError naming each bad field."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: the top level must be a mapping, got {type(data).__name__}")
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as err:
        raise ConfigError(format_errors(err, source)) from None
    why = run_refusal(scenario)
    if why:
        raise ConfigError(f"{source}: {why}")
    return scenario


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Read and validate a scenario YAML; ``None`` gives the paper's scenario. ConfigError
    naming the file, and the line or the field, on anything ``read_yaml_file`` or the models
    refuse (an empty file included: write ``{}`` for the paper's scenario)."""
    if path is None:
        return Scenario()
    path = Path(path)
    data = read_yaml_file(path)
    if data is None:
        raise ConfigError(f"{path}: holds no scenario (null); write {{}} for the paper's")
    return scenario_from_dict(data, str(path))
