"""``make demo`` as a user runs it: ``roverslam demo`` into an empty folder, its wall time.

Runs the command in a fresh interpreter (imports, the site, the traverse, ``generate``, every
variant's bench, the paper bench, the recording and the figures; the numba kernels come from
the caches that ``make setup`` compiles), with the default workers, into a temporary folder,
as a fresh clone's first ``make demo`` after set-up does. Baseline in the same run: the same
command with ``--workers 1`` (the whole demo in one process), so the ratio says what the
second process buys. Prints each stage's wall time from the run's ``demo.json`` (the stages
that run beside others overlap: their sum exceeds the total) and the CPU time of the command
and its children.

Target: the demo within 60 s on this machine (exit 1 on a miss). ``--update`` writes
``benchmarks/results/demo.json``.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python -m benchmarks.bench_demo [--update] [--no-baseline]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from benchmarks.common import timed_roverslam, update_figures

GOAL_S = 60.0


def run_demo(out: Path, workers: int | None) -> tuple[float, float, dict]:
    """Wall [s] and CPU [s] (the command and its children) of ``roverslam demo`` into ``out``,
    and its ``demo.json``."""
    extra = ["--workers", str(workers)] if workers else []
    wall, cpu, _ = timed_roverslam(["demo", "--out", str(out), *extra])
    return wall, cpu, json.loads((out / "demo.json").read_text())


def main() -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_demo", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--update", action="store_true", help="rewrite results/demo.json")
    ap.add_argument("--no-baseline", action="store_true", help="skip the --workers 1 run")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_demo_") as tmp:
        wall, cpu, summary = run_demo(Path(tmp) / "demo", None)
        base = None if args.no_baseline else run_demo(Path(tmp) / "demo_one", 1)
    stages = {k: float(v) for k, v in summary["wall_s"].items() if k != "total"}
    print(f"{'stage':24s} {'wall [s]':>9s}")
    for k, v in stages.items():
        print(f"  {k:22s} {v:9.2f}")
    print(f"roverslam demo (default workers)  wall {wall:7.1f} s  CPU {cpu:7.1f} s", end="")
    if base is not None:
        print(f"  {wall / base[0]:.2f}x the one-process run")
        one = f"wall {base[0]:7.1f} s  CPU {base[1]:7.1f} s  1.00x"
        print(f"roverslam demo --workers 1        {one}")
    else:
        print()
    misses = [f"demo wall {wall:.1f} s > {GOAL_S:g} s"] * (wall > GOAL_S)
    for m in misses:
        print(f"MISSED: {m}")
    print(f"verdict: {'OK' if not misses else 'MISSED'} (<= {GOAL_S:g} s)")
    if args.update:
        figures = {"demo_wall_s": wall, "demo_cpu_s": cpu}
        figures |= {f"stage.{k}.wall_s": v for k, v in stages.items()}
        if base is not None:
            figures |= {
                "one_process_wall_s": base[0],
                "one_process_cpu_s": base[1],
                "over_one_process": wall / base[0],
            }
        update_figures("demo", figures, goal_s=GOAL_S, misses=misses)
    return 1 if misses else 0


if __name__ == "__main__":
    sys.exit(main())
