"""The graphs and filters at scale: every variant run to the end on the paper traverse and on
long and dense datasets, with its time, peak memory, ATE and pose NEES.

Each variant runs alone in its own ``roverslam bench`` process (so its peak RSS is its own:
``os.wait4``'s ru_maxrss of that child, and VmRSS polled every 0.2 s to stop a runaway), on
each dataset given (``roverslam generate`` with the paper's scenario,
``scenarios/long_1km.yaml`` and ``scenarios/dense_rocks.yaml`` write them;
``--no-point-files`` is enough; without ``--data``, those three at seed 0, generated into
``--cache`` where not complete there yet). The filters run first: they are the baseline of
the same run.
Targets, by the dataset's scenario name:

- every variant runs to the end and stays under ``--max-rss-gb`` (4) of peak RSS;
- ``paper``: ``isam2-jcbb`` at most ``--paper-cpu-s`` (3) CPU seconds in the estimator
  (metrics.json ``cpu_s``: the machine is shared, so CPU time is gated and wall time printed);
- ``long_1km`` and ``long_3km`` (``LONG``): each graph runs to the end (the run-off guard of
  ``slam/graph/chain.py``), with an SE(2)-aligned ATE no worse than the best filter's;
- ``dense_rocks``: each graph within ``--time-ratio`` (3) times the slowest filter's wall
  time (a variant past it is stopped).

Writes ``benchmarks/results/graph_scale.json`` (``--json`` elsewhere): ``figures``
(``SCENARIO.VARIANT.KEY`` -> number; ``guard_reseeds``: how often a graph's run-off guard
fired), the rows and the targets with their verdicts; exits 1 on
a failed variant or a missed target. ``--keep-rows`` keeps the previous file's rows of the
scenarios and variants this run does not cover (marked ``carried_over``), so one dataset, or
some variants of one, can be rerun alone (a dense rerun of graphs alone keeps the filters' rows,
and the time target is taken against them; ``--limit-s`` then bounds each graph);
``--repeat N`` runs each variant N times and keeps the row of the least CPU time:

    .venv/bin/python -m benchmarks.bench_graph_scale --data runs/paper --keep-rows "why"

    .venv/bin/python -m benchmarks.bench_graph_scale --data runs/paper runs/long_1km \
        runs/dense_rocks
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import ROOT, generated, results_path, write_json

FILTERS = ["ekf-jcbb", "ekf-all-jcbb", "ekf-fej-jcbb", "ekf-all-fej-jcbb"]
GRAPHS = ["isam2-jcbb", "lm-jcbb", "isam2-oracle", "lm-oracle"]
ROVERSLAM = str(Path(sys.executable).with_name("roverslam"))
RESULTS = results_path("graph_scale")
LONG = ("long_1km", "long_3km")  # scenarios/long_1km.yaml, scenarios/long_3km.yaml
# without --data: these datasets (seed 0) in --cache, generated where not complete there
DEFAULT_DATA = [
    ("paper", None),
    ("long_1km", ROOT / "scenarios" / "long_1km.yaml"),
    ("dense_rocks", ROOT / "scenarios" / "dense_rocks.yaml"),
]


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
            mine = [e for e in err if e.startswith("error:") or "error (" in e]
            why = mine[0] if mine else (err[-1] if err else "")
            if (out / "metrics.json").exists():  # the variant's own error, as bench wrote it
                failed = json.loads((out / "metrics.json").read_text()).get("failed") or {}
                why = _short(" ".join(str(failed.get(variant, why)).split()))
            why = f"exit {os.waitstatus_to_exitcode(status)}: {why}"
        if why is None:
            m = json.loads((out / "metrics.json").read_text())
            v = next(iter(m["variants"].values()), None)
            if v is None or v.get("n_steps") != m["dataset"]["frames"]:
                why = f"did not run to the end ({m.get('failed') or m.get('skipped')})"
            else:
                keys = ("runtime_s", "cpu_s", "final_error_m", "ate_se2_rmse_m", "nees_mean")
                row |= {k: v.get(k) for k in keys}
                notes = v.get("notes") or {}
                if "guard_reseeds" in notes:  # the graphs' run-off guard (slam/graph/chain.py)
                    row["guard_reseeds"] = notes["guard_reseeds"]
                    row["guard_epochs"] = notes.get("guard_epochs")
        row["failed"] = why
        return row


def repeated(data: Path, variant: str, extra: list[str], limit_s: float, max_kb: int, n: int):
    """``run_variant`` ``n`` times (one after another): the row of the least CPU time, with
    every run's CPU and wall time (``cpu_s_runs``, ``wall_s_runs``) where ``n`` > 1; the first
    failed run's row where one fails. On a shared machine the load only adds CPU time (cache
    and memory contention), so the least of the repeats is the one nearest the code's own."""
    runs = []
    for _ in range(max(n, 1)):
        r = run_variant(data, variant, extra, limit_s, max_kb)
        if r["failed"]:
            return r
        runs.append(r)
    if len(runs) == 1:
        return runs[0]
    best = min(runs, key=lambda r: r["cpu_s"])
    cpu, wall = [r["cpu_s"] for r in runs], [r["wall_s"] for r in runs]
    return best | {"cpu_s_runs": cpu, "wall_s_runs": wall}


def targets(rows: list[dict], a: argparse.Namespace) -> list[dict]:
    """The scenario targets (module doc) over ``rows``: each with its figures and verdict."""
    out = []
    for name in dict.fromkeys(r["scenario"] for r in rows):
        ok = [r for r in rows if r["scenario"] == name and not r["failed"]]
        filt = [r for r in ok if r["kind"] == "filter"]
        graphs = [r for r in ok if r["kind"] == "graph"]
        if name == "paper":
            for r in (r for r in graphs if r["variant"] == "isam2-jcbb"):
                t = f"paper isam2-jcbb cpu_s <= {a.paper_cpu_s}"
                out.append({"target": t, "value": r["cpu_s"], "met": r["cpu_s"] <= a.paper_cpu_s})
        if name in LONG:
            for r in (r for r in rows if r["scenario"] == name and r["kind"] == "graph"):
                t = f"{name} {r['variant']} runs to the end"
                out.append({"target": t, "value": float(not r["failed"]), "met": not r["failed"]})
        if name in LONG and filt:
            best = min(r["ate_se2_rmse_m"] for r in filt)
            for r in graphs:
                t = f"{name} {r['variant']} ATE SE(2) <= best filter's {best:.3f} m"
                out.append(
                    {"target": t, "value": r["ate_se2_rmse_m"], "met": r["ate_se2_rmse_m"] <= best}
                )
        if name == "dense_rocks" and filt:
            slowest = max(r["wall_s"] for r in filt)
            for r in graphs:
                t = f"dense_rocks {r['variant']} wall <= {a.time_ratio} x slowest filter"
                ratio = r["wall_s"] / slowest
                out.append({"target": t, "value": ratio, "met": ratio <= a.time_ratio})
    return out


def main() -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_graph_scale", description=__doc__.splitlines()[0]
    )
    ap.add_argument(
        "--data", type=Path, nargs="+", help="dataset folders (default: DEFAULT_DATA's, made)"
    )
    ap.add_argument("--cache", type=Path, default=ROOT / "runs" / "graph_scale")
    ap.add_argument("--filters", default=",".join(FILTERS))
    ap.add_argument("--graphs", default=",".join(GRAPHS))
    ap.add_argument("--max-rss-gb", type=float, default=4.0)
    ap.add_argument("--time-ratio", type=float, default=3.0, help="dense: x the slowest filter")
    ap.add_argument("--paper-cpu-s", type=float, default=3.0, help="paper: isam2-jcbb cpu_s")
    ap.add_argument("--limit-s", type=float, default=3600.0, help="any variant's time limit")
    ap.add_argument("--no-slip-model", action="store_true", help="bench --no-slip-model")
    ap.add_argument(
        "--repeat", type=int, default=1, help="runs of each variant: the least CPU time's row"
    )
    ap.add_argument("--json", type=Path, default=RESULTS, help="write the figures here")
    ap.add_argument(
        "--keep-rows",
        nargs="?",
        const="previous run",
        metavar="NOTE",
        help="keep the rows of --json's scenarios and variants this run does not cover, "
        "carried_over NOTE",
    )
    a = ap.parse_args()
    import roverslam.datasets as rd

    extra = ["--no-slip-model"] if a.no_slip_model else []
    max_kb = int(a.max_rss_gb * 2**20)
    rows, bad = [], 0
    for data in a.data or [generated(sc, 0, a.cache / name) for name, sc in DEFAULT_DATA]:
        name = getattr(rd.open(data, scans=False).scenario, "name", "?")
        dense = name == "dense_rocks"
        slowest = 0.0
        for kind, names in (("filter", a.filters), ("graph", a.graphs)):
            for v in [n for n in names.split(",") if n]:
                limit = a.limit_s
                if dense and kind == "graph" and slowest > 0.0:
                    limit = min(limit, a.time_ratio * slowest)
                r = repeated(data, v, extra, limit, max_kb, a.repeat) | {"dataset": str(data)}
                r["scenario"], r["kind"] = name, kind
                if kind == "filter" and not r["failed"]:
                    slowest = max(slowest, r["wall_s"])
                rows.append(r)
                bad += bool(r["failed"])
                status = "ok" if not r["failed"] else f"FAILED: {r['failed']}"
                print(
                    f"{name:12s} {v:18s} {r['wall_s']:7.1f} s wall {r.get('cpu_s') or 0:7.1f} "
                    f"s cpu {r['peak_rss_mib']:7.0f} MiB  ATE {_num(r, 'ate_se2_rmse_m'):7.3f} m"
                    f"  NEES {_num(r, 'nees_mean'):6.2f}  {status}",
                    flush=True,
                )
    earlier = json.loads(a.json.read_text()) if a.keep_rows and a.json.exists() else {}
    old = earlier.get("rows", [])
    rows += carried_over(old, {(r["scenario"], r["variant"]) for r in rows}, a.keep_rows)
    verdicts = targets(rows, a)
    for t in verdicts:
        print(f"{'met' if t['met'] else 'MISSED':6s} {t['target']}: {t['value']:.3f}")
    figures = {
        f"{r['scenario']}.{r['variant']}.{k}": float(r[k])
        for r in rows
        for k in ("wall_s", "cpu_s", "peak_rss_mib", "ate_se2_rmse_m", "nees_mean", "guard_reseeds")
        if isinstance(r.get(k), int | float)
    }
    load = os.getloadavg()
    doc = {"figures": figures, "rows": rows, "targets": verdicts, "load_avg": load}
    if old:  # the kept rows' runs and load averages, then this run's
        loads = earlier.get("load_avg", [])
        loads = [loads] if loads and not isinstance(loads[0], list) else loads
        doc["load_avg"] = [*loads, load]
        doc["runs"] = [*earlier.get("runs", []), " ".join(sys.argv[1:])]
    write_json(a.json, doc)
    return 1 if bad or not all(t["met"] for t in verdicts) else 0


def carried_over(rows: list[dict], covered: set[tuple[str, str]], note: str) -> list[dict]:
    """The ``rows`` of a previous results file whose (scenario, variant) is not in
    ``covered``, each marked ``carried_over`` with ``note`` (its own mark kept where it has
    one)."""
    out = []
    for r in rows:
        if (r.get("scenario"), r.get("variant")) not in covered:
            out.append({**r, "carried_over": r.get("carried_over") or note})
    return out


def _short(why: str) -> str:
    """GTSAM's indeterminate-system message cut to its variable and epoch."""
    sym, at = re.search(r"\(Symbol: (\w+)\)", why), re.search(r"at epoch \d+[^)]*\)", why)
    if sym and at:
        return f"indeterminate system near {sym.group(1)} {at.group(0)}"
    return why[:200]


def _num(r: dict, key: str) -> float:
    v = r.get(key)
    return float(v) if isinstance(v, int | float) else float("nan")


if __name__ == "__main__":
    sys.exit(main())
