"""The graphs and filters at scale: every variant run to the end on long and dense datasets,
with its wall time and peak memory.

Each variant runs alone in its own ``roverslam bench`` process (so its peak RSS is its own:
``os.wait4``'s ru_maxrss of that child, and VmRSS polled every 0.2 s to stop a runaway), on
each dataset given (``roverslam generate scenarios/long_1km.yaml`` and
``scenarios/dense_rocks.yaml`` write them; ``--no-point-files`` is enough). The filters run
first; on a dataset whose scenario is ``dense_rocks`` a variant may take at most
``--time-ratio`` (3) times the slowest filter's wall time. Exits 1 when a variant fails (a
non-zero exit, an estimate that did not reach the last epoch), passes ``--max-rss-gb`` (4), or
runs out of time; a JSON of the figures with ``--json``.

    .venv/bin/python benchmarks/bench_graph_scale.py --data runs/long_1km runs/dense_rocks
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FILTERS = ["ekf-jcbb", "ekf-all-jcbb", "ekf-fej-jcbb", "ekf-all-fej-jcbb"]
GRAPHS = ["isam2-jcbb", "lm-jcbb", "isam2-oracle", "lm-oracle"]
ROVERSLAM = str(Path(sys.executable).with_name("roverslam"))


def _rss_kb(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def run_variant(data: Path, variant: str, extra: list[str], limit_s: float, max_kb: int) -> dict:
    """One ``roverslam bench`` of ``variant`` on ``data``: wall time [s], peak RSS [MiB], the
    estimator's own runtime_s and final error, or the reason it failed."""
    with tempfile.TemporaryDirectory(prefix="graph-scale-") as tmp:
        out = Path(tmp) / "bench"
        cmd = [ROVERSLAM, "bench", str(data), "--variants", variant, "--no-figures"]
        cmd += ["--out", str(out), *extra]
        t0 = time.perf_counter()
        log = open(Path(tmp) / "stderr.txt", "w+b")  # a file, not a pipe: progress bars
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=log)
        why, peak, status, usage = None, 0, None, None
        while True:  # os.wait4 reaps the child with its own rusage (Popen.poll would not)
            pid, st, ru = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                status, usage = st, ru
                break
            peak = max(peak, _rss_kb(proc.pid))
            if peak > max_kb:
                why = f"peak RSS past {max_kb / 2**20:.1f} GiB"
            elif time.perf_counter() - t0 > limit_s:
                why = f"past its time limit of {limit_s:.1f} s"
            if why:
                proc.send_signal(signal.SIGKILL)
                _, status, usage = os.wait4(proc.pid, 0)
                break
            time.sleep(0.2)
        proc.returncode = os.waitstatus_to_exitcode(status)  # reaped here, not by Popen
        wall = time.perf_counter() - t0
        log.seek(0)
        err = log.read().decode(errors="replace").strip().splitlines()
        log.close()
        peak = max(peak, usage.ru_maxrss)  # [KiB] on Linux
        row = {"variant": variant, "wall_s": wall, "peak_rss_mib": peak / 1024}
        if why is None and os.waitstatus_to_exitcode(status) != 0:
            why = next((e for e in reversed(err) if e.startswith("error")), err[-1] if err else "")
            why = f"exit {os.waitstatus_to_exitcode(status)}: {why}"
        if why is None:
            m = json.loads((out / "metrics.json").read_text())
            v = next(iter(m["variants"].values()), None)
            if v is None or v.get("n_steps") != m["dataset"]["frames"]:
                why = f"did not run to the end ({m.get('failed') or m.get('skipped')})"
            else:
                row |= {k: v.get(k) for k in ("runtime_s", "final_error_m", "nees_mean")}
        row["failed"] = why
        return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, nargs="+", required=True, help="dataset folders")
    ap.add_argument("--filters", default=",".join(FILTERS))
    ap.add_argument("--graphs", default=",".join(GRAPHS))
    ap.add_argument("--max-rss-gb", type=float, default=4.0)
    ap.add_argument("--time-ratio", type=float, default=3.0, help="dense: x the slowest filter")
    ap.add_argument("--limit-s", type=float, default=3600.0, help="any variant's time limit")
    ap.add_argument("--no-slip-model", action="store_true", help="bench --no-slip-model")
    ap.add_argument("--json", type=Path, help="write the figures here")
    a = ap.parse_args()
    import roverslam.datasets as rd

    extra = ["--no-slip-model"] if a.no_slip_model else []
    max_kb = int(a.max_rss_gb * 2**20)
    rows, bad = [], 0
    for data in a.data:
        name = getattr(rd.open(data, scans=False).scenario, "name", "?")
        dense = name == "dense_rocks"
        slowest = 0.0
        for kind, names in (("filter", a.filters), ("graph", a.graphs)):
            for v in [n for n in names.split(",") if n]:
                limit = a.limit_s
                if dense and kind == "graph" and slowest > 0.0:
                    limit = min(limit, a.time_ratio * slowest)
                r = run_variant(data, v, extra, limit, max_kb) | {"dataset": str(data)}
                r["scenario"] = name
                if kind == "filter" and not r["failed"]:
                    slowest = max(slowest, r["wall_s"])
                rows.append(r)
                bad += bool(r["failed"])
                status = "ok" if not r["failed"] else f"FAILED: {r['failed']}"
                print(
                    f"{name:12s} {v:18s} {r['wall_s']:8.1f} s  {r['peak_rss_mib']:8.0f} MiB  "
                    f"final {r.get('final_error_m') or float('nan'):8.3f} m  {status}",
                    flush=True,
                )
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
