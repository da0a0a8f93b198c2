"""The landmark walk over traverse lengths: the FEJ filter and iSAM2 at several walks, on
calibration seeds of the paper's 370 m traverse and of the 3 km one.

``estimation.landmark_walk_m`` (slam/ekf.py; the graphs' chain of a rock's variables,
slam/graph/chain.py) was chosen on paper-length traverses (docs/design/scenario_defaults.md).
This benchmark asks whether its value holds at another length, on datasets that no other
benchmark scores (``roverslam generate`` at seeds 2001 and up): each dataset is run once per
walk by ``roverslam bench --landmark-walk M`` with ``ekf-all-fej-jcbb`` and ``isam2-jcbb`` (the
same observations, association and odometry for both; only the walk changes), and the
figures are the medians over the seeds of the SE(2)-aligned ATE and the mean pose NEES.

Targets (exit 1 on a miss), per scenario: for each variant, its median ATE at the scenario's
own walk within ``--tolerance`` of its best median over the walks (the default is not far
from the best that length allows); and at that walk, the graph's median no worse than the
filter's. Writes ``benchmarks/results/walk_calibration.json``: ``figures``
(``SCENARIO.wNmm.VARIANT.KEY`` medians and ``...sSEED.KEY`` per seed), the rows, the targets.
Datasets are generated into ``--cache`` (``runs/walk_calibration``) where not complete there
yet (``common.generated``); ``--keep-rows`` keeps the rows of ``--json`` whose walk is not run
this time (same bits: each run is seeded).

    OPENBLAS_NUM_THREADS=1 .venv/bin/python -m benchmarks.bench_walk_calibration
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import (
    ROOT,
    earlier_rows,
    generated,
    landmark_walk,
    results_path,
    roverslam,
    walk_mm,
    write_json,
)

# name: (scenario file or None for the paper's, calibration seeds)
SCENARIOS: dict[str, tuple[Path | None, tuple[int, ...]]] = {
    "paper": (None, (2001, 2002, 2003)),
    "long_3km": (ROOT / "scenarios" / "long_3km.yaml", (2001, 2002)),
}
WALKS = (0.0, 0.001, 0.002, 0.003, 0.004, 0.005, 0.007)  # [m]
FILTER, GRAPH = "ekf-all-fej-jcbb", "isam2-jcbb"
KEYS = ("ate_se2_rmse_m", "nees_mean")


def walk_name(m: float) -> str:
    """``wNmm``: a figure key's part for walk ``m`` [m]."""
    return f"w{walk_mm(m)}mm"


def run_walk(data: Path, walk: float) -> dict[str, dict[str, float]]:
    """``{variant: {KEY: value, "wall_s": ...}}`` of one ``roverslam bench`` of both variants on
    ``data`` with landmark walk ``walk`` [m]."""
    with tempfile.TemporaryDirectory(prefix="walk-cal-") as tmp:
        out = Path(tmp) / "bench"
        t0 = time.perf_counter()
        roverslam(
            ["bench", str(data), "--variants", f"{FILTER},{GRAPH}", "--landmark-walk", repr(walk)]
            + ["--no-figures", "--json", "--out", str(out)],
            echo=False,
        )
        wall = time.perf_counter() - t0
        m = json.loads((out / "metrics.json").read_text())
    used = m["options"]["landmark_walk_m"]
    if used != walk:
        raise SystemExit(f"{data}: bench ran landmark walk {used}, not {walk}")
    return {v: {k: float(e[k]) for k in KEYS} | {"wall_s": wall} for v, e in m["variants"].items()}


def summary(rows: list[dict], defaults: dict[str, float], tolerance: float):
    """(figures, targets) of ``rows`` (one per scenario, seed, walk and variant);
    ``defaults``: each scenario's own walk [m]."""
    figures: dict[str, float] = {}
    targets = []
    for scen in dict.fromkeys(r["scenario"] for r in rows):
        med: dict[tuple[str, float], float] = {}
        for walk in sorted({r["walk_m"] for r in rows if r["scenario"] == scen}):
            for v in (FILTER, GRAPH):
                rs = [
                    r for r in rows if (r["scenario"], r["walk_m"], r["variant"]) == (scen, walk, v)
                ]
                if not rs:
                    continue
                base = f"{scen}.{walk_name(walk)}.{v}"
                for k in KEYS:
                    figures[f"{base}.{k}"] = statistics.median(r[k] for r in rs)
                    for r in rs:
                        figures[f"{base}.s{r['seed']}.{k}"] = r[k]
                med[(v, walk)] = figures[f"{base}.ate_se2_rmse_m"]
        d = defaults[scen]
        for v in (FILTER, GRAPH):
            mine = {w: x for (vv, w), x in med.items() if vv == v}
            if d not in mine:
                continue
            best = min(mine, key=mine.get)
            t = (
                f"{scen}: {v} median ATE SE(2) at the scenario's walk {d * 1e3:g} mm within "
                f"{tolerance:.0%} of its best, {mine[best]:.3f} m at {best * 1e3:g} mm"
            )
            targets.append(
                {"target": t, "value": mine[d], "met": mine[d] <= (1 + tolerance) * mine[best]}
            )
        if (FILTER, d) in med and (GRAPH, d) in med:
            g, f = med[(GRAPH, d)], med[(FILTER, d)]
            t = f"{scen}: {GRAPH} median ATE SE(2) <= {FILTER}'s {f:.3f} m at {d * 1e3:g} mm"
            targets.append({"target": t, "value": g, "met": g <= f})
    return figures, targets


def scenario_walk(scenario: Path | None) -> float:
    """The scenario's ``estimation.landmark_walk_m`` [m] (None: the paper's defaults)."""
    from roverslam.datasets.config import Scenario, load_scenario

    sc = Scenario() if scenario is None else load_scenario(scenario)
    return float(sc.estimation.landmark_walk_m)


def kept_rows(path: Path, scenarios: list[str], walks: set[float]) -> list[dict]:
    """The rows of ``path`` (an earlier run's results) of ``scenarios`` at walks not in
    ``walks``."""
    return [
        r
        for r in earlier_rows(path)
        if r.get("scenario") in scenarios and r.get("walk_m") not in walks
    ]


def main() -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_walk_calibration", description=__doc__.splitlines()[0]
    )
    ap.add_argument("--scenarios", default=",".join(SCENARIOS), help="of: " + ", ".join(SCENARIOS))
    ap.add_argument(
        "--walks", default=",".join(repr(w) for w in WALKS), help="[m], comma-separated"
    )
    ap.add_argument("--tolerance", type=float, default=0.10, help="of the best walk's median ATE")
    ap.add_argument("--cache", type=Path, default=ROOT / "runs" / "walk_calibration")
    ap.add_argument("--keep-rows", action="store_true", help="the other walks' rows from --json")
    ap.add_argument("--json", type=Path, default=results_path("walk_calibration"))
    a = ap.parse_args()
    names = [s.strip() for s in a.scenarios.split(",") if s.strip()]
    bad = [s for s in names if s not in SCENARIOS]
    if bad or not names:
        print(f"error: --scenarios: {a.scenarios!r}: one or more of {', '.join(SCENARIOS)}",
              file=sys.stderr)  # fmt: skip
        return 2
    try:
        walks = [landmark_walk(w) for w in a.walks.split(",") if w.strip()]
        if not walks:
            raise ValueError("none given")
    except ValueError as e:
        print(f"error: --walks: {e}", file=sys.stderr)
        return 2
    defaults = {scen: scenario_walk(SCENARIOS[scen][0]) for scen in names}
    rows = kept_rows(a.json, names, set(walks) | set(defaults.values())) if a.keep_rows else []
    for scen in names:
        path, seeds = SCENARIOS[scen]
        for seed in seeds:
            data = generated(path, seed, a.cache / f"{scen}_s{seed}")
            for walk in sorted(set(walks) | {defaults[scen]}):
                for v, e in run_walk(data, walk).items():
                    rows.append({"scenario": scen, "seed": seed, "walk_m": walk, "variant": v} | e)
                    print(
                        f"{scen:9s} seed {seed} walk {walk * 1e3:4g} mm {v:18s} ATE "
                        f"{e['ate_se2_rmse_m']:6.3f} m  NEES {e['nees_mean']:6.2f}",
                        flush=True,
                    )
    figures, targets = summary(rows, defaults, a.tolerance)
    for t in targets:
        print(f"{'met' if t['met'] else 'MISSED':6s} {t['target']}: {t['value']:.3f}")
    doc = {"figures": figures, "rows": rows, "targets": targets, "load_avg": os.getloadavg()}
    write_json(a.json, doc)
    return 0 if all(t["met"] for t in targets) else 1


if __name__ == "__main__":
    sys.exit(main())
