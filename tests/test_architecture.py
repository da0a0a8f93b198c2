"""The package star (STYLE.md): domain packages meet only in ``datasets``.

Reads every module's imports with ``ast`` (import-linter cannot see the package-dir mapping of
an editable install) and fails naming the file and the import.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOMAIN = {"sim", "perception", "slam", "datasets"}
# what each top-level folder may import of roverslam
ALLOWED = {
    "datasets": {"datasets"},
    "sim": {"sim", "datasets"},
    "perception": {"perception", "datasets"},
    "slam": {"slam", "datasets"},
    "roverslam": DOMAIN | {"roverslam"},
}
# third-party libraries confined to one place (STYLE.md: Open3D only in perception/, GTSAM and
# KISS-ICP only in their own slam/ module, plotting only in viz modules)
CONFINED = {
    "open3d": lambda rel: rel.parts[0] == "perception",
    "gtsam": lambda rel: rel.as_posix() == "slam/graph.py",
    "kiss_icp": lambda rel: rel.as_posix() == "slam/lidar_odometry.py",
    "matplotlib": lambda rel: rel.stem == "viz" or rel.stem.endswith("_viz"),
}


def _imports(path: Path, pkg: str) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative import stays inside its own package
                found.append((node.lineno, f"roverslam.{pkg}" if pkg != "roverslam" else pkg))
            elif node.module:
                found.append((node.lineno, node.module))
    return found


def _target(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "roverslam":
        return None
    if len(parts) > 1 and parts[1] in DOMAIN:
        return parts[1]
    return "roverslam"


def violations(path: Path, rel: Path) -> list[str]:
    """Every forbidden import of the file at ``path``, which lives at ``rel`` in the repo."""
    pkg = rel.parts[0]
    bad = []
    for line, module in _imports(path, pkg):
        tgt = _target(module)
        if tgt is not None and tgt not in ALLOWED[pkg]:
            bad.append(f"{rel}:{line}: imports {module} ({pkg} may not import {tgt})")
        if module.split(".")[0] in DOMAIN:
            bad.append(f"{rel}:{line}: imports {module} by its folder name; use roverslam.*")
        rule = CONFINED.get(module.split(".")[0])
        if pkg != "roverslam" and rule is not None and not rule(rel):
            bad.append(f"{rel}:{line}: imports {module} outside its allowed module")
    return bad


def _sources() -> list[Path]:
    return [p for d in ALLOWED for p in sorted((ROOT / d).rglob("*.py"))]


def test_every_package_is_scanned() -> None:
    scanned = {p.relative_to(ROOT).parts[0] for p in _sources()}
    assert scanned == set(ALLOWED)


def test_the_star_holds() -> None:
    bad = [v for p in _sources() for v in violations(p, p.relative_to(ROOT))]
    assert not bad, "\n".join(bad)


def test_the_checker_catches_forbidden_edges(tmp_path: Path) -> None:
    src = tmp_path / "ekf.py"
    src.write_text(
        "import numpy\nfrom roverslam.sim.terrain import build_site\nimport open3d\n"
        "from roverslam.datasets import Scan\nimport sim.vehicle\n"
    )
    bad = violations(src, Path("slam/ekf.py"))
    assert len(bad) == 3, bad
    assert "slam/ekf.py:2" in bad[0] and "roverslam.sim.terrain" in bad[0]
    assert any("open3d" in b for b in bad) and any("sim.vehicle" in b for b in bad)
    assert violations(src, Path("roverslam/pipeline.py")) == [
        "roverslam/pipeline.py:5: imports sim.vehicle by its folder name; use roverslam.*"
    ]
