"""What a valid scenario may still not run: the mission off the site, the planner's grid past
its memory limit, more rocks than fit. Checked on every scenario read, not by the models."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from .base import _bytes
from .site import HEIGHTFIELD_MEMORY_LIMIT_BYTES, RSA_JAMMING_COVERAGE, rock_footprint_m2

if TYPE_CHECKING:
    from .scenario import Scenario

# The planner's grid (sim/planner.py ``plan_path``) spans a leg's end points (start, via points,
# target, lap after lap) plus 40 m each side at ``dynamics.planner_resolution_m``; its arrays
# (the free mask, the node index, four edge directions of two int64 indices and a float64
# weight, the sparse graph) come to about 240 bytes a node by their sizes, not measured.
# Refused past the heightfield's 4 GiB.
PLANNER_MARGIN_M = 40.0
PLANNER_BYTES_PER_NODE = 240


def _planner_grid_too_large(scenario: Scenario) -> str | None:
    """Why the planner's grid over the longest leg passes the memory limit, or None."""
    m, res = scenario.mission, scenario.dynamics.planner_resolution_m
    pts = [m.start_m] + ([*m.via_m, m.target_m] * min(m.laps, 2))
    worst = (0, 0)
    for (ax, ay), (bx, by) in zip(pts[:-1], pts[1:], strict=True):
        nx = math.ceil((abs(bx - ax) + 2 * PLANNER_MARGIN_M) / res) + 1
        ny = math.ceil((abs(by - ay) + 2 * PLANNER_MARGIN_M) / res) + 1
        worst = max(worst, (nx, ny), key=lambda s: float(s[0]) * float(s[1]))
    nx, ny = worst
    need = float(nx) * float(ny) * PLANNER_BYTES_PER_NODE
    if need > HEIGHTFIELD_MEMORY_LIMIT_BYTES:
        return (
            f"dynamics.planner_resolution_m: {res:g} m over the mission's longest leg (plus "
            f"{PLANNER_MARGIN_M:g} m each side) is a {nx:,} x {ny:,} planner grid, about "
            f"{_bytes(need)}; the limit is {_bytes(HEIGHTFIELD_MEMORY_LIMIT_BYTES)}: coarsen "
            "planner_resolution_m or split the leg with mission.via_m"
        )
    return None


def _rocks_do_not_fit(scenario: Scenario) -> str | None:
    """Why ``site.rocks.count`` rocks cannot all be placed (past RSA jamming), or None."""
    rocks = scenario.site.rocks
    if rocks.model != "count":  # Golombek-Rapp covers a fraction k < 0.5 of the site
        return None
    x0, x1, y0, y1 = scenario.site.extent_m
    n = rocks.count + rocks.on_path
    footprint = rock_footprint_m2(rocks)
    area = (x1 - x0) * (y1 - y0)
    if n * footprint > RSA_JAMMING_COVERAGE * area:
        fit = int(RSA_JAMMING_COVERAGE * area / footprint)
        return (
            f"site.rocks.count: {rocks.count:,} rocks (plus on_path {rocks.on_path}) with "
            f"their clearance_m would cover {n * footprint / area:.0%} of the site; random "
            f"placement jams at {RSA_JAMMING_COVERAGE:.1%}: at most about {fit:,} fit on "
            f"{x1 - x0:g} m x {y1 - y0:g} m"
        )
    return None


def mission_off_site(scenario: Scenario) -> str | None:
    """Why the mission's start, target or a via point is off the site (naming it), or None."""
    x0, x1, y0, y1 = scenario.site.extent_m
    m = scenario.mission
    points = [("mission.start_m", m.start_m), ("mission.target_m", m.target_m)]
    points += [(f"mission.via_m.{i}", p) for i, p in enumerate(m.via_m)]
    for field, (x, y) in points:
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            return (
                f"{field}: ({x:g}, {y:g}) m is off the site (site.extent_m: x {x0:g} to "
                f"{x1:g} m, y {y0:g} to {y1:g} m)"
            )
    return None


def run_refusal(scenario: Scenario) -> str | None:
    """Why ``scenario`` cannot be run, naming the field, or None: the mission off the site,
    the planner's grid past its memory limit, more rocks than fit. Checked on every scenario
    read (``scenario_from_dict``: config check, generate, sweep, a dataset's scenario.yaml),
    not by ``Scenario`` itself, so a scenario that only builds a site or a heightfield (its
    default mission and rocks unused) can still be made in code."""
    for check in (mission_off_site, _planner_grid_too_large, _rocks_do_not_fit):
        why = check(scenario)
        if why:
            return why
    return None
