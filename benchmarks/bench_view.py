"""``roverslam view`` on the demo's run: wall time, file size, and the recording read back.

Runs the command as a user does (a fresh interpreter: imports, the site rebuilt from the
scenario, every scan read, decimated and logged) on the demo's folder (``make demo`` writes
``runs/demo``), into a temporary folder. Baseline in the same run: reading every scan of the
dataset (the I/O any view pays), in this process. Reads the recording back
(``roverslam.rrd.read_recording``) and checks one scan row per frame, one trajectory per
variant of the bench, each map's landmark count against its ``poses/<name>_map.csv``.

Targets: the command within 60 s, the recording within 200 MB (10^6 bytes). Writes
``benchmarks/results/view.json`` with ``--update``; exits 1 on a missed target or a wrong count.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python -m benchmarks.bench_view [--demo runs/demo]
        [--update]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import timed_roverslam, update_figures

GOAL_S = 60.0
GOAL_MB = 200.0


def _read_scans_s(dataset: Path) -> tuple[float, int]:
    import roverslam.datasets as rd

    ds = rd.open(dataset, verify="sizes")
    t0 = time.perf_counter()
    points = sum(len(ds.scan(i)) for i in range(len(ds)))
    return time.perf_counter() - t0, points


def _run_view(demo: Path, out: Path) -> tuple[float, float, dict]:
    """Wall [s] and CPU [s] of the command, and its --json summary."""
    wall, cpu, printed = timed_roverslam(
        ["view", str(demo), "--out", str(out), "--json"], echo=False
    )
    return wall, cpu, json.loads(printed)


def _check_counts(out: Path, demo: Path, summary: dict) -> list[str]:
    from roverslam.datasets.trajectory_io import read_landmark_map

    from roverslam.rrd import read_recording
    from roverslam.view import ENTITIES

    rec = read_recording(out)
    bench = json.loads((demo / "bench" / "metrics.json").read_text())
    wrong = []
    if len(rec[ENTITIES["scan"]].times_s) != summary["frames"]:
        wrong.append(f"{len(rec[ENTITIES['scan']].times_s)} scan rows for {summary['frames']}")
    for name in bench["variants"]:
        base = f"{ENTITIES['variants']}/{name}"
        if f"{base}/trajectory" not in rec:
            wrong.append(f"no trajectory of {name}")
        path = demo / "bench" / "poses" / f"{name}_map.csv"
        if path.is_file():
            want = len(read_landmark_map(path).xy)
            got = len(rec[f"{base}/map"].components["Ellipsoids3D:centers"][0]) if want else 0
            if got != want:
                wrong.append(f"{name}: {got} landmarks for {want} in {path.name}")
    return wrong


def main() -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_view", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--demo", type=Path, default=Path("runs/demo"))
    ap.add_argument("--update", action="store_true", help="rewrite results/view.json")
    args = ap.parse_args()
    demo = args.demo
    if not (demo / "dataset").is_dir() or not (demo / "bench" / "metrics.json").is_file():
        print(f"{demo}: not the demo's folder; make it with: roverslam demo --out {demo}")
        return 1
    read_s, n_points = _read_scans_s(demo / "dataset")
    with tempfile.TemporaryDirectory(prefix="bench_view_") as tmp:
        out = Path(tmp) / "recording.rrd"
        wall, cpu, summary = _run_view(demo, out)
        t0 = time.perf_counter()
        wrong = _check_counts(out, demo, summary)
        read_back_s = time.perf_counter() - t0
    mb = summary["bytes"] / 1e6
    print(f"read every scan ({n_points} points)            {read_s:8.2f} s   1.00x")
    print(f"roverslam view (wall, fresh process)          {wall:8.2f} s   {wall / read_s:.2f}x")
    print(f"roverslam view (CPU)                          {cpu:8.2f} s")
    print(f"read back and count                           {read_back_s:8.2f} s")
    print(
        f"recording: {mb:.1f} MB, {summary['frames']} frames, {summary['points']} points, "
        f"{summary['rays']} rays, {len(summary['variants'])} variants"
    )
    misses = [f"wall {wall:.1f} s > {GOAL_S:g} s"] * (wall > GOAL_S)
    misses += [f"size {mb:.1f} MB > {GOAL_MB:g} MB"] * (mb > GOAL_MB)
    misses += wrong
    for m in misses:
        print(f"MISSED: {m}")
    print(f"verdict: {'OK' if not misses else 'MISSED'} (<= {GOAL_S:g} s, <= {GOAL_MB:g} MB)")
    if args.update:
        figures = {
            "view_wall_s": wall,
            "view_cpu_s": cpu,
            "read_scans_s": read_s,
            "view_over_read_scans": wall / read_s,
            "recording_mb": mb,
            "frames": summary["frames"],
            "points": summary["points"],
            "rays": summary["rays"],
            "variants": len(summary["variants"]),
        }
        update_figures("view", figures, goal_s=GOAL_S, goal_mb=GOAL_MB, misses=misses)
    return 1 if misses else 0


if __name__ == "__main__":
    sys.exit(main())
