"""Range-only SLAM on the CMU Plaza sets shipped with GTSAM (Plaza1, Plaza2): dead reckoning,
iSAM2 and LM through GTSAM's range factors (slam/graph.py ``run_range_only``, after GTSAM's
``RangeISAMExample_plaza2.cpp``), scored against the GPS truth and the surveyed beacons
(roverslam/realdata.py ``range_only_benchmark``). Prints one table per set; run times beside
dead reckoning's of the same run. No target is stated for these sets yet: exits 0 unless a run
fails.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_plaza.py [--sets plaza1,plaza2]
"""

from __future__ import annotations

import argparse
import json
import sys

from roverslam.datasets.gtsam_data import PLAZA, open_plaza

from roverslam import realdata as R

COLS = [
    ("ate_m", "ATE [m]"),
    ("ate_se2_m", "ATE SE(2) [m]"),
    ("final_error_m", "final [m]"),
    ("beacon_error_m", "beacons [m]"),
    ("beacon_error_se2_m", "beacons SE(2) [m]"),
    ("runtime_s", "time [s]"),
]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default=",".join(PLAZA))
    ap.add_argument("--json", default=None, help="write the reports here")
    args = ap.parse_args(argv)
    out = []
    for name in args.sets.split(","):
        rep = R.range_only_benchmark(open_plaza(name))
        out.append(rep)
        t_dr = rep["variants"]["dr"]["runtime_s"]
        print(f"\n{name}: {rep['poses']} poses, {rep['ranges']} ranges; against GPS truth")
        print("| variant | " + " | ".join(h for _, h in COLS) + " | time / dr |")
        print("|---" * (len(COLS) + 2) + "|")
        for v, row in rep["variants"].items():
            cells = [f"{row[k]:.3f}" if k in row else "-" for k, _ in COLS]
            print(f"| {v} | " + " | ".join(cells) + f" | {row['runtime_s'] / t_dr:.0f}x |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
