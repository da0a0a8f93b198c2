"""A long traverse over several seeds: the filters and graphs on each seed's dataset, on the
extracted observations and on the paper's ideal sensor, ranked by their median over seeds.

One seed of a kilometres-long traverse says little about which estimator is the better: the
SE(2)-aligned ATE of a 3 km run is set by the low-frequency shape of its drift, which each
seed draws anew, and the best of several filters on one seed is the least of several draws.
This benchmark runs each variant alone (``bench_graph_scale.run_variant``: its own
``roverslam bench`` process, its time and peak RSS) on the datasets of one scenario at
different seeds, and compares each graph with the filter of the best median (the same
observations and association), by the median over the seeds. Beside the extracted
observations it runs the paper's ideal sensor (``--observations ideal``: every rock in
range, white range and bearing noise), which tells whether a miss comes from the estimators
or from what the extractor hands them (the pose NEES of each: a consistent estimator's is
near 3). ``--settings`` can add the extracted observations with other landmark walks,
``walk:M`` [m] (``roverslam bench --landmark-walk M``, for filters and graphs alike; the
setting is named ``walkNmm``; by default none is run beside the scenario's own walk, none),
which asks whether a walk still buys anything at this length; ``--keep-rows`` keeps the rows
of the settings not run this time from ``--json``.

Datasets: ``--data DIR ...`` (each ``roverslam generate SCENARIO --seed S
--no-point-files``), or ``--scenario`` (by default ``scenarios/long_3km.yaml``) at seeds 0 to
``--seeds`` less one (4: the graph and the FEJ filter split three seeds 2-1 one way or the
other within a few per cent, so three cannot rank them), generated into ``--cache``
(``runs/long_seeds``) where not complete there yet; ``scenarios/long_1km.yaml`` with
``--json benchmarks/results/long_seeds_1km.json`` ranks the 1.1 km traverse the same way.
Targets (exit 1 on a miss), for each observation setting: each graph's median ATE SE(2) no
worse than the best filter's median. Writes ``benchmarks/results/long_seeds.json``:
``figures`` (``OBS.VARIANT.KEY`` medians, and ``OBS.VARIANT.sSEED.KEY`` per seed), the rows
and the targets.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python -m benchmarks.bench_long_seeds
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

from benchmarks.bench_graph_scale import run_variant
from benchmarks.common import (
    ROOT,
    earlier_rows,
    generated,
    landmark_walk,
    results_path,
    walk_mm,
    write_json,
)

FILTERS = ["ekf-all-jcbb", "ekf-fej-jcbb", "ekf-all-fej-jcbb"]
GRAPHS = ["isam2-jcbb", "lm-jcbb"]
IDEAL = ["ekf-all-fej-jcbb", "isam2-jcbb"]  # the paper's sensor: the best filter and iSAM2
KEYS = ("ate_se2_rmse_m", "nees_mean", "cpu_s", "wall_s", "peak_rss_mib")
SCENARIO = ROOT / "scenarios" / "long_3km.yaml"
DEFAULT_SETTINGS = "extracted,ideal"  # what docs/results.md quotes


def datasets(a: argparse.Namespace) -> list[Path]:
    """``--data``, or ``--scenario``'s seeds generated into ``--cache`` where not complete
    there yet (``common.generated``)."""
    if a.data:
        return list(a.data)
    sc = a.scenario
    return [generated(sc, s, a.cache / f"{sc.stem}_s{s}") for s in range(a.seeds)]


def _seed(data: Path) -> int:
    import roverslam.datasets as rd

    return int(rd.open(data, scans=False).manifest.get("seed", 0))


def summary(rows: list[dict]) -> tuple[dict[str, float], list[dict]]:
    """The figures (medians over seeds, and each seed's) and the targets of ``rows``."""
    figures: dict[str, float] = {}
    targets = []
    for obs in dict.fromkeys(r["observations"] for r in rows):
        mine = [r for r in rows if r["observations"] == obs and not r["failed"]]
        med: dict[str, float] = {}
        for v in dict.fromkeys(r["variant"] for r in mine):
            rs = [r for r in mine if r["variant"] == v]
            for k in KEYS:
                vals = [float(r[k]) for r in rs if isinstance(r.get(k), int | float)]
                if vals:
                    figures[f"{obs}.{v}.{k}"] = statistics.median(vals)
                for r in rs:
                    if isinstance(r.get(k), int | float):
                        figures[f"{obs}.{v}.s{r['seed']}.{k}"] = float(r[k])
            figures[f"{obs}.{v}.seeds"] = float(len(rs))
            med[v] = figures.get(f"{obs}.{v}.ate_se2_rmse_m", float("nan"))
        filt = {v: m for v, m in med.items() if not v.startswith(("isam2", "lm"))}
        if not filt:
            continue
        best = min(filt, key=filt.get)
        for v in (v for v in med if v not in filt):
            t = f"{obs}: {v} median ATE SE(2) <= {best}'s {filt[best]:.3f} m"
            targets.append({"target": t, "value": med[v], "met": med[v] <= filt[best]})
        n_all = {r["variant"] for r in rows if r["observations"] == obs}
        for v in sorted(n_all - set(med)):
            targets.append({"target": f"{obs}: {v} runs to the end", "value": 0.0, "met": False})
    return figures, targets


def settings(spec: str, extracted: str, ideal: str) -> list[tuple[str, list[str], str]]:
    """(name, ``roverslam bench`` options, variants) of each setting in ``spec``: extracted,
    ideal, or ``walk:M`` (the extracted observations with landmark walk M [m], named
    ``walkNmm``); ValueError naming a bad entry."""
    runs = []
    for item in (x.strip() for x in spec.split(",") if x.strip()):
        if item == "extracted":
            runs.append(("extracted", [], extracted))
        elif item == "ideal":
            runs.append(("ideal", ["--observations", "ideal"], ideal))
        elif item.startswith("walk:"):
            try:
                m = landmark_walk(item[5:])
            except ValueError as e:
                raise ValueError(f"{item!r}: {e}") from None
            runs.append((f"walk{walk_mm(m)}mm", ["--landmark-walk", repr(m)], extracted))
        else:
            raise ValueError(f"{item!r} is not extracted, ideal or walk:M")
    return runs


def kept_rows(path: Path, running: set[str]) -> list[dict]:
    """The rows of ``path`` (an earlier run's results) of the settings not in ``running``."""
    return [r for r in earlier_rows(path) if r.get("observations") not in running]


def main() -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_long_seeds", description=__doc__.splitlines()[0]
    )
    ap.add_argument("--data", type=Path, nargs="+", help="datasets of one scenario")
    ap.add_argument("--seeds", type=int, default=5, help="without --data: seeds 0..N-1")
    ap.add_argument("--scenario", type=Path, default=SCENARIO, help="without --data: its seeds")
    ap.add_argument("--cache", type=Path, default=ROOT / "runs" / "long_seeds")
    ap.add_argument("--filters", default=",".join(FILTERS))
    ap.add_argument("--graphs", default=",".join(GRAPHS))
    ap.add_argument("--ideal", default=",".join(IDEAL), help="variants on the ideal sensor")
    ap.add_argument("--max-rss-gb", type=float, default=4.0)
    ap.add_argument("--limit-s", type=float, default=3600.0, help="any variant's time limit")
    ap.add_argument(
        "--settings", default=DEFAULT_SETTINGS, help="extracted, ideal, walk:M (comma-separated)"
    )
    ap.add_argument("--keep-rows", action="store_true", help="the other settings' from --json")
    ap.add_argument("--json", type=Path, default=results_path("long_seeds"))
    a = ap.parse_args()
    max_kb = int(a.max_rss_gb * 2**20)
    try:
        runs = settings(a.settings, f"{a.filters},{a.graphs}", a.ideal)
    except ValueError as e:
        print(f"error: --settings: {e}", file=sys.stderr)
        return 2
    rows = kept_rows(a.json, {obs for obs, _, _ in runs}) if a.keep_rows else []
    for data in datasets(a):
        seed = _seed(data)
        for obs, extra, names in runs:
            for v in [n for n in names.split(",") if n]:
                r = run_variant(data, v, extra, a.limit_s, max_kb)
                r |= {"dataset": str(data), "seed": seed, "observations": obs}
                rows.append(r)
                status = "ok" if not r["failed"] else f"FAILED: {r['failed']}"
                print(
                    f"seed {seed} {obs:9s} {v:18s} {r['wall_s']:7.1f} s wall "
                    f"{r.get('cpu_s') or 0:7.1f} s cpu {r['peak_rss_mib']:6.0f} MiB  ATE "
                    f"{r.get('ate_se2_rmse_m') or float('nan'):6.3f} m  NEES "
                    f"{r.get('nees_mean') or float('nan'):6.2f}  {status}",
                    flush=True,
                )
    figures, targets = summary(rows)
    for t in targets:
        print(f"{'met' if t['met'] else 'MISSED':6s} {t['target']}: {t['value']:.3f}")
    doc = {"figures": figures, "rows": rows, "targets": targets, "load_avg": os.getloadavg()}
    write_json(a.json, doc)
    bad = any(r["failed"] for r in rows)
    return 1 if bad or not all(t["met"] for t in targets) else 0


if __name__ == "__main__":
    sys.exit(main())
