"""What a rock detector buys the estimators: the paper traverse at several seeds, each seed's
scans re-detected by each detector of the perception registry and benched with the landmark
variants on what it found, through the commands a user runs:

    roverslam generate --seed S --out CACHE/paper_sS          (with the scans' point files)
    roverslam bench CACHE/paper_sS --observations rocks:DETECTOR --variants VARIANTS \\
        --no-figures --out DIR/DETECTOR_sS

Each variant gets the same odometry, IMU and start pose on every detector (the bench's seed);
only the observations differ, and ``metrics.json`` records the detector and its options. The
datasets are made once into ``--cache`` (``runs/detector_chain``) and reused while their
manifest says they are complete, with point files, and made by this extractor
(``common.generated``).
Per detector: its observations over the traverse and per scan; per detector and variant, the
median over the seeds of the SE(2)-aligned ATE (the ranking metric: the start pose drawn from
P0 moves the origin-aligned errors), the origin-aligned final error and the pose NEES, and
each seed's.

Targets (exit 1 on a miss): ``ours-rocks-low-clutter`` gives at least ``--per-scan-min`` (10
by default) observations a scan over the seeds, and each variant's median ATE SE(2) on its
observations is no worse than on ``ours-rocks``'s. Writes
``benchmarks/results/detector_chain.json``.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python -m benchmarks.bench_detector_chain [--seeds 5] \\
        [--detectors ours-rocks,ours-rocks-low-clutter] [--variants ...]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

from benchmarks.common import ROOT, finish, generated, results_path, roverslam

RESULTS = results_path("detector_chain")
DETECTORS = ("ours-rocks", "ours-rocks-low-clutter")
VARIANTS = ("ekf-jcbb", "ekf-fej-jcbb", "ekf-all-fej-jcbb", "isam2-jcbb")
BASELINE, CANDIDATE = DETECTORS
PER_SCAN_MIN = 10.0
KEYS = ("ate_se2_rmse_m", "final_error_origin_m", "nees_mean", "observations_associated")


def bench(data: Path, detector: str, variants: list[str], out: Path) -> dict:
    """``roverslam bench`` of ``variants`` on ``data`` with ``detector``'s observations: its
    metrics.json."""
    roverslam(
        [
            "bench", str(data), "--observations", f"rocks:{detector}",
            "--variants", ",".join(variants), "--no-figures", "--out", str(out),
        ]
    )  # fmt: skip
    return json.loads((out / "metrics.json").read_text())


def _median(values: list[float]) -> float | None:
    finite = [v for v in values if v is not None]
    return statistics.median(finite) if finite else None


def main() -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_detector_chain", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 of the paper scenario")
    ap.add_argument("--detectors", default=",".join(DETECTORS))
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--cache", type=Path, default=ROOT / "runs" / "detector_chain")
    ap.add_argument("--per-scan-min", type=float, default=PER_SCAN_MIN)
    ap.add_argument("--json", type=Path, default=RESULTS)
    args = ap.parse_args()
    detectors = args.detectors.split(",")
    variants = args.variants.split(",")
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="bench_detector_chain_") as tmp:
        for seed in range(args.seeds):
            data = generated(None, seed, args.cache / f"paper_s{seed}", point_files=True)
            for det in detectors:
                m = bench(data, det, variants, Path(tmp) / f"{det}_s{seed}")
                info = m["options"]["detector"]
                frames = m["dataset"]["frames"]
                for v in variants:
                    r = m["variants"][v]
                    rows.append(
                        {"seed": seed, "detector": det, "variant": v, "frames": frames,
                         "detections": info["detections"], "detect_s": info["time_s"]}
                        | {k: r.get(k) for k in KEYS}
                    )  # fmt: skip
                print(
                    f"seed {seed} {det:24s} {info['detections'] / frames:5.1f} observations/scan"
                    + "".join(f"  {v} {m['variants'][v]['ate_se2_rmse_m']:.4f}" for v in variants),
                    flush=True,
                )
    figures: dict[str, float] = {}
    for det in detectors:
        mine = [r for r in rows if r["detector"] == det]
        per_scan = [r["detections"] / r["frames"] for r in mine if r["variant"] == variants[0]]
        figures[f"{det}.observations_per_scan"] = statistics.mean(per_scan)
        for v in variants:
            sel = [r for r in mine if r["variant"] == v]
            for k in KEYS:
                med = _median([r[k] for r in sel])
                if med is not None:
                    figures[f"{det}.{v}.{k}"] = float(med)
                for r in sel:
                    if r[k] is not None:
                        figures[f"{det}.{v}.s{r['seed']}.{k}"] = float(r[k])
    print(f"{'detector':24s} {'obs/scan':>8s}" + "".join(f" {v:>18s}" for v in variants))
    for det in detectors:
        cells = "".join(
            f" {figures.get(f'{det}.{v}.ate_se2_rmse_m', float('nan')):18.4f}" for v in variants
        )
        print(f"{det:24s} {figures[f'{det}.observations_per_scan']:8.1f}{cells}")
    print("(median ATE SE(2) [m] over the seeds)")
    misses: list[str] = []
    if CANDIDATE in detectors:
        per = figures[f"{CANDIDATE}.observations_per_scan"]
        if per < args.per_scan_min:
            misses.append(f"{CANDIDATE}: {per:.1f} observations a scan < {args.per_scan_min:g}")
        if BASELINE in detectors:
            for v in variants:
                a = figures.get(f"{CANDIDATE}.{v}.ate_se2_rmse_m")
                b = figures.get(f"{BASELINE}.{v}.ate_se2_rmse_m")
                if a is None or b is None or a > b:
                    misses.append(f"{v}: median ATE SE(2) on {CANDIDATE} {a} > on {BASELINE} {b}")
    doc = {"seeds": args.seeds, "detectors": detectors, "variants": variants, "figures": figures}
    return finish(args.json, doc | {"rows": rows}, misses)


if __name__ == "__main__":
    sys.exit(main())
