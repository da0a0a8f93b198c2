"""The suite file: its model (``extra="forbid"``), reading and validating it, finding and
listing suites, and each entry's scenario and runs."""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from roverslam.datasets.config import Scenario, format_errors, scenario_from_dict
from roverslam.datasets.errors import ConfigError

SUITES_DIR = Path(__file__).resolve().parents[2] / "scenarios" / "suites"
_NAME = r"^[A-Za-z0-9][A-Za-z0-9._-]*$"  # a folder name: no separators, no dot-dot


def _check_seeds(spec: str | int | None) -> str | int | None:
    from roverslam.sweep import parse_seeds

    if spec is not None:
        try:
            parse_seeds(str(spec))
        except ConfigError as err:
            raise ValueError(str(err).removeprefix("--seeds: ")) from None
    return spec


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SuiteEntry(_Model):
    """One scenario of a suite: a scenario file (or the paper's), dotted overrides, seeds."""

    name: str | None = Field(None, pattern=_NAME, description="its folder (default: file stem)")
    file: str | None = Field(None, description="scenario YAML relative to the suite file")
    set: dict[str, Any] = Field(default_factory=dict, description="dotted key: value overrides")
    seeds: str | int | None = Field(None, description='"A:B" or N (default: the suite\'s)')
    root_seed: int | None = Field(None, ge=0, description="default: the scenario's seed")

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v: str | int | None) -> str | int | None:
        return _check_seeds(v)

    @property
    def label(self) -> str:
        if self.name:
            return self.name
        return Path(self.file).stem if self.file else "paper"


class Suite(_Model):
    """A named, versioned list of scenario entries (module notes)."""

    name: str = Field(pattern=_NAME)
    version: int | str
    description: str = ""
    seeds: str | int = "0:10"
    variants: list[str] | None = None
    pairs: list[str] = Field(default_factory=list, description='"A:B": A against B')
    entries: list[SuiteEntry] = Field(min_length=1)

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v: str | int) -> str | int:
        return _check_seeds(v)

    @model_validator(mode="after")
    def _unique(self) -> Suite:
        seen: set[str] = set()
        for i, e in enumerate(self.entries):
            if e.label in seen:
                raise ValueError(f"entries.{i}: a second entry named {e.label!r} (give it a name)")
            seen.add(e.label)
        return self


class _SuiteLoader(yaml.SafeLoader):
    """Safe YAML where ``2:5`` is the string "2:5", not YAML 1.1's base-60 integer 125."""


_SuiteLoader.yaml_implicit_resolvers = {
    k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
for _c in "0123456789":
    _SuiteLoader.yaml_implicit_resolvers.setdefault(_c, []).insert(
        0, ("tag:yaml.org,2002:str", re.compile(r"^\d+:\d+$"))
    )


def _read_yaml(path: Path, what: str) -> Any:
    try:
        text = path.read_text()
    except OSError as err:
        raise ConfigError(f"{path}: cannot read {what}: {err.strerror}") from None
    try:
        return yaml.load(text, Loader=_SuiteLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from None


def load_suite(path: str | Path) -> Suite:
    """Read and validate a suite YAML; a ConfigError names the file and each bad field."""
    path = Path(path)
    data = _read_yaml(path, "suite")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping, got {type(data).__name__}")
    try:
        return Suite.model_validate(data)
    except ValidationError as err:
        raise ConfigError(format_errors(err, str(path), Suite)) from None


def find_suite(name_or_file: str | Path, folder: Path = SUITES_DIR) -> Path:
    """A suite file: ``name_or_file`` itself when it is a file, else ``folder/NAME.yaml``."""
    p = Path(name_or_file)
    if p.is_file():
        return p
    if re.match(_NAME, str(name_or_file)) and (folder / f"{name_or_file}.yaml").is_file():
        return folder / f"{name_or_file}.yaml"
    known = ", ".join(sorted(q.stem for q in folder.glob("*.yaml"))) or "none"
    raise ConfigError(f"suite {name_or_file!r}: no such file, nor in {folder} (known: {known})")


def list_suites(folder: Path = SUITES_DIR) -> list[dict[str, Any]]:
    """Name, version, description, entries and runs of every suite in ``folder``; a file
    that does not validate (the suite or an entry's scenario) is listed with its error."""
    out = []
    for path in sorted(folder.glob("*.yaml")):
        try:
            s = load_suite(path)
            for i in range(len(s.entries)):
                entry_scenario(path, s, i)
        except ConfigError as err:
            out.append({"file": str(path), "error": str(err)})
            continue
        runs = sum(len(entry_runs(s, e)) for e in s.entries)
        out.append(
            {
                "file": str(path),
                "name": s.name,
                "version": s.version,
                "description": s.description,
                "entries": [e.label for e in s.entries],
                "runs": runs,
            }
        )
    return out


def apply_overrides(data: dict[str, Any], overrides: Mapping[str, Any], source: str) -> dict:
    """``data`` (a scenario mapping) with each dotted ``key: value`` set, intermediate
    mappings created; a ConfigError names ``source`` and the key when a step is not a
    mapping."""
    out = json.loads(json.dumps(data))  # a deep copy of plain YAML data
    for key, value in overrides.items():
        parts = str(key).split(".")
        node = out
        for i, p in enumerate(parts[:-1]):
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                where = ".".join(parts[: i + 1])
                raise ConfigError(f"{source}: set.{key}: {where} is not a mapping")
        if not all(parts):
            raise ConfigError(f"{source}: set.{key}: empty key part")
        node[parts[-1]] = value
    return out


def entry_scenario(suite_file: Path, suite: Suite, index: int) -> Scenario:
    """The scenario of entry ``index``: its file (relative to the suite file; none: the
    paper's scenario) with its overrides; a ConfigError names the suite file, the entry and
    the field."""
    e = suite.entries[index]
    source = f"{suite_file}: entries.{index} ({e.label})"
    data: Any = {}
    if e.file is not None:
        path = Path(suite_file).parent / e.file
        try:
            data = _read_yaml(path, "scenario")
        except ConfigError as err:
            raise ConfigError(f"{source}: file: {err}") from None
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError(f"{source}: file: {path}: the top level must be a mapping")
        source = f"{source} {path}"
    return scenario_from_dict(apply_overrides(data, e.set, source), source)


def entry_runs(suite: Suite, entry: SuiteEntry, override: str | None = None) -> range:
    """The runs of ``entry``: ``override`` (``--seeds``), else its seeds, else the suite's."""
    from roverslam.sweep import parse_seeds

    spec = override if override is not None else entry.seeds
    return parse_seeds(str(spec if spec is not None else suite.seeds))
