"""Closed-loop navigation, known map and true pose, on the seed paper's scenario: the loop
ends where the open-loop traverse ends, in a bounded wall time.

The two commands, each run as a user runs it (a fresh process, ``--json``):

    roverslam traverse --out DIR/traverse --json
    roverslam navigate --map known --pose truth --out DIR/navigate --json

Targets (exit 1 on a miss): the closed loop's final position within 1 cm of the traverse's
(``--map known --pose truth`` is the paper's phase, where the plan never changes); the closed
loop's wall time (the command's, process start to exit) at most 3 min. Also printed and
written: the loop's own time, the traverse's, the planning time per cycle, success, SPL, the
smallest clearances. Writes ``benchmarks/results/navigate.json``.

    .venv/bin/python benchmarks/bench_navigate.py [--scenario FILE] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "navigate.json"
ARRIVAL_ATOL_M = 0.01  # [m] closed loop against the open-loop traverse
WALL_MAX_S = 180.0  # [s] the closed-loop command, process start to exit


def _run(args: list[str]) -> tuple[dict, float]:
    """Run ``roverslam ARGS --json``; its printed figures and its wall time [s]."""
    cmd = [sys.executable, "-m", "roverslam.cli", *args, "--json"]
    print("  $ roverslam " + " ".join(args + ["--json"]), flush=True)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"roverslam {' '.join(args)}: exit {done.returncode}\n{done.stderr}")
    return json.loads(done.stdout), wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=None, help="Scenario YAML (default: the paper's).")
    ap.add_argument("--keep", default=None, help="Write the runs here (default: a temp folder).")
    a = ap.parse_args()
    scenario = [] if a.scenario is None else [a.scenario]
    with tempfile.TemporaryDirectory(prefix="bench_navigate_") as tmp:
        base = Path(a.keep or tmp)
        trav, t_trav = _run(["traverse", *scenario, "--out", str(base / "traverse")])
        nav_args = ["--map", "known", "--pose", "truth", "--out", str(base / "navigate")]
        nav, t_nav = _run(["navigate", *scenario, *nav_args])
    p, q = trav["final_position_m"], nav["final_position_m"]
    gap = math.hypot(p[0] - q[0], p[1] - q[1])
    misses = []
    if not gap <= ARRIVAL_ATOL_M:
        misses.append(f"arrival: closed loop {gap:.4f} m from the traverse's (> {ARRIVAL_ATOL_M})")
    if not t_nav <= WALL_MAX_S:
        misses.append(f"wall time: closed loop {t_nav:.1f} s (> {WALL_MAX_S:.0f} s)")
    print(
        f"  traverse: final ({p[0]:.4f}, {p[1]:.4f}) m, {t_trav:.1f} s wall\n"
        f"  navigate: final ({q[0]:.4f}, {q[1]:.4f}) m, {t_nav:.1f} s wall "
        f"(loop {nav['wall_time_s']:.1f} s), {nav['cycles']} cycles, planning "
        f"{1e3 * nav['planning_time_s_mean']:.1f} ms mean / {1e3 * nav['planning_time_s_max']:.0f}"
        f" ms max, {nav['replans']} replans\n"
        f"  arrival gap {100 * gap:.3f} cm (target <= {100 * ARRIVAL_ATOL_M:.0f} cm); success "
        f"{nav['success']}, SPL {nav['spl']:.3f}, min clearance rocks "
        f"{nav['min_rock_clearance_m']:.2f} m, body {nav['min_body_clearance_m']:.3f} m"
    )
    result = {
        "scenario": a.scenario or "paper",
        "commands": {
            "traverse": "roverslam traverse --out DIR --json",
            "navigate": "roverslam navigate --map known --pose truth --out DIR --json",
        },
        "arrival_gap_m": gap,
        "arrival_atol_m": ARRIVAL_ATOL_M,
        "navigate_wall_s": t_nav,
        "navigate_wall_max_s": WALL_MAX_S,
        "traverse_wall_s": t_trav,
        "navigate": {k: v for k, v in nav.items() if k != "files"},
        "traverse_final_position_m": p,
        "misses": misses,
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    tmp_json = RESULTS.with_name(f".{RESULTS.name}.tmp")
    tmp_json.write_text(json.dumps(result, indent=2) + "\n")
    tmp_json.replace(RESULTS)
    for m in misses:
        print(f"  MISSED {m}")
    print("  OK" if not misses else f"  {len(misses)} target(s) missed", flush=True)
    return 1 if misses else 0


if __name__ == "__main__":
    sys.exit(main())
