"""Victoria Park (GTSAM's example file, ~6,969 poses, 151 trees) through every back end.

No ground truth: every variant is scored against batch LM with the file's association
(roverslam/realdata.py). Prints the table, the odometry residuals of the reference (the
evidence for realdata.NOISE_SCALE) and the targets, and exits 1 when one is missed:

  EKF-JCBB (update all, FEJ): pairwise association precision >= 0.98, recall >= 0.95;
  landmarks within 10 % of 151. iSAM2 with the file's association: ATE against the reference
  <= 0.05 m. Whole-run time: EKF <= 5 s, iSAM2 <= 30 s (dead reckoning timed in the same run
  as the baseline, for a loaded machine).

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_victoria.py [--poses N] [--json F]
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
from roverslam.datasets.gtsam_data import open_gtsam

from roverslam import realdata as R

TARGETS = [  # (variant, metric, comparison, bound)
    ("ekf-jcbb", "pair_precision", ">=", 0.98),
    ("ekf-jcbb", "pair_recall", ">=", 0.95),
    ("isam2-oracle", "ate_origin_m", "<=", 0.05),
    ("ekf-jcbb", "runtime_s", "<=", 5.0),
    ("isam2-oracle", "runtime_s", "<=", 30.0),
]


def step_residuals(ds, ref) -> np.ndarray:
    """RMS of the reference's steps against the file's odometry, over the file's sigmas."""
    q, o = ref.poses, ds.graph.odometry
    d = np.diff(q[:, :2], axis=0)
    c, s = np.cos(q[:-1, 2]), np.sin(q[:-1, 2])
    local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
    dth = (np.diff(q[:, 2]) + np.pi) % (2 * np.pi) - np.pi
    r = np.column_stack([local - o[:, :2], dth - o[:, 2]])
    sig = np.sqrt(np.median(ds.graph.odometry_cov[:, [0, 1, 2], [0, 1, 2]], axis=0))
    return np.sqrt(np.mean(r**2, axis=0)) / sig


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=None, help="a prefix of the run")
    ap.add_argument("--variants", default=",".join(R.VARIANTS))
    ap.add_argument("--json", default=None, help="write the report here")
    args = ap.parse_args(argv)
    ds = open_gtsam("victoria_park", max_poses=args.poses)
    rep = R.benchmark(ds, args.variants.split(","))
    print(R.format_table(rep))
    k = step_residuals(ds, rep.reference)
    print(f"\nreference step residual RMS / file sigma (x, y, theta): {np.round(k, 2).tolist()}")
    print(f"noise scale used (sigma_d, sigma_yaw): {R.NOISE_SCALE}; conversion: {ds.conversion}")
    n_lm = ds.n_landmarks
    failed = []
    row = rep.rows.get("ekf-jcbb")
    if row is not None and abs(row["landmarks"] - n_lm) > 0.1 * n_lm:
        failed.append(f"ekf-jcbb.landmarks = {row['landmarks']} not within 10 % of {n_lm}")
    for name, metric, op, bound in TARGETS:
        if name not in rep.rows:
            continue
        v = rep.rows[name][metric]
        ok = v >= bound if op == ">=" else v <= bound
        print(f"{'ok  ' if ok else 'MISS'} {name}.{metric} = {v:.4g} {op} {bound}")
        if not ok:
            failed.append(f"{name}.{metric} = {v:.4g}, target {op} {bound}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rep.to_dict(), f, indent=1, default=str)
    for f in failed:
        print(f"target missed: {f}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
