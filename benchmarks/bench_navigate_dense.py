r"""The closed loop through a dense rock field: Golombek & Rapp (1997) cumulative fractional area
k = 15 % (``scenarios/dense_nav.yaml``), the rover's own hazard map, the EKF's pose, and the
same seeds with dead reckoning beside it to show what localisation buys.

The commands, each run as a user runs it (a fresh process, ``--json``):

    roverslam navigate-sweep SCENARIO --map perceived --pose POSE --seeds N --workers J \
        --out DIR/POSE --json           (POSE: ekf-all-fej, then dr)

Target (exit 1 on a miss): ``--pose ekf-all-fej`` succeeds (within 1 m of the target, no
collision, inside the time budget: roverslam/navigate_scoring.py) in at least ``SUCCESS_MIN``
of the seeds; a seed the loop cannot run (no rock-free path on the known map) counts as a
failure here, not outside the rate. ``--pose dr`` is reported, not gated. Per pose: the
success rate and its Wilson 95 % interval (slam/statistics.py ``wilson_interval``), the
collisions, the median arrival error, the median path ratio (driven over the known-map
optimum), each run's wall time and the command's. Writes
``benchmarks/results/navigate_dense.json`` ("figures": the docs' numbers).

    OPENBLAS_NUM_THREADS=1 .venv/bin/python -m benchmarks.bench_navigate_dense \
        [--seeds N] [--jobs J] [--keep DIR]

``--feasibility`` runs only the known map's planner on the same seeds' rocks, no rendering
(``feasibility``: the rocks, the area their grown circles cover, the seeds with a route under
each clearance) and writes ``benchmarks/results/navigate_dense_feasibility.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import ROOT, finish, results_path, roverslam

RESULTS = results_path("navigate_dense")
SCENARIO = ROOT / "scenarios" / "dense_nav.yaml"
SUCCESS_MIN = 0.8  # the navigation target's success rate with ekf-all-fej
POSES = ("ekf-all-fej", "dr")
GATED = "ekf-all-fej"
LONG_RATIO = 2.0  # --feasibility's ``long_*``: routes longer than this many straight lines


def feasibility(scenario_path: str, seeds: int) -> dict:
    """The known map alone, no rendering, on the sweep's seeds (roverslam/sweep.py
    ``run_seeds``, the rocks ``build_site`` places): the rocks placed (0.4 m and more), the
    fraction of the site they cover and that their circles grown by the disc (the half
    diagonal plus the margin) and by the swept half width cover, and on how many seeds the
    known-map planner finds a rock-free route with each (sim/planner.py ``Clearance``), with
    the median route length over the straight line and the seeds whose route is longer than
    ``LONG_RATIO`` straight lines (``long_*``)."""
    from roverslam.datasets.config import load_scenario
    from roverslam.datasets.errors import ConfigError
    from roverslam.sim.planner import path_length, plan_path
    from roverslam.sim.stepping import RoverStepper
    from roverslam.sim.terrain import build_site, place_rocks
    from scipy.spatial import cKDTree

    from roverslam.sweep import run_seeds

    sc = load_scenario(scenario_path)
    x0, x1, y0, y1 = sc.site.extent_m
    area = (x1 - x0) * (y1 - y0)
    ms, res = sc.mission, sc.dynamics.planner_resolution_m
    start, target = np.array(ms.start_m, float), np.array(ms.target_m, float)
    straight = float(np.hypot(*(target - start)))
    no_rocks = sc.site.model_copy(update={"rocks": type(sc.site.rocks)(count=0)})
    bare = sc.model_copy(update={"site": no_rocks})
    clear = RoverStepper(bare, build_site(bare)).inflate_m  # the rover's, not the site's
    grow = {"disc": float(clear), "lateral": clear.lateral_m}
    g = np.column_stack(
        [a.ravel() for a in np.meshgrid(np.arange(x0, x1, 0.1), np.arange(y0, y1, 0.1))]
    )
    rows = []
    for seed in run_seeds(sc.seed, range(seeds)):
        rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(3)[1])
        c, r = place_rocks(sc.site, ms.start_m, ms.target_m, rng, ms.via_m)
        d, k = cKDTree(c).query(g, k=min(16, len(r)))
        gap = (d - r[k]).min(axis=1)
        row = {"rocks": len(r), "rock_area": float(np.pi * np.sum(r**2) / area)}
        for name, m in grow.items():
            row[f"covered_{name}"] = float(np.mean(gap < m))
            try:
                wp = plan_path(start, target, c, r, m, res)
                row[f"path_{name}"], row[f"ratio_{name}"] = 1, path_length(wp) / straight
            except ConfigError:
                row[f"path_{name}"], row[f"ratio_{name}"] = 0, math.nan
        rows.append(row)
    out = {"disc_m": grow["disc"], "lateral_m": grow["lateral"], "seeds": seeds}
    for key in rows[0]:
        v = np.array([row[key] for row in rows], dtype=float)
        out[key] = (
            int(v.sum())
            if key.startswith("path_")
            else float(np.nanmedian(v))
            if np.isfinite(v).any()
            else math.nan
        )
    for name in grow:  # the seeds the field all but closes: a route past LONG_RATIO lines
        r = np.array([row[f"ratio_{name}"] for row in rows], dtype=float)
        out[f"long_{name}"] = int(np.sum(r > LONG_RATIO))
    return out


def _sweep(scenario: str, pose: str, seeds: int, jobs: int, out: Path) -> dict:
    """One ``navigate-sweep`` in its own process; its runs' figures and the command's wall."""
    args = ["navigate-sweep", scenario, "--map", "perceived", "--pose", pose,
            "--seeds", str(seeds), "--workers", str(jobs), "--out", str(out), "--json"]  # fmt: skip
    t0 = time.perf_counter()
    summary = json.loads(roverslam(args))
    wall = time.perf_counter() - t0
    runs, errors = [], 0
    for rd in sorted(out.glob("*/seed-*")):
        m = rd / "metrics.json"
        if not m.exists():
            errors += 1
            continue
        runs.append(json.loads(m.read_text()))
    return {"summary": summary, "runs": runs, "errors": errors, "command_wall_s": wall}


def _stats(s: dict) -> dict:
    """The pose's figures over its seeds (an error counts as a run that failed)."""
    from roverslam.slam.statistics import wilson_interval

    runs = s["runs"]
    n = len(runs) + s["errors"]
    k = sum(bool(r["success"]) for r in runs)
    lo, hi = wilson_interval(k, n)

    def med(key: str) -> float:
        v = [r[key] for r in runs if r.get(key) is not None and math.isfinite(r[key])]
        return float(np.median(v)) if v else math.nan

    return {
        "runs": n,
        "successes": k,
        "success_rate": k / n if n else math.nan,
        "wilson95_lo": lo,
        "wilson95_hi": hi,
        "errors": s["errors"],
        "collisions": sum(bool(r["collision"]) for r in runs),
        "arrived": sum(bool(r["arrived"]) for r in runs),
        "arrival_error_m_median": med("arrival_error_m"),
        "path_length_ratio_median": med("path_length_ratio"),
        "min_rock_clearance_m_median": med("min_rock_clearance_m"),
        "estimate_final_error_m_median": med("estimate_final_error_m"),
        "plan_failures_median": med("plan_failures"),
        "run_wall_s_median": med("wall_time_s"),
        "run_wall_s_max": max((r["wall_time_s"] for r in runs), default=math.nan),
        "command_wall_s": s["command_wall_s"],
        "failed_seeds": [r["seed"] for r in runs if not r["success"]],  # as run (--seed)
    }


def _table(stats: dict[str, dict]) -> str:
    head = (
        f"  {'pose':12s} {'runs':>4s} {'succ':>4s} {'rate':>6s} {'wilson-95':>15s} {'coll':>4s} "
        f"{'err':>3s} {'arrival m':>9s} {'path x':>6s} {'run wall s':>10s}"
    )
    rows = [head, "  " + "-" * (len(head) - 2)]
    for pose, s in stats.items():
        rows.append(
            f"  {pose:12s} {s['runs']:4d} {s['successes']:4d} {s['success_rate']:6.1%} "
            f"[{s['wilson95_lo']:5.1%}, {s['wilson95_hi']:5.1%}] {s['collisions']:4d} "
            f"{s['errors']:3d} {s['arrival_error_m_median']:9.2f} "
            f"{s['path_length_ratio_median']:6.3f} {s['run_wall_s_median']:10.0f}"
        )  # fmt: skip
    return "\n".join(rows)


def main() -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_navigate_dense", description=__doc__.splitlines()[0]
    )
    ap.add_argument("--scenario", default=str(SCENARIO.relative_to(ROOT)), help="Scenario YAML.")
    ap.add_argument("--seeds", type=int, default=10, help="Seeds 0:N, the same for each pose.")
    ap.add_argument("--jobs", type=int, default=2, help="Processes per sweep.")
    ap.add_argument("--keep", default=None, help="Write the runs here (default: a temp folder).")
    ap.add_argument("--feasibility", action="store_true",
                    help="Only the known map's feasibility (no rendering): writes "
                    "results/navigate_dense_feasibility.json.")  # fmt: skip
    a = ap.parse_args()
    t0 = time.perf_counter()
    if a.feasibility:
        f = feasibility(a.scenario, a.seeds)
        print(json.dumps(f, indent=1))
        result = {"scenario": a.scenario, "figures": {k: float(v) for k, v in f.items()
                  if math.isfinite(float(v))}, "wall_s": time.perf_counter() - t0}  # fmt: skip
        return finish(results_path("navigate_dense_feasibility"), result, [], indent=2)
    stats: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="bench_navigate_dense_") as tmp:
        base = Path(a.keep or tmp)
        for pose in POSES:
            stats[pose] = _stats(_sweep(a.scenario, pose, a.seeds, a.jobs, base / pose))
    print(_table(stats), flush=True)
    s = stats[GATED]
    misses = []
    if not s["success_rate"] >= SUCCESS_MIN:
        misses.append(f"--map perceived --pose {GATED}: success {s['success_rate']:.1%} of "
                      f"{s['runs']} seeds (< {SUCCESS_MIN:.0%}; {s['collisions']} collisions, "
                      f"{s['errors']} without a known-map path)")  # fmt: skip
    figures = {f"{pose}_{k}": v for pose, st in stats.items() for k, v in st.items()
               if not isinstance(v, list)}  # fmt: skip
    result = {
        "scenario": a.scenario,
        "seeds": a.seeds,
        "jobs": a.jobs,
        "commands": {
            pose: f"roverslam navigate-sweep SCENARIO --map perceived --pose {pose} --seeds "
            f"{a.seeds} --workers {a.jobs} --out DIR/{pose} --json"
            for pose in POSES
        },
        "success_min": SUCCESS_MIN,
        "stats": stats,
        "figures": {k: float(v) for k, v in figures.items() if math.isfinite(float(v))},
        "misses": misses,
        "wall_s": time.perf_counter() - t0,
    }
    return finish(RESULTS, result, misses, indent=2)


if __name__ == "__main__":
    sys.exit(main())
