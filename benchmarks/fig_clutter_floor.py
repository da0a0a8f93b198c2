"""The picture of docs/design/perception.md's clutter floor: one scan of the paper scenario and
one of the ``rough`` setting of ``bench_perception`` (calibration seed 2001), each one's
clusters' tops above the ground, the exponential tail fitted in ``ExtractParams.clutter_fit_m``
and the floor of ``ours-rocks-low-clutter``'s budget.

    .venv/bin/python -m benchmarks.fig_clutter_floor [--out docs/img/clutter_floor.png]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from roverslam.datasets.config import Scenario

from benchmarks.bench_perception import settings
from benchmarks.common import ROOT

SEED = 2001  # the calibration scenes' seed (perception/landmarks.py ``covariance_scale``)


def main() -> int:
    from roverslam.perception.landmarks import (
        cluster_tops,
        clutter_floor,
        clutter_tail,
    )
    from roverslam.perception.viz import plot_clutter_floor

    from roverslam.perceive import scenario_scans
    from roverslam.perception_methods import registry

    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.fig_clutter_floor", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "clutter_floor.png")
    args = ap.parse_args()
    p = registry()["ours-rocks-low-clutter"].options
    scenes: dict[str, Scenario] = {"paper scenario": Scenario(), "rough": settings()["rough"]}
    tops, floors, tails = {}, {}, {}
    for name, sc in scenes.items():
        s = list(scenario_scans(sc, 3, seed=SEED))[1]
        tops[name] = t = cluster_tops(s.scan, s.model, p, s.T_level_lidar)
        tails[name] = clutter_tail(t, p.clutter_fit_m)
        floor = clutter_floor(t, p.clutter_budget, p.clutter_fit_m)
        floors[name] = max(floor, p.low_clutter_min_height_m)
        print(f"{name}: {len(t)} clusters, tail {tails[name]}, floor {floors[name]:.3f} m")
    print(f"wrote {plot_clutter_floor(tops, floors, tails, p.clutter_fit_m, args.out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
