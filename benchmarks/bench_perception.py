"""Perception against the point labels: ground segmentation (ours beside Patchwork++) and rock
detection (ours, and ours with its low-clutter tests, beside Euclidean clustering), with time
per scan, on five settings:

- ``paper``: the seed paper's scenario and LIDAR preset (``Scenario()``);
- ``ci``: ``scenarios/ci.yaml`` (VLP-16, 720 columns);
- ``rough``: ``ci`` with ``site.roughness_m`` 0.4 and ``site.slope_deg`` 12;
- ``rocky``: ``scenarios/rocky_slope.yaml`` (18 deg, 0.3 m relief, 150 rocks, HDL-64E);
- ``far``: ``scenarios/long_3km.yaml`` (the paper's rover, soil and preset on a 3 km line):
  the same sensor over rocks at every range out to 80 m, where one or two columns hit a rock.

Scans are rendered along each scenario's straight start -> target line (``--scans`` of them,
ends included; ``roverslam.perceive.scenario_scans``; 40 by default, so that each gated figure
rests on a hundred detections or more: a mean NEES over 100 has a standard error of about 0.2,
a third of the band's width, and a precision of 0.99 says nothing below a hundred), levelled
by the rover's true roll and pitch. Every method gets the same scans, one after the other,
each timed per scan (the best of 3 runs, after one warm-up run; wall clock, default threads).

Targets on every setting (exit 1 on a miss):
- ground: ``ours-ground`` F1 >= 0.98, its median time per scan no more than Patchwork++'s on
  the same scans (gated when ``pypatchworkpp`` is installed; ``ours-ground-coarse``, the same
  pyramid from 1 m cells, is printed beside);
- rocks (``ours-rocks`` and ``ours-rocks-low-clutter``, each): recall >= 0.9 of the rocks
  with >= 10 returns and >= 0.6 of those with 5-9, precision >= 0.99 (detections within
  80 m matched to a rock), and the mean NEES of the matched detections' covariance inside
  the chi^2_2 0.999 gate in [1.7, 2.3] (the calibration band of bench_extraction_noise.py).
  A target on fewer than 5 rocks is printed, not gated.

Writes ``benchmarks/results/perception.json``: per setting every method's pooled figures,
recall by the number of returns (1-4, 5-9, 10-19, >= 20), the mean range error and the NEES
by range (inside the gate, and the share beyond it: ``perception.scoring.nees_by_range``),
and a top-level ``figures`` mapping (``SETTING.METHOD.FIGURE`` -> number).

    OPENBLAS_NUM_THREADS=1 .venv/bin/python -m benchmarks.bench_perception [--scans 40] \
        [--settings paper,ci,rough,rocky,far]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from roverslam.datasets.config import Scenario, load_scenario, scenario_from_dict

from benchmarks.common import ROOT, finish, results_path
from roverslam.perceive import run_methods as run
from roverslam.perceive import scenario_scans, summarise_methods
from roverslam.perception_methods import registry

RESULTS = results_path("perception")
GROUND_F1_MIN = 0.98
RECALL_10PLUS_MIN, RECALL_5_9_MIN, PRECISION_MIN = 0.9, 0.6, 0.99
NEES_BAND = (1.7, 2.3)
MIN_ROCKS_GATED = 5
ROCK_GATED = ("ours-rocks", "ours-rocks-low-clutter")  # the rock targets' methods
METHODS = (
    "ours-ground",
    "ours-ground-coarse",
    "patchworkpp",
    "ours-rocks",
    "ours-rocks-low-clutter",
    "euclidean",
)


def settings() -> dict[str, Scenario]:
    ci = load_scenario(ROOT / "scenarios" / "ci.yaml")
    data = ci.model_dump(mode="json")
    data["site"] |= {"roughness_m": 0.4, "slope_deg": 12.0}
    data["name"] = "ci-rough"
    return {
        "paper": Scenario(),
        "ci": ci,
        "rough": scenario_from_dict(data, "ci-rough"),
        "rocky": load_scenario(ROOT / "scenarios" / "rocky_slope.yaml"),
        "far": load_scenario(ROOT / "scenarios" / "long_3km.yaml"),
    }


def _fmt(v: float | None, digits: int = 2) -> str:
    return "n/a" if v is None else f"{v:.{digits}f}"


def print_setting(name: str, res: dict) -> None:
    print(
        f"{name} ({res['scenario']}, {res['preset']}, {res['scans']} scans, "
        f"{res['points_per_scan']:,.0f} returns/scan)",
        flush=True,
    )
    for n, row in res["variants"].items():
        if row["kind"] == "ground":
            print(
                f"  {n:18s} ground F1 {row['ground_f1']:.4f}  precision "
                f"{row['ground_precision']:.4f}  recall {row['ground_recall']:.4f}  "
                f"{row['time_ms_median']:7.2f} ms/scan"
            )
            continue
        cells = "  ".join(
            f"{r['lo']}{'-' + str(r['hi'] - 1) if r['hi'] else '+'}: {_fmt(r['recall'])}"
            f" ({r['rocks']})"
            for r in res["rock_recall_by_returns"][n]
        )
        bias = "  ".join(
            f"{r['lo']:g}-{r['hi']:g}: {1e3 * r['range_error_mean_m']:+.1f}"
            for r in res["range_error_by_range"][n]
            if r["range_error_mean_m"] is not None
        )
        tails = "  ".join(
            f"{r['lo']:g}-{r['hi']:g}: {_fmt(r['nees_mean_in_gate'])} / {_fmt(r['beyond_gate'], 3)}"
            f" ({r['detections']})"
            for r in res["nees_by_range"][n]
            if r["detections"]
        )
        print(
            f"  {n:18s} rock recall by returns {cells}; precision "
            f"{_fmt(row['rock_precision'], 3)}; NEES in gate {_fmt(row['nees_mean_in_gate'])}"
            f"  {row['time_ms_median']:7.2f} ms/scan\n  {'':18s} mean range error [mm] by range "
            f"[m]: {bias}\n  {'':18s} NEES in gate / share beyond it by range [m]: {tails}"
        )
    for n, why in res["skipped"].items():
        print(f"  {n:18s} skipped: {why}")


def _gate(misses: list[str], what: str, got: float | None, ok: bool, rocks: int | None) -> None:
    """Record a miss unless ``ok``; a figure over fewer than MIN_ROCKS_GATED rocks is shown."""
    if rocks is not None and rocks < MIN_ROCKS_GATED:
        print(f"  (not gated: {what} over {rocks} rocks)")
    elif got is None or not ok:
        misses.append(f"{what}: {_fmt(got, 4)}")


def _at_least(misses: list[str], what: str, got: float | None, floor: float, rocks: int | None):
    """``_gate`` of ``got >= floor``, the floor named after ``what``."""
    _gate(misses, f"{what} (>= {floor})", got, got is not None and got >= floor, rocks)


def _rock_misses(name: str, res: dict, method: str) -> list[str]:
    """The rock targets of the module doc for ``method`` on one setting: the misses, named."""
    misses: list[str] = []
    rocks = res["variants"][method]
    by = {r["lo"]: r for r in res["rock_recall_by_returns"][method]}
    n10 = by[10]["rocks"] + by[20]["rocks"]
    r10 = rocks["rock_recall_10plus_returns"]
    _at_least(misses, f"{name}: rock recall, >= 10 returns", r10, RECALL_10PLUS_MIN, n10)
    r5 = by[5]["recall"]
    _at_least(misses, f"{name}: rock recall, 5-9 returns", r5, RECALL_5_9_MIN, by[5]["rocks"])
    p = rocks["rock_precision"]
    _at_least(misses, f"{name}: rock precision", p, PRECISION_MIN, None)
    nees = rocks["nees_mean_in_gate"]
    ok = nees is not None and NEES_BAND[0] <= nees <= NEES_BAND[1]
    _gate(misses, f"{name}: rock NEES in the gate (in {NEES_BAND})", nees, ok, None)
    return misses


def check(name: str, res: dict) -> list[str]:
    """The targets of the module doc on one setting's results: the misses, named."""
    misses: list[str] = []
    flat = res["variants"]
    ours = flat["ours-ground"]
    f1 = ours["ground_f1"]
    _at_least(misses, f"{name}: ground F1", f1, GROUND_F1_MIN, None)
    pw = flat.get("patchworkpp")
    if pw is not None:
        ratio = ours["time_ms_median"] / pw["time_ms_median"]
        res["ground_time_ratio_vs_patchworkpp"] = ratio
        print(f"  ground time per scan, ours / Patchwork++: {ratio:.2f}")
        _gate(
            misses, f"{name}: ground ms/scan ours / Patchwork++ (<= 1)", ratio, ratio <= 1.0, None
        )
    for method in ROCK_GATED:
        if method in flat:
            misses += _rock_misses(
                name if method == "ours-rocks" else f"{name}: {method}", res, method
            )
    return misses


def figures(results: dict) -> dict[str, float]:
    """``SETTING.METHOD.FIGURE`` -> number for the docs (finite numbers only)."""
    keys = (
        "ground_f1",
        "ground_precision",
        "ground_recall",
        "time_ms_median",
        "rock_recall",
        "rock_precision",
        "rock_recall_5_9_returns",
        "rock_recall_10plus_returns",
        "nees_mean_in_gate",
        "centre_error_median_m",
    )
    out = {}
    for s, res in results.items():
        for m, row in res["variants"].items():
            for k in keys:
                v = row.get(k)
                if isinstance(v, (int, float)) and math.isfinite(v):
                    out[f"{s}.{m}.{k}"] = float(v)
        for m, rows in res.get("range_error_by_range", {}).items():
            for r in rows:
                v = r.get("range_error_mean_m")
                if v is not None:
                    out[f"{s}.{m}.range_error_mean_m_{r['lo']:g}_{r['hi']:g}"] = float(v)
        for m, rows in res.get("nees_by_range", {}).items():
            for r in rows:
                for k in ("nees_mean_in_gate", "beyond_gate"):
                    if r.get(k) is not None:
                        out[f"{s}.{m}.{k}_{r['lo']:g}_{r['hi']:g}"] = float(r[k])
        for m, rows in res.get("rock_recall_by_returns", {}).items():
            for r in rows:
                hi = "plus" if r["hi"] is None else str(r["hi"] - 1)
                if r.get("recall") is not None:
                    out[f"{s}.{m}.rock_recall_{r['lo']}_{hi}_returns"] = float(r["recall"])
        if "ground_time_ratio_vs_patchworkpp" in res:
            out[f"{s}.ground_time_ratio_vs_patchworkpp"] = res["ground_time_ratio_vs_patchworkpp"]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_perception", description=__doc__.splitlines()[0]
    )
    ap.add_argument("--scans", type=int, default=40, help="scans per setting")
    ap.add_argument("--settings", default="paper,ci,rough,rocky,far")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    reg = registry()
    specs = [reg[n] for n in METHODS]
    chosen = settings()
    bad = [n for n in args.settings.split(",") if n not in chosen]
    if bad:
        print(f"--settings: unknown {', '.join(bad)} (known: {', '.join(chosen)})")
        return 2
    results, misses = {}, []
    for name in args.settings.split(","):
        sc = chosen[name]
        t0 = time.perf_counter()
        scans = list(scenario_scans(sc, args.scans, seed=0))
        render_s = time.perf_counter() - t0
        scores, skipped = run(scans, specs, repeat=3)
        m = summarise_methods(scores, skipped, specs)
        detection = {
            n: m["methods"][n]["detection"]
            for n in METHODS
            if n in m["methods"] and "detection" in m["methods"][n]
        }
        results[name] = {
            "scenario": sc.name,
            "preset": scans[0].model.name,
            "scans": len(scans),
            "points_per_scan": sum(len(s.scan) for s in scans) / len(scans),
            "render_s": render_s,
            "variants": m["variants"],
            "skipped": skipped,
            "rock_recall_by_returns": {n: d["by_returns"] for n, d in detection.items()},
            "range_error_by_range": {n: d["by_range"] for n, d in detection.items()},
            "nees_by_range": {n: d["nees_by_range"] for n, d in detection.items()},
        }
        print_setting(name, results[name])
        misses += check(name, results[name])
    body = {"figures": figures(results), "settings": results, "misses": misses}
    return finish(args.out, body, misses, indent=2)


if __name__ == "__main__":
    sys.exit(main())
