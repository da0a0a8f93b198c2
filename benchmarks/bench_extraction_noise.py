"""How well the extractor's reported (r, beta) covariance describes its actual errors.

For every extracted observation whose support the truth stream ties to a rock, the error
against the true range and bearing from the base (the rock's true centre, the frame's true
pose; the same geometry as perception/ideal.py) is normalised by the reported covariance:
NIS_true = e^T C^-1 e ~ chi^2(2) when the covariance is right (Bar-Shalom, Li & Kirubarajan
2001, sec. 5.4). Printed per range bin: the count, mean NIS_true (2 when calibrated), the
fraction beyond chi^2_2(0.99) (0.01 when the tails are Gaussian), the mean range error (a bias
that white noise would leave within a few of its standard errors, printed beside it: one that
changes with range moves a rock's apparent centre along the ray as the rover drives past, the
same way at every rock, which no white noise model describes; docs/design/perception.md), and
the robust (MAD) spread of the range and bearing errors beside the reported median sigmas.

Target: the mean NIS_true over the observations inside chi^2_2(0.999) (the gate's region) lies
in [1.7, 2.3]; exits 1 otherwise.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python -m benchmarks.bench_extraction_noise DATASET [...]
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np
from roverslam.datasets.geometry import planar_from_se3
from roverslam.datasets.loaders import open as open_dataset
from roverslam.slam.motion import observe
from scipy.stats import chi2

BINS = (0.0, 5.0, 10.0, 20.0, 40.0, 80.0)
TARGET = (1.7, 2.3)


def errors(path: str) -> np.ndarray:
    """Rows (range, e_r, e_b, nis, sigma_r, sigma_b, n) of one dataset's extracted observations."""
    ds = open_dataset(path, verify="sizes", scans=False)
    centres = {lm.id: np.asarray(lm.centre) for lm in ds.landmarks}
    rows = []
    for i, f in enumerate(ds):
        tr = ds.frame_truth(i, point_labels=False)
        q = planar_from_se3(tr.T_world_base)
        for z, lid in zip(f.observations, tr.observation_ids, strict=True):
            if lid is None or lid not in centres:
                continue
            r_true, b_true = observe(q, centres[lid][:2])  # the estimators' own h(q, l)
            e = np.array([z.range - r_true, math.remainder(z.bearing - b_true, math.tau)])
            C = np.asarray(z.covariance)
            nis = float(e @ np.linalg.solve(C, e))
            rows.append((r_true, *e, nis, math.sqrt(C[0, 0]), math.sqrt(C[1, 1])))
    return np.array(rows)


def mad(x: np.ndarray) -> float:
    return float(1.4826 * np.median(np.abs(x - np.median(x))))


def main() -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_extraction_noise", description=__doc__.splitlines()[0]
    )
    ap.add_argument("datasets", nargs="+")
    args = ap.parse_args()
    E = np.concatenate([errors(p) for p in args.datasets])
    gate = chi2.ppf(0.999, 2)
    print(f"{len(E)} extracted observations tied to rocks, {len(args.datasets)} dataset(s)")
    print(
        f"{'range [m]':>11} {'n':>6} {'NIS':>6} {'NIS<gate':>8} {'>99%':>6} "
        f"{'mean e_r':>8} {'+-se':>6} {'mad e_r':>8} {'med s_r':>8} {'mad e_b':>8} "
        f"{'med s_b':>8}  [m, deg]"
    )
    for a, b in zip(BINS[:-1], BINS[1:], strict=True):
        s = E[(E[:, 0] >= a) & (E[:, 0] < b)]
        if len(s) == 0:
            continue
        inside = s[s[:, 3] < gate, 3]
        print(
            f"{a:5.0f}-{b:<5.0f} {len(s):6d} {s[:, 3].mean():6.2f} {inside.mean():8.2f} "
            f"{np.mean(s[:, 3] > chi2.ppf(0.99, 2)):6.3f} {s[:, 1].mean():+8.4f} "
            f"{s[:, 1].std() / math.sqrt(len(s)):6.4f} {mad(s[:, 1]):8.3f} "
            f"{np.median(s[:, 4]):8.3f} {math.degrees(mad(s[:, 2])):8.3f} "
            f"{math.degrees(np.median(s[:, 5])):8.3f}"
        )
    inside = E[E[:, 3] < gate, 3]
    ok = TARGET[0] <= inside.mean() <= TARGET[1]
    print(
        f"all: mean NIS {E[:, 3].mean():.2f}, inside the 0.999 gate {inside.mean():.2f} "
        f"(target {TARGET[0]}-{TARGET[1]}: {'OK' if ok else 'MISSED'}), "
        f"beyond 0.99: {np.mean(E[:, 3] > chi2.ppf(0.99, 2)):.4f} (Gaussian 0.01)"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
