"""``make demo`` as a user runs it: ``roverslam demo`` into an empty folder, its wall time.

Runs the command in a fresh interpreter (imports, the site, the traverse, ``generate``, every
variant's bench, the paper bench, the recording and the figures; the numba kernels come from
the caches that ``make setup`` compiles), with the default workers, into a temporary folder,
as a fresh clone's first ``make demo`` after set-up does, in the environment ``make demo``
gives it: this one less ``OPENBLAS_NUM_THREADS`` (which ``make bench`` sets for the other
benchmarks), so NumPy's BLAS runs its default threads. ``--repeat`` rounds (3 by default:
the machines are shared, and one run's wall time moves by a fifth with its neighbours' load),
each the demo then, unless ``--no-baseline``, the baseline: the same command with
``--workers 1`` (the whole demo in one process), so the ratio says what the second process
buys. Prints each round, the median, and each stage's wall time in the median run's
``demo.json`` (the stages that run beside others overlap: their sum exceeds the total), with
the CPU time of the command and its children and the load average before each round.

Target: the median demo within 60 s on this machine (exit 1 on a miss). ``--update`` writes
``benchmarks/results/demo.json``.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python -m benchmarks.bench_demo [--update] [--repeat 3] \
        [--no-baseline]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.common import timed_roverslam, update_figures

GOAL_S = 60.0


def user_env() -> dict[str, str]:
    """This process's environment as ``make demo`` runs the command: less the BLAS thread
    limit that ``make bench`` sets."""
    return {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}


def run_demo(out: Path, workers: int | None) -> tuple[float, float, dict]:
    """Wall [s] and CPU [s] (the command and its children) of ``roverslam demo`` into ``out``
    (removed after), and its ``demo.json``."""
    extra = ["--workers", str(workers)] if workers else []
    wall, cpu, _ = timed_roverslam(["demo", "--out", str(out), *extra], env=user_env())
    summary = json.loads((out / "demo.json").read_text())
    shutil.rmtree(out)  # our own temporary folder
    return wall, cpu, summary


def main() -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_demo", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--update", action="store_true", help="rewrite results/demo.json")
    ap.add_argument("--repeat", type=int, default=3, help="rounds (default 3), median gated")
    ap.add_argument("--no-baseline", action="store_true", help="skip the --workers 1 runs")
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error("--repeat: at least 1")
    runs, base, loads = [], [], []
    with tempfile.TemporaryDirectory(prefix="bench_demo_") as tmp:
        for k in range(args.repeat):
            loads.append(os.getloadavg()[0])
            runs.append(run_demo(Path(tmp) / f"demo{k}", None))
            print(f"round {k + 1}: demo wall {runs[-1][0]:6.1f} s (load before {loads[-1]:.2f})")
            if not args.no_baseline:
                base.append(run_demo(Path(tmp) / f"demo_one{k}", 1))
                print(f"         --workers 1 wall {base[-1][0]:6.1f} s")
    walls = [r[0] for r in runs]
    med = sorted(range(len(runs)), key=lambda i: walls[i])[len(runs) // 2]
    wall, cpu, summary = runs[med]
    stages = {k: float(v) for k, v in summary["wall_s"].items() if k != "total"}
    print(f"{'stage (median run)':24s} {'wall [s]':>9s}")
    for k, v in stages.items():
        print(f"  {k:22s} {v:9.2f}")
    print(
        f"roverslam demo (default workers)  median wall {wall:6.1f} s (min {min(walls):.1f}, "
        f"max {max(walls):.1f}, {len(walls)} runs)  CPU {cpu:6.1f} s"
    )
    one = float(np.median([b[0] for b in base])) if base else None
    if one is not None:
        print(f"roverslam demo --workers 1        median wall {one:6.1f} s  {wall / one:.2f}x")
    misses = [f"demo median wall {wall:.1f} s > {GOAL_S:g} s"] * (wall > GOAL_S)
    for m in misses:
        print(f"MISSED: {m}")
    print(f"verdict: {'OK' if not misses else 'MISSED'} (median <= {GOAL_S:g} s)")
    if args.update:
        figures = {
            "demo_wall_s": wall,
            "demo_wall_min_s": min(walls),
            "demo_wall_max_s": max(walls),
            "demo_cpu_s": cpu,
            "rounds": float(len(walls)),
        }
        figures |= {f"stage.{k}.wall_s": v for k, v in stages.items()}
        if one is not None:
            figures |= {
                "one_process_wall_s": one,
                "one_process_cpu_s": float(np.median([b[1] for b in base])),
                "over_one_process": wall / one,
            }
        update_figures("demo", figures, goal_s=GOAL_S, misses=misses, load_avg=loads)
    return 1 if misses else 0


if __name__ == "__main__":
    sys.exit(main())
