"""The package star: domain packages meet only in ``datasets``, the floor, which holds records,
geometry and file formats and nothing that simulates, senses or estimates.

Reads every module with ``ast`` (import-linter cannot see the package-dir mapping of an
editable install) and fails naming the file, the line and the rule.
"""

from __future__ import annotations

import ast
import re
import sys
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
# third-party libraries confined to one place (Open3D only in perception/, GTSAM and KISS-ICP
# each only in its own slam/ package, plotting only in viz modules)
CONFINED = {
    "open3d": lambda rel: rel.parts[0] == "perception",
    "gtsam": lambda rel: rel.parts[:2] == ("slam", "graph") and len(rel.parts) == 3,
    "kiss_icp": lambda rel: rel.parts[:2] == ("slam", "lidar_odometry") and len(rel.parts) == 3,
    "matplotlib": lambda rel: rel.stem == "viz" or rel.stem.endswith("_viz"),
    # the command line apart from the pipelines: Typer and click only in roverslam/cli/
    "typer": lambda rel: rel.parts[:2] == ("roverslam", "cli"),
    "click": lambda rel: rel.parts[:2] == ("roverslam", "cli"),
}


# ``datasets`` may import the standard library, numpy and the format libraries only: a
# simulator (numba kernels, trimesh meshes), a sensor (Open3D raycasting) or an estimator
# (GTSAM, KISS-ICP, scipy.optimize) there would make the floor depend on a domain's parts
FLOOR_THIRD_PARTY = {"numpy", "yaml", "pydantic", "rosbags"}
FLOOR_READERS = {"scipy.io"}  # file readers of other libraries (MATLAB .mat: the Plaza sets)
# nor define what only a domain does: a function named for casting or marching rays, rendering,
# simulating, integrating or propagating a state, dead reckoning, scattering rocks ...
FLOOR_FORBIDDEN_DEF = re.compile(
    r"(^|_)(ray|rays|raycast|cast|march|render|simulate|integrate|propagate|predict|reckoning"
    r"|waypoint|scatter)(_|$)"
)
# ... or draw random numbers (the noise of a sensor or a simulation)
FLOOR_FORBIDDEN_CALL = {
    "default_rng",
    "standard_normal",
    "normal",
    "uniform",
    "multivariate_normal",
}


def floor_violations(path: Path, rel: Path) -> list[str]:
    """What keeps the ``datasets`` module at ``path`` (``rel`` in the repo) from being the floor:
    a third-party import outside ``FLOOR_THIRD_PARTY``, a function named for simulation,
    sensing or estimation, a random draw."""
    allowed = sys.stdlib_module_names | FLOOR_THIRD_PARTY | {"roverslam", "__future__"}
    bad = [
        f"{rel}:{line}: imports {name} (datasets is the floor: stdlib, "
        f"{', '.join(sorted(FLOOR_THIRD_PARTY))})"
        for line, name in _imports(path, "datasets")
        if name.split(".")[0] not in allowed
        and not any(name == m or name.startswith(m + ".") for m in FLOOR_READERS)
    ]
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and FLOOR_FORBIDDEN_DEF.search(
            node.name
        ):
            bad.append(
                f"{rel}:{node.lineno}: defines {node.name} (simulation, sensing or "
                "estimation belongs to sim/, perception/ or slam/)"
            )
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute | ast.Name):
            fn = node.func.attr if isinstance(node.func, ast.Attribute) else node.func.id
            if fn in FLOOR_FORBIDDEN_CALL:
                bad.append(f"{rel}:{node.lineno}: calls {fn} (datasets draws no random numbers)")
    return bad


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


def test_kiss_icp_stays_inside_its_own_slam_package(tmp_path: Path) -> None:
    src = tmp_path / "m.py"
    src.write_text("from kiss_icp.kiss_icp import KissICP\n")
    assert violations(src, Path("slam/lidar_odometry/driver.py")) == []
    for elsewhere in ("slam/ekf.py", "slam/lidar_odometry.py", "slam/lidar_odometry/x/y.py"):
        assert violations(src, Path(elsewhere)) == [
            f"{elsewhere}:1: imports kiss_icp.kiss_icp outside its allowed module"
        ]


def test_gtsam_stays_inside_its_own_slam_package(tmp_path: Path) -> None:
    src = tmp_path / "m.py"
    src.write_text("from gtsam.symbol_shorthand import X\n")
    assert violations(src, Path("slam/graph/landmark.py")) == []
    for elsewhere in ("slam/ekf.py", "slam/graph.py", "slam/graph/x/y.py", "sim/graph/m.py"):
        assert violations(src, Path(elsewhere)) == [
            f"{elsewhere}:1: imports gtsam.symbol_shorthand outside its allowed module"
        ]


def test_datasets_is_only_the_floor() -> None:
    bad = [
        v
        for p in sorted((ROOT / "datasets").rglob("*.py"))
        for v in floor_violations(p, p.relative_to(ROOT))
    ]
    assert not bad, "\n".join(bad)


def test_the_floor_checker_catches_simulation_sensing_and_estimation(tmp_path: Path) -> None:
    src = tmp_path / "synthetic.py"
    src.write_text(
        "import numpy as np\nimport yaml\nfrom scipy.optimize import least_squares\n"
        "import numba\nfrom .records import Scan\n\n\n"
        "def render_scan(q):\n    return q\n\n\n"
        "def dead_reckoning(steps):\n    return steps\n\n\n"
        "def waypoint_path(rng):\n    return rng.standard_normal(2)\n\n\n"
        "def read_times(path):\n    return np.loadtxt(path)\n"
    )
    bad = floor_violations(src, Path("datasets/synthetic.py"))
    assert len(bad) == 6, bad
    assert "datasets/synthetic.py:3: imports scipy.optimize" in bad[0]
    assert any(":4: imports numba" in b for b in bad)
    for name in ("render_scan", "dead_reckoning", "waypoint_path"):
        assert any(f"defines {name}" in b for b in bad), name
    assert any(":17: calls standard_normal" in b for b in bad)
    assert not any("read_times" in b or "imports yaml" in b or "records" in b for b in bad)
