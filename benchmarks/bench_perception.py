"""Perception against the point labels: ground segmentation (ours beside Patchwork++) and rock
detection (ours beside Euclidean clustering), with time per scan, on three settings:

- ``paper``: the seed paper's scenario and LIDAR preset (``Scenario()``);
- ``ci``: ``scenarios/ci.yaml`` (VLP-16, 720 columns);
- ``rough``: ``ci`` with ``site.roughness_m`` 0.4 and ``site.slope_deg`` 12.

Scans are rendered along each scenario's straight start -> target line (``--scans`` of them,
ends included; ``roverslam.perceive.scenario_scans``), levelled by the rover's true roll and
pitch. Every method gets the same scans, one after the other, each timed per scan (the best
of 3 runs, after one warm-up run).

Targets (exit 1 on a miss): our ground F1 >= 0.98 on each setting (``ours-ground``, the
chain's; ``ours-ground-fine``, the same on a 0.5 m grid, is printed beside); its
median time per scan no more than Patchwork++'s on the same scans (printed always, gated only
when ``pypatchworkpp`` is installed). Rock recall by the number of returns a rock received is
printed and written, not gated. Writes ``benchmarks/results/perception.json``.

    .venv/bin/python benchmarks/bench_perception.py [--scans 12] [--settings paper,ci,rough]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from roverslam.datasets.config import Scenario, load_scenario, scenario_from_dict

from roverslam.perceive import run_methods as run
from roverslam.perceive import scenario_scans, summarise_methods
from roverslam.perception_methods import registry

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "perception.json"
GROUND_F1_MIN = 0.98
METHODS = ("ours-ground", "ours-ground-coarse", "patchworkpp", "ours-rocks", "euclidean")


def settings() -> dict[str, Scenario]:
    ci = load_scenario(ROOT / "scenarios" / "ci.yaml")
    data = ci.model_dump(mode="json")
    data["site"] |= {"roughness_m": 0.4, "slope_deg": 12.0}
    data["name"] = "ci-rough"
    return {"paper": Scenario(), "ci": ci, "rough": scenario_from_dict(data, "ci-rough")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scans", type=int, default=12, help="scans per setting")
    ap.add_argument("--settings", default="paper,ci,rough")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    reg = registry()
    specs = [reg[n] for n in METHODS]
    chosen = settings()
    results, misses = {}, []
    for name in args.settings.split(","):
        sc = chosen[name]
        t0 = time.perf_counter()
        scans = list(scenario_scans(sc, args.scans, seed=0))
        render_s = time.perf_counter() - t0
        scores, skipped = run(scans, specs, repeat=3)
        m = summarise_methods(scores, skipped, specs)
        flat = m["variants"]
        results[name] = {
            "scenario": sc.name,
            "preset": scans[0].model.name,
            "scans": len(scans),
            "points_per_scan": sum(len(s.scan) for s in scans) / len(scans),
            "render_s": render_s,
            "variants": flat,
            "skipped": skipped,
            "rock_recall_by_returns": {
                n: m["methods"][n]["detection"]["by_returns"]
                for n in METHODS
                if n in m["methods"] and "detection" in m["methods"][n]
            },
        }
        print(
            f"{name} ({sc.name}, {scans[0].model.name}, {len(scans)} scans, "
            f"{results[name]['points_per_scan']:,.0f} returns/scan)",
            flush=True,
        )
        for n, row in flat.items():
            if row["kind"] == "ground":
                print(
                    f"  {n:12s} ground F1 {row['ground_f1']:.4f}  precision "
                    f"{row['ground_precision']:.4f}  recall {row['ground_recall']:.4f}  "
                    f"{row['time_ms_median']:7.2f} ms/scan"
                )
            else:
                by = results[name]["rock_recall_by_returns"][n]
                cells = "  ".join(
                    f"{r['lo']}{'-' + str(r['hi'] - 1) if r['hi'] else '+'}: "
                    + ("n/a" if r["recall"] is None else f"{r['recall']:.2f}")
                    + f" ({r['rocks']})"
                    for r in by
                )
                prec = row["rock_precision"]
                print(
                    f"  {n:12s} rock recall by returns {cells}; precision "
                    f"{'n/a' if prec is None else f'{prec:.3f}'}  "
                    f"{row['time_ms_median']:7.2f} ms/scan"
                )
        for n, why in skipped.items():
            print(f"  {n:12s} skipped: {why}")
        ours = flat["ours-ground"]
        if ours["ground_f1"] is None or ours["ground_f1"] < GROUND_F1_MIN:
            misses.append(f"{name}: ground F1 {ours['ground_f1']} < {GROUND_F1_MIN}")
        pw = flat.get("patchworkpp")
        if pw is not None:
            ratio = ours["time_ms_median"] / pw["time_ms_median"]
            print(f"  time per scan, ours / Patchwork++: {ratio:.2f}")
            if ratio > 1.0:
                misses.append(
                    f"{name}: ours {ours['time_ms_median']:.2f} ms/scan > Patchwork++ "
                    f"{pw['time_ms_median']:.2f} ms/scan"
                )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(f".{args.out.name}.tmp")
    tmp.write_text(json.dumps({"settings": results, "misses": misses}, indent=2) + "\n")
    tmp.replace(args.out)
    print(f"-> {args.out}")
    for m in misses:
        print(f"MISSED {m}")
    return 1 if misses else 0


if __name__ == "__main__":
    sys.exit(main())
