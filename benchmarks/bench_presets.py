"""Every LIDAR preset served: the paper traverse generated with each preset and benched with
the landmark variants, through the commands a user runs:

    roverslam generate SCENARIO --out DIR/data --workers 1 --no-point-files
    roverslam bench DIR/data --variants dr,ekf-jcbb,isam2-jcbb,ekf-all-fej-jcbb --no-figures \
        --out DIR/bench

where SCENARIO is the paper's scenario with ``sensors.lidar.preset`` set (the range and noise
fields stay the paper's, as ``scenarios/suites/lidars.yaml`` does). Printed and written per
preset: extracted observations over the traverse and per scan, and each landmark variant's
origin-aligned final error and SE(2)-aligned ATE.

Also per preset, what its beam table allows: ``--scans`` scans rendered along the paper's
straight start -> target line (``roverslam.perceive.scenario_scans``, seed 0, with the
preset), each rock's returns counted from the point labels and the extractor (``ours-rocks``
of ``roverslam.perception_methods``) scored on them: the rocks a scan that took at least 5
returns (the fewest from which the extractor fits more than one ring's arc) and its recall
by the returns a rock received. A preset whose rings are sparser where the far rocks lie
gives fewer observations from the same site; these figures tell that from an extractor
that serves it worse.

Beside the extracted observations, each of ``--detectors`` (rock detectors of the perception
registry; by default ``ours-rocks-low-clutter``, the extractor with its low-clutter tests) is
benched on its own detections in the same scans (``roverslam bench DIR/data --observations
rocks:NAME``; the datasets then keep their point files).

Targets (exit 1 on a miss), for the extracted observations and for each detector: OS1-128
gives at least as many observations as the paper preset's extracted ones, and every landmark
variant's SE(2)-aligned ATE within 1.5 times the paper preset's (extracted; floored at
0.02 m, the scale of one near rock's centre error; ATE, not the origin-aligned final error,
because the start pose drawn from P0 moves the latter). VLP-16 and HDL-64E are reported
beside, not gated. Writes ``benchmarks/results/presets.json``.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python -m benchmarks.bench_presets [--presets ...] \
        [--keep DIR] [--scans 19] [--detectors ours-rocks-low-clutter]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from benchmarks.common import finish, results_path, roverslam

RESULTS = results_path("presets")
VARIANTS = ("ekf-jcbb", "isam2-jcbb", "ekf-all-fej-jcbb")
DETECTORS = ("ours-rocks-low-clutter",)  # benched beside the extracted observations
ERROR_RATIO_MAX, ERROR_FLOOR_M = 1.5, 0.02
MIN_RETURNS = 5  # a rock's returns from which the extractor fits more than one ring's arc


def returns_population(preset: str, scans: int) -> dict:
    """What ``preset``'s beam table allows on the paper site: rocks a scan with at least
    ``MIN_RETURNS`` returns, and the extractor's recall by the returns a rock received."""
    from roverslam.datasets.config import Scenario

    from roverslam.perceive import run_methods, scenario_scans, summarise_methods
    from roverslam.perception_methods import registry

    spec = registry()["ours-rocks"]
    rendered = list(scenario_scans(Scenario(), scans, seed=0, preset=preset))
    scores, skipped = run_methods(rendered, [spec])
    det = summarise_methods(scores, skipped, [spec])["methods"]["ours-rocks"]["detection"]
    rows = det["by_returns"]
    many = [r for r in rows if r["lo"] >= MIN_RETURNS]
    n_many = sum(r["rocks"] for r in many)
    found = sum(r["rocks"] * (r["recall"] or 0.0) for r in many)
    return {
        "scans": len(rendered),
        "rocks_min_returns_per_scan": n_many / max(len(rendered), 1),
        "rock_recall_min_returns": found / n_many if n_many else None,
        "by_returns": rows,
    }


def run_preset(preset: str, work: Path, detectors: tuple[str, ...] = ()) -> dict:
    """Generate and bench the paper traverse with ``preset``; its figures. Each of
    ``detectors`` (rock detectors of the perception registry) is benched beside, on its own
    detections in the same scans (``bench --observations rocks:NAME``; the dataset then keeps
    its point files)."""
    import roverslam.datasets as rd

    work.mkdir(parents=True, exist_ok=True)
    yaml = work / "scenario.yaml"
    yaml.write_text(f"name: paper-{preset}\nsensors:\n  lidar:\n    preset: {preset}\n")
    data, bench = work / "data", work / "bench"
    gen = ["generate", str(yaml), "--out", str(data), "--workers", "1"]
    roverslam([*gen, *([] if detectors else ["--no-point-files"]), "--force"], echo=False)
    variants = ",".join(("dr", *VARIANTS))
    cmd = ["bench", str(data), "--variants", variants, "--no-figures", "--force"]
    roverslam([*cmd, "--out", str(bench)], echo=False)
    ds = rd.open(data, scans=False)
    n_obs = sum(len(ds[i].observations) for i in range(len(ds)))
    metrics = json.loads((bench / "metrics.json").read_text())["variants"]
    out = {
        "frames": len(ds),
        "observations": n_obs,
        "observations_per_scan": n_obs / max(len(ds), 1),
        "variants": _errors(metrics),
        "detectors": {},
    }
    for det in detectors:
        where = work / f"bench_{det}"
        roverslam([*cmd, "--out", str(where), "--observations", f"rocks:{det}"], echo=False)
        m = json.loads((where / "metrics.json").read_text())
        n = int(m["options"]["detector"]["detections"])
        out["detectors"][det] = {
            "observations": n,
            "observations_per_scan": n / max(len(ds), 1),
            "variants": _errors(m["variants"]),
        }
    return out


def _errors(metrics: dict) -> dict:
    """Each landmark variant's origin-aligned final error and ATE SE(2) from metrics.json."""
    return {
        v: {k: metrics[v].get(k) for k in ("final_error_origin_m", "ate_se2_rmse_m")}
        for v in VARIANTS
        if v in metrics
    }


def _os1_misses(ref: dict, os1: dict, what: str) -> list[str]:
    """The targets on OS1-128's figures ``os1`` against the paper preset's extracted ``ref``."""
    misses = []
    if os1["observations"] < ref["observations"]:
        misses.append(f"{what} {os1['observations']} < paper {ref['observations']} obs")
    for v, row in os1["variants"].items():
        limit = ERROR_RATIO_MAX * max(ref["variants"][v]["ate_se2_rmse_m"], ERROR_FLOOR_M)
        if not row["ate_se2_rmse_m"] <= limit:
            misses.append(f"{what} {v} ATE SE(2) {row['ate_se2_rmse_m']:.3f} > {limit:.3f} m")
    return misses


def main() -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_presets", description=__doc__.splitlines()[0]
    )
    ap.add_argument("--presets", default="paper,OS1-128,VLP-16,HDL-64E")
    ap.add_argument("--keep", type=Path, default=None, help="keep the datasets in this folder")
    ap.add_argument("--scans", type=int, default=19, help="scans a preset for its population")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument(
        "--detectors", default=",".join(DETECTORS), help="rock detectors benched beside ('': none)"
    )
    args = ap.parse_args()
    presets = args.presets.split(",")
    detectors = tuple(d for d in args.detectors.split(",") if d)
    with tempfile.TemporaryDirectory() as tmp:
        base = args.keep or Path(tmp)
        res = {}
        for p in presets:
            res[p] = run_preset(p, base / p, detectors)
            r = res[p]
            r["population"] = pop = returns_population(p, args.scans)
            errs = "  ".join(
                f"{v} {row['final_error_origin_m']:.2f} m (ATE {row['ate_se2_rmse_m']:.3f})"
                for v, row in r["variants"].items()
            )
            print(
                f"{p:8s} {r['observations']:6d} observations, {r['observations_per_scan']:.1f}"
                f"/scan; final error {errs}; rocks with >= {MIN_RETURNS} returns "
                f"{pop['rocks_min_returns_per_scan']:.1f}/scan, recall "
                f"{pop['rock_recall_min_returns'] or 0.0:.2f}",
                flush=True,
            )
            for det, d in r["detectors"].items():
                print(f"{'':8s} {det}: {d['observations']:6d} observations", flush=True)
    misses = []
    if "paper" in res and "OS1-128" in res:
        ref, os1 = res["paper"], res["OS1-128"]
        misses += _os1_misses(ref, os1, "OS1-128")
        for det, d in os1["detectors"].items():
            misses += _os1_misses(ref, d, f"OS1-128 with {det}")
    figures = {f"{p}.observations_per_scan": r["observations_per_scan"] for p, r in res.items()}
    for p, r in res.items():
        for k in ("rocks_min_returns_per_scan", "rock_recall_min_returns"):
            if r["population"][k] is not None:
                figures[f"{p}.{k}"] = float(r["population"][k])
    for p, r in res.items():
        for v, row in r["variants"].items():
            for k, x in row.items():
                if isinstance(x, (int, float)):
                    figures[f"{p}.{v}.{k}"] = float(x)
        for det, d in r["detectors"].items():
            figures[f"{p}.{det}.observations_per_scan"] = d["observations_per_scan"]
            for v, row in d["variants"].items():
                for k, x in row.items():
                    if isinstance(x, (int, float)):
                        figures[f"{p}.{det}.{v}.{k}"] = float(x)
    return finish(
        args.out, {"figures": figures, "presets": res, "misses": misses}, misses, indent=2
    )


if __name__ == "__main__":
    sys.exit(main())
