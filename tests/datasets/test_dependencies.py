"""The packages that shape the data: declared in pyproject.toml, pinned in requirements.lock,
installed at the pinned versions, and recorded in every manifest."""

from __future__ import annotations

import re
from importlib import metadata
from pathlib import Path

import pytest
import tomllib
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from roverslam.datasets.format import DEPENDENCIES, versions

ROOT = Path(__file__).resolve().parents[2]


def _declared() -> dict[str, Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = [*project["dependencies"], *project["optional-dependencies"]["dev"]]
    return {canonicalize_name(r.name): r for r in map(Requirement, reqs)}


def _locked() -> dict[str, str]:
    pins = re.findall(
        r"^([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)", (ROOT / "requirements.lock").read_text(), re.M
    )
    return {canonicalize_name(name): version for name, version in pins}


def test_every_declared_dependency_is_locked_within_its_range() -> None:
    locked = _locked()
    for name, req in _declared().items():
        assert name in locked, f"requirements.lock pins no {name}: run `make lock`"
        assert req.specifier.contains(locked[name], prereleases=True), (name, locked[name])


def test_the_floors_the_code_needs() -> None:
    declared = _declared()
    for name, floor in (("numpy", "2"), ("gtsam", "4.3"), ("kiss-icp", "1.3"), ("click", "8.1")):
        assert f">={floor}" in str(declared[name].specifier), name


def test_the_installed_versions_are_the_locked_ones() -> None:
    """scripts/bootstrap.sh installs the lock; a package upgraded by hand shows up here."""
    locked = _locked()
    for name in _declared():
        try:
            installed = metadata.version(name)
        except metadata.PackageNotFoundError:
            pytest.fail(f"{name} is declared but not installed: run `make setup`")
        assert installed == locked[name], f"{name} {installed} installed, {locked[name]} locked"


def test_every_package_that_shapes_the_data_is_declared_and_recorded() -> None:
    declared = _declared()
    for pkg in ("numba", "gtsam", "kiss-icp"):
        assert pkg in DEPENDENCIES
    for pkg in DEPENDENCIES:
        assert canonicalize_name(pkg) in declared, pkg
    recorded = versions()
    assert all(recorded[pkg] == metadata.version(pkg) for pkg in DEPENDENCIES)


def test_no_set_up_script_stops_a_pipe_early_under_pipefail() -> None:
    """Under ``set -o pipefail`` a ``producer | grep -q`` fails at random: grep exits at its
    match and the producer takes SIGPIPE (scripts/bootstrap.sh's libusb check did so)."""
    for script in [*(ROOT / "scripts").glob("*.sh"), ROOT / ".ci" / "run"]:
        text = script.read_text()
        if "pipefail" in text:
            code = [ln for ln in text.splitlines() if not ln.lstrip().startswith("#")]
            bad = [ln for ln in code if re.search(r"\|\s*grep\s+(-\w*q|--quiet)", ln)]
            assert not bad, f"{script.relative_to(ROOT)}: {bad}"
