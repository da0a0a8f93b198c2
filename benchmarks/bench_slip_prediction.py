"""Slip prediction for the estimators: the default EKF on drift soil tilted 5 deg
(scenarios/drift5.yaml) with the constant slip prior against the predicted one, beside
ekf-slip (the slip in the state), over seeds.

For each seed, the dataset is made as a user makes it (reused when there already):

    roverslam generate scenarios/drift5.yaml --seed S --no-point-files --out DIR/sS

and the bench runs on the full chain (extracted observations, JCBB, slip model), the same
sensor stream and start draw for every variant: ``ekf-jcbb`` with
``estimation.slip_prior: predicted`` (the default) and with ``constant``, and ``ekf-slip-jcbb``
(which reads no slip prior beyond its start). Like for like: the three differ only in the slip
prior they are given; the rest of the estimators' settings are the scenario file's
``estimation`` section (its calibrated side slip, ``slip_lateral_sigma``).
The predicted prior is the longitudinal slip table read at the IMU's pitch and the side slip
table read at its pitch and roll (roverslam/slip_prior.py).

The prediction against the truth, per seed (``_prediction``: what the estimators are given
beside what the simulator did, scored here, never an estimator's input): over the odometry
samples, the planar shortfall (1 - the true planar step along the heading over the wheel
distance) and the side slip (the true planar step across the heading over that along it), true
and predicted at the IMU's readings, and the side slip's RMS per sample before and after the
prediction is taken off.

The default ``ekf-jcbb`` updates with one randomly chosen re-observed landmark an epoch, its
draw seeded by the bench's seed, and its final error moves with that draw far more than with
the prior; the variants that update with every landmark do not draw. So the predicted-prior
``ekf-jcbb`` also runs with ``DRAWS`` other draws per dataset (bench seeds S + 1000 k,
k = 1..DRAWS; the same data and prior): written are its median final error over all the
runs (seeds times draws) and the ratio of each draw's median over the seeds to ekf-slip-jcbb's
(its lowest and highest). The ratio is gated on the first draw (bench seed S) and on the
median over all the runs, so that a lucky draw alone cannot pass it.

Targets (exit 1 on a miss): the predicted-prior ekf-jcbb is consistent, its pose ANEES over
the seeds (3 dof, per epoch, slam/metrics.py ``mc_consistency``) averaged over the epochs
inside the per-epoch 95 % band; and its median final error (origin-aligned) at most twice
ekf-slip-jcbb's. Also written: the prediction's figures (medians over the seeds), the
constant prior's figures, ekf-all-fej-jcbb's with the predicted prior (ekf-slip's filter
without the slip state: the prior against estimating the slip), the fraction of epochs inside
the band, the per-seed final errors. Writes
``benchmarks/results/slip_prediction.json``.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python -m benchmarks.bench_slip_prediction \
        [--seeds 10] [--data DIR] [--workers 1]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import ROOT, generated, results_path, write_json

RESULTS = results_path("slip_prediction")
SCENARIO = ROOT / "scenarios" / "drift5.yaml"
DRAWS = 3  # other draws of ekf-jcbb's random landmark per dataset (bench seeds S + 1000 k)
ERROR_RATIO_MAX = 2.0  # predicted ekf-jcbb's median final error against ekf-slip-jcbb's
SETTINGS = {  # run name -> (estimation.slip_prior, variants)
    "predicted": ("predicted", ["ekf-jcbb", "ekf-slip-jcbb", "ekf-all-fej-jcbb"]),
    "constant": ("constant", ["ekf-jcbb"]),
}


class _Prior:
    """A dataset whose scenario takes the estimation section ``estimation`` (default: its
    own) with ``slip_prior`` set to ``prior``; all else delegated."""

    def __init__(self, ds, prior: str, estimation=None) -> None:
        sc = ds.scenario
        est = (estimation or sc.estimation).model_copy(update={"slip_prior": prior})
        self._ds, self.scenario = ds, sc.model_copy(update={"estimation": est})

    def __len__(self) -> int:
        return len(self._ds)

    def __getitem__(self, i):
        return self._ds[i]

    def __iter__(self):
        return iter(self._ds)

    def __getattr__(self, name: str):
        return getattr(self._ds, name)


def _bench(data: Path, seed: int, out: Path) -> dict[str, dict]:
    """Each setting's bench on one seed's dataset; its metrics per setting. The estimators'
    settings are the scenario file's (``estimation``: it changes no data); a dataset made
    from another scenario is refused."""
    from roverslam.datasets.config import load_scenario
    from roverslam.datasets.loaders import open as open_dataset

    from roverslam.bench import FULL_CHAIN, run_bench

    ds, sc = open_dataset(data, verify="sizes", scans=False), load_scenario(SCENARIO)
    skip = {"estimation", "seed"}
    if ds.scenario.model_dump(exclude=skip) != sc.model_dump(exclude=skip):
        raise SystemExit(f"{data}: not a dataset of {SCENARIO.name}; remove it or pass --data")
    got = {}
    for name, (prior, variants) in SETTINGS.items():
        inp = _Prior(ds, prior, sc.estimation)
        got[name] = run_bench(inp, variants, out / name, seed=seed, figures=False, **FULL_CHAIN)
    got["prediction"] = _prediction(ds, sc)
    inp = _Prior(ds, "predicted", sc.estimation)
    got["draws"] = [
        run_bench(inp, ["ekf-jcbb"], None, seed=seed + 1000 * k, figures=False, **FULL_CHAIN)[
            "variants"
        ]["ekf-jcbb"]["final_error_origin_m"]
        for k in range(1, DRAWS + 1)
    ]
    return got


def _prediction(ds, sc) -> dict[str, float]:
    """One seed's slip prediction against its truth (module docstring): the distance-weighted
    shortfall and side slip, true and predicted, and the side slip's RMS per sample without
    and with the prediction, over the samples moving at least 0.3 m (frames and odometry
    samples share their times)."""
    import numpy as np
    from roverslam.slam.motion import expected_side_slips, expected_slips

    from roverslam.bench import noise_from_scenario
    from roverslam.slip_prior import with_slip_prior

    noise = with_slip_prior(noise_from_scenario(sc), sc, None)
    gt = ds.groundtruth
    at = {round(float(t), 6): k for k, t in enumerate(gt.times)}
    xy = gt.poses[:, :2, 3]
    yaw = np.unwrap(np.arctan2(gt.poses[:, 1, 0], gt.poses[:, 0, 0]))
    steps = list(ds.odometry)
    short, _, _ = expected_slips(steps, noise, float("nan"))
    side = expected_side_slips(steps, noise) or [0.0] * len(short)
    moving = [s for s in steps if s.dt != 0.0]
    rows = []
    for i, s in enumerate(moving):
        k, k0 = at.get(round(s.t, 6)), at.get(round(s.t - s.dt, 6))
        if k is None or k0 is None or s.distance < 0.3:
            continue
        mid = 0.5 * (yaw[k0] + yaw[k])
        d = xy[k] - xy[k0]
        fwd = d[0] * np.cos(mid) + d[1] * np.sin(mid)
        lat = -d[0] * np.sin(mid) + d[1] * np.cos(mid)
        rows.append((s.distance, fwd, lat, short[i], side[i]))
    dist, fwd, lat, p_short, p_side = np.array(rows).T
    ratio = lat / fwd
    return {
        "shortfall_true": float(1.0 - fwd.sum() / dist.sum()),
        "shortfall_predicted": float(np.sum(p_short * dist) / dist.sum()),
        "side_slip_true": float(lat.sum() / fwd.sum()),
        "side_slip_predicted": float(np.sum(p_side * fwd) / fwd.sum()),
        "side_slip_rms": float(np.sqrt(np.mean(ratio**2))),
        "side_slip_rms_after": float(np.sqrt(np.mean((ratio - p_side) ** 2))),
    }


def _consistency(dirs: list[Path], variant: str) -> dict:
    """Pose ANEES over the runs in ``dirs`` (``sweep.mc_consistency_table``)."""
    from roverslam.sweep import mc_consistency_table

    c = mc_consistency_table(dirs).get(variant, {}).get("anees_pose")
    if c is None:
        return {"average": float("nan"), "fraction_inside": float("nan")}
    lo, hi = float(c["lo"][0]), float(c["hi"][0])  # the band (every epoch has every run)
    return {"average": c["average"], "fraction_inside": c["fraction_inside"], "lo": lo, "hi": hi}


def main() -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_slip_prediction", description=__doc__.splitlines()[0]
    )
    ap.add_argument("--seeds", type=int, default=10, help="Seeds 0..N-1 (default 10).")
    ap.add_argument("--data", default=None, help="Datasets here (default: a temp folder).")
    ap.add_argument("--workers", type=int, default=1, help="generate's -j (default 1).")
    args = ap.parse_args()
    root = Path(args.data) if args.data else Path(tempfile.mkdtemp(prefix="slip_prediction_"))
    t0 = time.perf_counter()
    names = ("predicted", "constant", "ekf-slip", "all-fej")
    finals: dict[str, list[float]] = {k: [] for k in names}
    prediction: list[dict[str, float]] = []
    draws: list[list[float]] = []  # per seed: the predicted ekf-jcbb's other draws
    for seed in range(args.seeds):
        data = root / f"s{seed}"
        generated(SCENARIO, seed, data, args.workers)
        got = _bench(data, seed, root / f"bench{seed}")
        v_p, v_c = got["predicted"]["variants"], got["constant"]["variants"]
        finals["predicted"].append(v_p["ekf-jcbb"]["final_error_origin_m"])
        finals["ekf-slip"].append(v_p["ekf-slip-jcbb"]["final_error_origin_m"])
        finals["constant"].append(v_c["ekf-jcbb"]["final_error_origin_m"])
        finals["all-fej"].append(v_p["ekf-all-fej-jcbb"]["final_error_origin_m"])
        prediction.append(got["prediction"])
        draws.append(got["draws"])
        print(
            f"seed {seed}: final error (origin) predicted {finals['predicted'][-1]:.3f} m, "
            f"constant {finals['constant'][-1]:.3f} m, ekf-slip {finals['ekf-slip'][-1]:.3f} m",
            flush=True,
        )
    runs = {s: [root / f"bench{k}" / s for k in range(args.seeds)] for s in SETTINGS}
    cons = {
        "predicted": _consistency(runs["predicted"], "ekf-jcbb"),
        "constant": _consistency(runs["constant"], "ekf-jcbb"),
        "ekf-slip": _consistency(runs["predicted"], "ekf-slip-jcbb"),
        "all-fej": _consistency(runs["predicted"], "ekf-all-fej-jcbb"),
    }
    med = {k: statistics.median(v) for k, v in finals.items()}
    ratio = med["predicted"] / med["ekf-slip"]
    p = cons["predicted"]
    in_band = p["lo"] <= p["average"] <= p["hi"] if "lo" in p else False
    figures = {f"final_error_origin_m.{k}": v for k, v in med.items()}
    figures |= {f"anees_pose.{k}": c["average"] for k, c in cons.items()}
    figures |= {f"anees_pose_fraction_inside.{k}": c["fraction_inside"] for k, c in cons.items()}
    figures["final_error_ratio.predicted_to_ekf_slip"] = ratio
    figures |= {
        f"prediction.{k}": statistics.median(p[k] for p in prediction) for k in prediction[0]
    }
    runs_all = finals["predicted"] + [e for d in draws for e in d]
    per_draw = [finals["predicted"]] + [[d[k] for d in draws] for k in range(DRAWS)]
    draw_ratios = [statistics.median(f) / med["ekf-slip"] for f in per_draw]
    figures["final_error_origin_m.predicted_draws"] = statistics.median(runs_all)
    figures["final_error_ratio.predicted_draws_to_ekf_slip"] = (
        figures["final_error_origin_m.predicted_draws"] / med["ekf-slip"]
    )
    figures["final_error_ratio.predicted_to_ekf_slip_draw_min"] = min(draw_ratios)
    figures["final_error_ratio.predicted_to_ekf_slip_draw_max"] = max(draw_ratios)
    result = {
        "figures": figures,
        "seeds": args.seeds,
        "scenario": str(SCENARIO.relative_to(ROOT)),
        "setting": "full chain (extracted observations, JCBB, slip model)",
        "anees_band": [p.get("lo"), p.get("hi")],
        "final_error_origin_m_per_seed": finals,
        "prediction_per_seed": prediction,
        "predicted_draws_per_seed": draws,
        "draws": DRAWS,
        "consistency": cons,
        "wall_s": time.perf_counter() - t0,
    }
    write_json(RESULTS, result)
    print(json.dumps(figures, indent=1))
    band, ok_ratio = result["anees_band"], ratio <= ERROR_RATIO_MAX
    pooled = figures["final_error_ratio.predicted_draws_to_ekf_slip"]
    checks = [
        (f"predicted ekf-jcbb pose ANEES {p['average']:.3f} in band {band}", in_band),
        (f"final error ratio to ekf-slip {ratio:.3f} <= {ERROR_RATIO_MAX}", ok_ratio),
        (
            f"the same over every draw {pooled:.3f} <= {ERROR_RATIO_MAX}",
            pooled <= ERROR_RATIO_MAX,
        ),
    ]
    for what, ok in checks:
        print(f"  {what}: {'OK' if ok else 'MISSED'}")
    return 0 if all(ok for _, ok in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
