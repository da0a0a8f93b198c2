"""Pipelines: the composition root that wires sim -> perception -> datasets -> slam.

The only module family (with the CLI) that imports more than one domain package.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

from roverslam.datasets.config import Scenario, dump_yaml
from roverslam.datasets.ply import atomic_write_bytes
from roverslam.datasets.site_io import write_site

log = logging.getLogger(__name__)


def build_and_write_site(scenario: Scenario, out: Path) -> dict[str, Any]:
    """Build the scenario's site and write its files and top-view picture into ``out``."""
    from roverslam.sim.terrain import build_site
    from roverslam.sim.viz import plot_site_top_view

    t0 = time.perf_counter()
    site = build_site(scenario)
    build_s = time.perf_counter() - t0
    files = write_site(site, Path(out))
    atomic_write_bytes(Path(out) / "scenario.yaml", dump_yaml(scenario).encode())
    files["scenario"] = Path(out) / "scenario.yaml"
    files["top_view"] = plot_site_top_view(
        site, Path(out) / "site.png", scenario.mission.start_m, scenario.mission.target_m
    )
    diam = 2.0 * site.rock_radii
    return {
        "n_rocks": len(site.rocks),
        "n_terrain_triangles": int(len(site.terrain.triangles)),
        "n_rock_triangles": int(len(site.rock_mesh.triangles)),
        "extent_m": list(site.extent),
        "rock_diameter_m": {
            "min": float(diam.min()) if len(diam) else None,
            "median": float(__import__("numpy").median(diam)) if len(diam) else None,
            "max": float(diam.max()) if len(diam) else None,
        },
        "build_time_s": build_s,
        "files": {k: str(v) for k, v in files.items()},
    }


def run_demo(scenario: Scenario, out: Path) -> dict[str, Any]:
    """``make demo``: for now the paper's site, its files and top view (grows with the pipeline)."""
    out = Path(out)
    return {"site": build_and_write_site(scenario, out / "site")}
