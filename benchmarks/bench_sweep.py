"""Sweep scaling: the same Monte Carlo runs (generate, then bench) on 1 and 2 workers.

A small scenario (60 m x 60 m, 20 rocks, VLP-16 at 360 columns every 60 s, about 100 frames per
run), ``--runs`` seeds (default 4), variants dr and ekf, on a process pool of 1 and of 2
workers, then on a Dask LocalCluster of 2 worker processes. Goal: >= 1.8x on 2 workers. Each
timing starts a fresh pool (worker start-up, imports and numba cache loads included).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import report  # noqa: E402
from roverslam.datasets.config import Scenario  # noqa: E402

from roverslam.sweep import make_executor, sweep  # noqa: E402

SMALL = {
    "name": "bench-sweep",
    "site": {
        "extent_m": (-10.0, 50.0, -10.0, 50.0),
        "resolution_m": 0.5,
        "roughness_m": 0.05,
        "rocks": {"count": 20, "on_path": 2},
    },
    "mission": {"target_m": (30.0, 40.0)},
    "sensors": {"lidar": {"preset": "VLP-16", "columns": 360, "max_range_m": 40.0}},
    "seed": 3,
}


def timed(runs: int, **executor) -> float:
    sc = Scenario.model_validate(SMALL)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        with make_executor(**executor) as ex:
            sweep(sc, range(runs), ["dr", "ekf"], Path(tmp) / "sweep", executor=ex)
        return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=4)
    args = ap.parse_args()
    t1 = timed(args.runs, workers=1)
    report(f"sweep {args.runs} runs, process pool x1", t1, "x1", t1)
    t2 = timed(args.runs, workers=2)
    report(f"sweep {args.runs} runs, process pool x2", t2, "x1", t1)
    td = timed(args.runs, local_cluster=2, processes=True)
    report(f"sweep {args.runs} runs, Dask LocalCluster x2", td, "x1", t1)
    print(
        f"speed-up on 2 workers: pool {t1 / t2:.2f}x, Dask {t1 / td:.2f}x (goal >= 1.8x)",
        flush=True,
    )


if __name__ == "__main__":
    main()
