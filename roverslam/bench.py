"""The SLAM benchmark: run estimator variants on a dataset, score them, write files and figures.

``run_bench`` is the library function behind ``roverslam bench`` (and the sweep's runs). It is the
only place that reads ground truth: to set the start (a draw from P0 around the true first pose,
seeded, or the true pose itself) and to compute the metrics. Estimators see the epochs
(odometry, IMU yaw, observations) and the scans.

Seeds: ``np.random.SeedSequence(seed).spawn(2)`` gives the start draw and the EKF's random
landmark choice, independent of the generator that made the data (sharing one stream lets the
choice "see" the noise).
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from roverslam.datasets.config import Scenario
from roverslam.datasets.dataset import Dataset
from roverslam.datasets.errors import ConfigError, DatasetError
from roverslam.datasets.geometry import se3_from_planar
from roverslam.datasets.io import atomic_write_bytes
from roverslam.resources import measured
from roverslam.slam import metrics as M
from roverslam.slam.association import Gating
from roverslam.slam.dead_reckoning import run_dead_reckoning
from roverslam.slam.ekf import EkfOptions, run_ekf
from roverslam.slam.estimate import Epoch, Estimate, epoch_from_frame
from roverslam.slam.lo_pose import LoPoseModel
from roverslam.slam.motion import OdometryNoise
from roverslam.slip_prior import with_slip_prior
from roverslam.variants import (  # noqa: F401  (the registry's names, as bench users know them)
    ASSOCIATIONS,
    DEFAULT_VARIANTS,
    known_variants,
    missing_inputs,
    paper_variants,
    parse_variants,
    spec,
    split_variant,
    variant_family,
)

log = logging.getLogger(__name__)

LO_STREAM = "kiss-icp-noground-odom"  # the KISS-ICP stream ekf-lo and ekf-lo-inc take
# ekf-lo-inc's floor on the LIDAR increment's standard deviations (x [m], y [m], yaw [rad]), added
# to the registration's Gauss-Newton covariance (planar_motion; point-to-point on the rocks,
# median 4 cm and 0.06 deg a scan on the paper's scene). Against the truth the rock
# registrations' increments err by a median 8 cm (3-D) and 0.1 deg a scan, more than the
# wheels' translation and far less than the IMU's 0.8 deg yaw (``benchmarks/bench_kiss.py
# --gate --gate-variant kiss-icp-noground-odom`` prints the quantiles); the floor brings the
# sum there: 3 cm, 3 cm, 0.1 deg, so the fusion takes its yaw from the LIDAR.
# Chosen on calibration seeds (1001-1004, not the benchmark's): 2-5 cm and 0.05-0.15 deg moved
# its median final error by ~15 %; the 5 cm / 0.7 deg floor of the whole-scan stream
# (which drifted a few degrees over a few scans on some seeds) threw the yaw away. Checked
# again on ten calibration datasets of the current extractor (seeds 2001-2010, one draw each):
# 0.345 m median (ekf-jcbb 0.458), 0.32-0.35 m over 2-5 cm and 0.05-0.15 deg
LO_FLOOR = (0.03, 0.03, float(np.deg2rad(0.1)))
LO_POSE = LoPoseModel()  # ekf-lo's pose noise and map drift (slam/lo_pose.py)
PAPER_SETTING = {"observations": "ideal", "association": "oracle", "slip_model": False}
FULL_CHAIN = {"observations": "extracted", "association": "jcbb", "slip_model": True}


def noise_from_scenario(sc: Scenario | None, slip: bool = True) -> OdometryNoise:
    """Per-sample odometry/IMU noise of the scenario (paper defaults when unknown), with the
    scenario's slip model (``estimation``) unless ``slip`` is False (the paper's model)."""
    sc = sc or Scenario()
    est = sc.estimation
    return OdometryNoise(
        sigma_d_m=sc.sensors.odometry.sigma_d_m,
        sigma_yaw_rad=float(np.deg2rad(sc.sensors.imu.sigma_yaw_deg)),
        yaw_mode=sc.sensors.imu.yaw_mode,
        slip_mean=est.slip_mean if slip else 0.0,
        slip_sigma=est.slip_sigma if slip else 0.0,
        slip_lateral_sigma=est.slip_lateral_sigma if slip else 0.0,
    )


def initial_covariance(sc: Scenario | None) -> np.ndarray:
    """P0 = diag(sigma_x, sigma_y, sigma_yaw)^2 (paper Sec. IV: 5 m, 5 m, 0.001 deg)."""
    ic = (sc or Scenario()).initial_covariance
    return np.diag([ic.sigma_x_m**2, ic.sigma_y_m**2, np.deg2rad(ic.sigma_yaw_deg) ** 2])


def resolve_setting(
    observations: str, association: str, slip_model: bool, paper: bool = False
) -> dict[str, Any]:
    """The run's inputs as the CLI gives them (``--paper`` replaces the three with the
    paper's), each checked: a ConfigError names the option."""
    setting = (
        dict(PAPER_SETTING)
        if paper
        else {"observations": observations, "association": association, "slip_model": slip_model}
    )
    for key, allowed in (("observations", ("extracted", "ideal")), ("association", ASSOCIATIONS)):
        if setting[key] not in allowed:
            raise ConfigError(f"--{key}: {setting[key]!r} is not one of {', '.join(allowed)}")
    return setting


def setting_label(observations: str, association: str, slip_model: bool = True) -> str:
    """How a table names the run's setting."""
    if observations == "ideal" and association == "oracle" and not slip_model:
        return "paper (ideal observations, oracle association, no slip model)"
    if observations == "extracted" and association == "jcbb" and slip_model:
        return "full chain (extracted observations, JCBB, slip-aware odometry noise)"
    slip = "slip-aware odometry noise" if slip_model else "no slip model"
    return f"{observations} observations, {association} association, {slip}"


def clean_json(v: Any) -> Any:
    """``v`` with numpy values made plain and non-finite floats None (valid JSON)."""
    if isinstance(v, dict):
        return {k: clean_json(x) for k, x in v.items()}
    if isinstance(v, np.ndarray):
        return clean_json(v.tolist())
    if isinstance(v, (list, tuple)):
        return [clean_json(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return None if not math.isfinite(float(v)) else float(v)
    if isinstance(v, np.integer):
        return int(v)
    return v


def score(
    est: Estimate,
    truth: np.ndarray | None,
    rocks_xy: np.ndarray,
    true_ids: list[tuple[int | None, ...]] | None = None,
    true_slip: np.ndarray | None = None,
) -> dict[str, Any]:
    """The metrics.json entry of one estimate (see slam/metrics.py for the definitions).

    ``true_ids``: the truth stream's id of each observation the estimator was given (per
    epoch), for the association scores; read here, at scoring, never by the estimator."""
    out: dict[str, Any] = {
        "runtime_s": est.runtime_s,
        "runtime_per_step_ms": 1e3 * est.runtime_s / max(est.n_steps, 1),
        "n_steps": est.n_steps,
        "n_landmarks": len(est.landmark_xy),
    }
    if true_ids is not None and est.associations:
        a = M.association_scores(est.associations, true_ids, len(est.landmark_xy))
        # spurious: landmarks built mostly from clutter; duplicates: rocks mapped twice
        out |= a | {"map_spurious": a["landmarks_clutter"], "map_duplicates": a["rocks_split"]}
    if est.slip is not None and true_slip is not None:
        ok = np.isfinite(true_slip) & np.isfinite(est.slip[:, 0])
        if ok.any():  # the slip state against the simulator's slip, where the rover drove
            err = est.slip[ok, 0] - true_slip[ok]
            out["slip_rmse"] = float(np.sqrt(np.mean(err**2)))
            out["slip_bias"] = float(np.mean(err))
            out["slip_mean_est"] = float(np.mean(est.slip[ok, 0]))
            out["slip_mean_true"] = float(np.mean(true_slip[ok]))
    if truth is None:
        return out | {"notes": est.notes}
    out |= M.trajectory_metrics(est.poses, truth)
    evd = M.error_vs_distance(est.poses, truth, every_m=10.0)  # every 10 m travelled (Fig. 7a)
    out["error_vs_distance"] = {k: v.tolist() for k, v in evd.items()}
    # the map: Hungarian assignment to the rocks within a gate, after the SE(2) alignment of
    # the trajectory (the map's global offset and rotation are those of the trajectory)
    Ts = M.umeyama_se2(est.poses[:, :2], truth[:, :2])
    out |= M.map_assignment(est.landmark_xy, rocks_xy, Ts)
    # one run's time averages, without bounds: its errors are correlated in time, so the chi^2
    # band of a mean of independent samples does not apply (slam/metrics.py; the sweep tests
    # consistency over runs)
    series = consistency_series(est, truth)
    out["nees_mean"] = float(np.mean(series["nees_pose"])) if "nees_pose" in series else None
    out["nees_position_mean"] = (
        float(np.mean(series["nees_position"])) if "nees_position" in series else None
    )
    if est.online_covariances is not None and np.all(np.isfinite(est.online_covariances)):
        out["sqrt_det_P_final"] = float(M.sqrt_det(est.online_covariances[-1:])[0])
    out["nis_mean"] = float(est.nis.mean()) if len(est.nis) else None
    out["nis_count"] = len(est.nis)  # the band of nis_mean: chi^2 of 2 nis_count dof
    return out | {"notes": est.notes}


def consistency_series(est: Estimate, truth: np.ndarray | None) -> dict[str, list[float]]:
    """Per epoch: pose NEES (3 dof), position NEES (2 dof) of the online estimate, and the sum
    and count of the epoch's NIS (what the sweep's Monte Carlo consistency averages)."""
    out: dict[str, list[float]] = {}
    covs = est.online_covariances
    poses = est.online if est.online is not None else est.poses
    if truth is not None and covs is not None and np.all(np.isfinite(covs)):
        out["nees_pose"] = M.nees(poses, covs, truth).tolist()
        out["nees_position"] = M.nees_position(poses, covs, truth).tolist()
    if len(est.nis) and len(est.nis_epoch) == len(est.nis):
        total, count = M.nis_per_epoch(est.nis, est.nis_epoch, est.n_steps)
        out["nis_sum"], out["nis_count"] = total.tolist(), count.astype(float).tolist()
    return out


def _write_poses(est: Estimate, out: Path) -> dict[str, str]:
    """The poses as TUM and KITTI, their covariances and the map (datasets/estimate_io.py)
    where the variant has them."""
    from roverslam.datasets.estimate_io import covariance_csv, map_csv
    from roverslam.datasets.tables import kitti_poses_text, tum_text

    T = se3_from_planar(est.poses[:, 0], est.poses[:, 1], est.poses[:, 2])
    files = {"tum": out / f"{est.name}_tum.txt", "kitti": out / f"{est.name}_kitti.txt"}
    atomic_write_bytes(files["tum"], tum_text(est.times, T).encode())
    atomic_write_bytes(files["kitti"], kitti_poses_text(T).encode())
    if est.covariances is not None and np.all(np.isfinite(est.covariances)):
        files["cov"] = out / f"{est.name}_cov.csv"
        atomic_write_bytes(files["cov"], covariance_csv(est.times, est.covariances).encode())
    if len(est.landmark_xy):
        cov = est.landmark_cov if len(est.landmark_cov) == len(est.landmark_xy) else None
        files["map"] = out / f"{est.name}_map.csv"
        atomic_write_bytes(files["map"], map_csv(est.landmark_xy, cov).encode())
    return {k: str(v) for k, v in files.items()}


def markdown_table(metrics: dict) -> str:
    """The variants as a Markdown table, headed by the run's setting."""
    cols = [
        "final_error_m",
        "final_error_origin_m",
        "ate_rmse_m",
        "ate_origin_rmse_m",
        "ate_se2_rmse_m",
        "rpe_10m",
        "rpe_100m",
        "map_rmse_m",
        "map_spurious",
        "association_precision",
        "association_recall",
        "nees_mean",
        "nis_mean",
        "runtime_s",
    ]
    setting = metrics.get("options", {}).get("setting")
    lines = [f"Setting: {setting}.\n"] if setting else []
    lines += ["| variant | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for name, m in metrics["variants"].items():
        cells = []
        for c in cols:
            v = m.get(c)
            cells.append("–" if v is None else f"{v:.4g}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    for name, why in metrics.get("skipped", {}).items():
        lines.append(f"\n*{name}*: skipped ({why})")
    for name, why in metrics.get("failed", {}).items():
        lines.append(f"\n*{name}*: FAILED ({why})")
    return "\n".join(lines) + "\n"


def run_bench(
    dataset: Dataset,
    variants: list[str] | str = DEFAULT_VARIANTS,
    out: Path | None = None,
    *,
    seed: int = 0,
    observations: Literal["ideal", "extracted"] = "extracted",
    association: Literal["oracle", "nn", "jcbb"] = "jcbb",
    start: Literal["sampled", "truth"] = "sampled",
    order: Literal["update-first", "insert-first"] = "insert-first",
    joseph: bool = False,
    gating: Gating | None = None,
    slip_model: bool = True,
    figures: bool = True,
    progress: bool = False,
) -> dict[str, Any]:
    """Run ``variants`` on ``dataset``; write metrics.json, metrics.md, poses and figures into
    ``out`` (nothing written when None); return the metrics.json content. ``slip_model``
    False: the paper's odometry noise (no slip expected), else the scenario's ``estimation``.

    Estimators get the sensor stream only (``_read_epochs``; plug-ins an ``EstimatorInputs``).
    The truth stream is read here for three things, each named: the start pose (a draw from P0
    around the true first pose, or the truth itself), the ids handed to ``*-oracle`` variants,
    and the scoring. A variant whose inputs (``VariantSpec.needs``) the dataset lacks is listed
    under ``skipped`` with the reason; one that raises, or returns no finite pose per epoch,
    under ``failed`` with its error, the others' results written all the same."""
    names = parse_variants(variants, association)
    sc = dataset.scenario
    noise, P0 = noise_from_scenario(sc, slip_model), initial_covariance(sc)
    # the extracted observations' per-rock share of error (slam/ekf.py, landmark_walk_m); the
    # ideal sensor's errors are white
    walk = (sc or Scenario()).estimation.landmark_walk_m if observations == "extracted" else 0.0
    gt = dataset.groundtruth
    truth = gt.planar if gt is not None else None
    ss_start, ss_choice = np.random.SeedSequence(seed).spawn(2)
    q0 = _start_pose(truth, start, sc, P0, ss_start)
    specs = {n: spec(n) for n in names}
    kiss = [n for n in names if specs[n].family == "kiss"]
    lo = [n for n in names if getattr(specs[n].options, "motion", None) is not None]
    streams = kiss + [LO_STREAM] * (bool(lo) and LO_STREAM not in kiss)
    with measured() as pass_cost:  # the frame pass, KISS-ICP's registrations in it
        epochs, kiss_runs, skipped, (lidar, lidar_poses) = _read_epochs(
            dataset, observations, streams, q0, progress, sc
        )
    available = dataset_inputs(dataset, epochs)
    if slip_model:  # estimation.slip_prior: the constant, or the slip table at the IMU's pitch
        noise = with_slip_prior(noise, sc, epochs)
    # the shared LIDAR stream's reason when only ekf-lo asked for it
    lo_why = skipped.get(LO_STREAM) if LO_STREAM in names else skipped.pop(LO_STREAM, None)
    for n in names:  # a variant whose inputs the dataset lacks is skipped, with the reason
        why = missing_inputs(n, available)
        if why is None and n in kiss and n not in kiss_runs:
            why = skipped.get(n, "the dataset has no scans")
        if why is None and n in lo and LO_STREAM not in kiss_runs:
            why = lo_why or "the dataset has no scans"
        if why is not None:
            skipped[n] = why
    true_ids, true_slip = truth_stream(dataset, observations)
    rocks = dataset.landmarks
    rocks_xy = np.array([r.centre[:2] for r in rocks]).reshape(-1, 2)
    run = _Run(
        epochs=epochs,
        q0=q0,
        P0=P0,
        noise=noise,
        gating=gating or Gating(),
        ekf_options={"order": order, "joseph": joseph, "landmark_walk_m": walk},
        choice_seed=int(ss_choice.generate_state(1)[0]),
        kiss_runs=kiss_runs,
        lidar=lidar,
        lidar_poses=lidar_poses,
        names=tuple(names),
        dataset=dataset,
        association=association,
    )
    estimates: dict[str, Estimate] = {}
    failed: dict[str, str] = {}
    costs: dict[str, dict[str, Any]] = {}  # time and peak memory of each variant's run
    for n in names:
        if n in skipped:
            continue
        t0 = time.perf_counter()
        try:
            with measured() as costs[n]:
                # only oracle variants see the truth's ids
                est = run.variant(n, true_ids if split_variant(n)[1] == "oracle" else None)
        except Exception as err:  # one variant's failure must not take the others' results
            log.warning("%s failed: %s: %s", n, type(err).__name__, err)
            failed[n] = f"{type(err).__name__}: {err}"
            continue
        if not isinstance(est, Estimate):
            failed[n] = f"returned {type(est).__name__}, not an Estimate"
            continue
        bad = _estimate_problem(est, len(epochs))
        if bad is not None:
            failed[n] = bad
            continue
        est.name = n
        estimates[n] = est
        log.info("%s: %.3f s", n, time.perf_counter() - t0)
    options = {
        "setting": setting_label(observations, association, slip_model),
        "seed": seed,
        "observations": observations,
        "association": association,
        "start": start,
        "order": order,
        "joseph": joseph,
        "initial_pose": q0.tolist(),
        "noise": _noise_json(noise),
    }
    scored = {
        n: {"observations": _observations_used(specs[n], observations)}
        | score(e, truth, rocks_xy, true_ids, true_slip)
        | {
            "association": _used_association(e),
            "variant": {"base": specs[n].name, "source": specs[n].source},
            "variant_options": specs[n].options_json(),
        }
        | _memory(pass_cost if specs[n].family == "kiss" else costs.get(n, {}))
        for n, e in estimates.items()
    }
    metrics: dict[str, Any] = {
        "dataset": {
            "frames": len(epochs),
            "scenario": sc.name if sc else None,
            "has_truth": truth is not None,
            "n_rocks": len(rocks),
        },
        "options": options,
        "variants": scored,
        "skipped": skipped,
    }
    if failed:
        metrics["failed"] = failed
    metrics = clean_json(metrics | _ratios(metrics["variants"], association, truth))
    if out is not None:
        _write_outputs(Path(out), metrics, estimates, truth, rocks_xy, figures)
    return metrics


def _noise_json(noise: OdometryNoise) -> dict[str, Any]:
    """The odometry noise model a run used, as metrics.json records it."""
    return {
        "sigma_d_m": noise.sigma_d_m,
        "sigma_yaw_rad": noise.sigma_yaw_rad,
        "yaw_mode": noise.yaw_mode,
        "slip_mean": noise.slip_mean,
        "slip_sigma": noise.slip_sigma,
        "slip_lateral_sigma": noise.slip_lateral_sigma,
        "slip_prior": "constant" if noise.slip_table is None else "predicted",
    }


def _start_pose(
    truth: np.ndarray | None,
    start: str,
    sc: Scenario | None,
    P0: np.ndarray,
    ss: np.random.SeedSequence,
) -> np.ndarray:
    """q0: the mission's start without a truth stream, else the true first pose or a draw from
    P0 around it (the truth read for the start, as the paper's P0 says it is known)."""
    if truth is None:
        sc0 = sc or Scenario()
        return np.array([*sc0.mission.start_m, np.deg2rad(sc0.mission.start_heading_deg)])
    if start == "truth":
        return truth[0].copy()
    return truth[0] + np.random.default_rng(ss).multivariate_normal(np.zeros(3), P0)


@dataclass
class _Run:
    """What every variant of one bench run shares: the sensor stream and the settings."""

    epochs: list[Epoch]
    q0: np.ndarray
    P0: np.ndarray
    noise: Any
    gating: Gating
    ekf_options: dict[str, Any]
    choice_seed: int
    kiss_runs: dict[str, Estimate]
    lidar: list
    lidar_poses: np.ndarray | None = None  # LO_STREAM's base poses in its map frame
    names: tuple[str, ...] = ()  # the run's variants
    dataset: Dataset | None = None  # for the scans a plug-in asks for (read lazily)
    association: str = "jcbb"  # the run's association setting
    graph_pair: dict[str, Estimate] = field(default_factory=dict)  # the pair's other estimate

    def variant(self, n: str, ids: Any) -> Estimate | None:
        """The estimate of variant ``n`` (None: it cannot run on this dataset)."""
        base, assoc = split_variant(n)
        s = spec(n)
        if s.family == "dr":
            return run_dead_reckoning(self.epochs, self.q0, self.P0, self.noise)
        if s.family == "ekf":
            opts = {k: v for k, v in asdict(s.options).items() if v is not None}
            return self._ekf(n, opts, assoc, ids)
        if s.family == "graph":
            return self._graph(n, base, s.options, assoc, ids)
        if s.family == "plugin":
            return self._plugin(n, s)
        return self.kiss_runs.get(n)

    def _plugin(self, n: str, s: Any) -> Estimate:
        """A plug-in's estimate from the sensor stream (``EstimatorInputs``), never the truth."""
        from roverslam.slam.estimate import EstimatorInputs

        sc = self.dataset.scenario if self.dataset is not None else None
        inputs = EstimatorInputs(
            name=n,
            epochs=tuple(self.epochs),
            q0=self.q0.copy(),
            P0=self.P0.copy(),
            noise=self.noise,
            association=self.association,
            seed=self.choice_seed,
            T_base_lidar=np.array(self.dataset.T_base_lidar) if self.dataset else np.eye(4),
            scans=_LazyScans(self.dataset) if "scans" in s.needs and self.dataset else None,
            options=s.options,
            sensors=sc.sensors.model_copy(deep=True) if sc is not None else None,
        )
        t0 = time.perf_counter()
        est = s.load()(inputs)
        if isinstance(est, Estimate) and not est.runtime_s:
            est.runtime_s = time.perf_counter() - t0
        if isinstance(est, Estimate) and not est.n_steps:
            est.n_steps = len(self.epochs)
        return est

    def _graph(self, n: str, base: str, opts: Any, assoc: str | None, ids: Any) -> Estimate:
        """A graph variant; ``isam2`` and ``lm`` in one run share one front-end pass
        (``run_isam2_and_lm``: each estimate as its own run would give it)."""
        from roverslam.slam.graph import GraphOptions, run_graph, run_isam2_and_lm

        if n in self.graph_pair:
            return self.graph_pair.pop(n)
        kw = {
            "association": assoc,
            "gating": self.gating,
            "landmark_walk_m": self.ekf_options["landmark_walk_m"],
        }
        pair = {"isam2": f"lm-{assoc}", "lm": f"isam2-{assoc}"}.get(base)
        if pair in self.names:
            lm_init = spec("lm").options.lm_init
            isam2, lm = run_isam2_and_lm(
                self.epochs, self.q0, self.P0, self.noise, GraphOptions(lm_init=lm_init, **kw), ids
            )
            mine, other = (isam2, lm) if base == "isam2" else (lm, isam2)
            self.graph_pair[pair] = other
            return mine
        o = GraphOptions(opts.solver, lm_init=opts.lm_init, **kw)
        return run_graph(self.epochs, self.q0, self.P0, self.noise, o, name=n, ids=ids)

    def _ekf(self, n: str, opts: dict, assoc: str | None, ids: Any) -> Estimate | None:
        o = self.ekf_options | opts | {"association": assoc}
        fusion = o.pop("motion", None)
        increments = lo_poses = None
        if fusion is not None:  # LIDAR odometry: a pose measurement or the motion input
            if LO_STREAM not in self.kiss_runs:
                return None
            from roverslam.slam.increment import (
                AGREEMENT_D2,
                lidar_motion_inputs,
                lidar_pose_inputs,
            )

            q_yaw = float(self.q0[2])
            if fusion == "pose":
                o["lo_frame"] = True
                lo_poses = lidar_pose_inputs(
                    self.epochs, self.lidar, self.lidar_poses, self.noise, q_yaw, LO_POSE
                )
                used = {"lidar_poses": sum(p.y is not None for p in lo_poses)}
                model = LO_POSE.notes()
            else:
                increments = lidar_motion_inputs(self.epochs, self.lidar, self.noise, q_yaw, fusion)
                used = {"lidar_increments": sum(i is not None for i in increments)}
                model = {
                    "floor": [LO_FLOOR[0], LO_FLOOR[1], float(np.rad2deg(LO_FLOOR[2]))],
                    "floor_units": ["m", "m", "deg"],
                }
        est = run_ekf(
            self.epochs,
            self.q0,
            self.P0,
            self.noise,
            EkfOptions(gating=self.gating, **o),
            seed=self.choice_seed,
            name=n,
            ids=ids,
            increments=increments,
            lo_poses=lo_poses,
        )
        if fusion is not None:  # what the LIDAR input was made of
            est.notes["lidar_registered"] = sum(i is not None for i in self.lidar)
            est.notes.update(used)
            est.notes["lidar_odometry"] = {
                "stream": LO_STREAM,
                "fusion": fusion,
                **model,
                "agreement_d2": AGREEMENT_D2,
            }
        return est


class _LazyScans(Sequence):
    """A dataset's point clouds, read one at a time when a plug-in asks (no truth in a Scan)."""

    def __init__(self, dataset: Dataset) -> None:
        self._ds = dataset

    def __len__(self) -> int:
        return len(self._ds)

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        return self._ds[i].scan


def _ratios(variants: dict, association: str, truth: np.ndarray | None) -> dict[str, Any]:
    """Dead reckoning's final error over the EKF's (the paper's order-of-magnitude claim)."""
    dr, ekf = variants.get("dr"), variants.get(f"ekf-{association}")
    if not (dr and ekf and truth is not None):
        return {}
    return {
        "ratios": {
            "reference": f"ekf-{association}",
            "dr_over_ekf_final_error": dr["final_error_m"] / max(ekf["final_error_m"], 1e-12),
            "dr_over_ekf_final_error_origin": dr["final_error_origin_m"]
            / max(ekf["final_error_origin_m"], 1e-12),
        }
    }


def dataset_inputs(dataset: Dataset, epochs: list[Epoch]) -> frozenset[str]:
    """The sensor inputs (variants.INPUTS) of a run: the dataset's streams
    (``Dataset.sensor_streams``), odometry only where the epochs hold samples."""
    have = set(dataset.sensor_streams)
    if not any(e.odometry for e in epochs):
        have.discard("odometry")
    return frozenset(have)


def _memory(cost: dict[str, Any]) -> dict[str, Any]:
    """A variant's peak memory as metrics.json records it (roverslam/resources.py): the
    process's peak while it ran and what the process held before [MiB]; KISS-ICP's are those
    of the frame pass it registers in."""
    if "peak_rss_mib" not in cost:
        return {}
    return {
        "peak_rss_mib": cost["peak_rss_mib"],
        "rss_before_mib": cost["rss_before_mib"],
        "cpu_s": cost["cpu_s"],
    }


def _observations_used(s: Any, observations: str) -> str:
    """What metrics.json records as the variant's observations."""
    if "observations" in s.needs:
        return observations
    return "scans" if "scans" in s.needs else "none"


def _estimate_problem(est: Estimate, n_epochs: int) -> str | None:
    """Why an estimate cannot be scored (a plug-in's contract: one finite pose per epoch)."""
    poses = np.asarray(est.poses, dtype=float) if est.poses is not None else np.zeros((0, 3))
    if poses.shape != (n_epochs, 3):
        return f"poses of shape {poses.shape}, expected ({n_epochs}, 3): one (x, y, psi) an epoch"
    if not np.all(np.isfinite(poses)):
        k = int(np.argmin(np.all(np.isfinite(poses), axis=1)))
        return f"a non-finite pose at epoch {k}"
    return None


def _used_association(est: Estimate) -> str | None:
    """The association the estimator reports it used (None: it associates nothing)."""
    a = est.notes.get("association")
    return a if isinstance(a, str) else None


def truth_stream(
    dataset: Dataset, observations: str
) -> tuple[list[tuple[int | None, ...]], np.ndarray]:
    """One pass over the truth stream (point labels not read): per frame, the id of each
    observation of the chosen kind, and the simulator's slip (NaN where unknown)."""
    ids, slip = [], np.full(len(dataset), np.nan)
    for i in range(len(dataset)):
        tr = dataset.frame_truth(i, point_labels=False)
        kind = tr.ideal_observation_ids if observations == "ideal" else tr.observation_ids
        ids.append(tuple(kind))
        slip[i] = tr.slip
    return ids, slip


def kiss_options(base: str, sc: Scenario | None) -> Any:
    """The KissOptions of a KISS-ICP base name: its preset (the rover's unless the entry says
    ``car``) with the entry's switches and the scenario's ``estimation.lidar_odometry``
    settings (rover preset only; a setting the scenario gives overrides the entry's)."""
    from roverslam.slam.lidar_odometry import KissOptions

    kv = spec(base).options
    opts = kv.switches()
    if kv.preset == "car":
        return KissOptions.car_default(**opts)
    sc = sc or Scenario()
    imu = {  # the IMU's stated noise
        "imu_yaw_sigma_deg": sc.sensors.imu.sigma_yaw_deg,
        "imu_tilt_sigma_deg": sc.sensors.imu.sigma_tilt_deg,
    }
    lo = sc.estimation.lidar_odometry.model_dump(exclude_none=True)
    return KissOptions.rover(**(imu | opts | lo))  # the scenario's settings win


def _read_epochs(
    dataset: Dataset,
    observations: str,
    kiss: list[str],
    q0: np.ndarray,
    progress: bool,
    sc: Scenario | None = None,
) -> tuple[list[Epoch], dict[str, Estimate], dict[str, str], tuple[list, np.ndarray | None]]:
    """One pass over the frames: epochs for the filters, scans streamed into every KISS-ICP
    variant (each scan read once). The no-ground variant gets perception's ground
    segmentation (the one landmark extraction uses), levelled with the IMU's attitude; the
    odometry-seeded variant gets each frame's odometry samples as its initial guess, and its
    checked increments (``lidar_increments``, per frame) are returned last."""
    from tqdm import tqdm

    epochs: list[Epoch] = []
    odos: dict[str, Any] = {}
    poses: dict[str, list] = {n: [] for n in kiss}
    runtime = dict.fromkeys(kiss, 0.0)
    skipped: dict[str, str] = {}
    t = np.asarray(dataset.times) if kiss else np.zeros(0)
    interval = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    it = tqdm(range(len(dataset)), desc="frames", disable=not progress, leave=False)
    for i in it:
        f = dataset[i]
        epochs.append(epoch_from_frame(f, observations))  # type: ignore[arg-type]
        if not kiss or f.scan is None:
            continue
        from roverslam.slam.lidar_odometry import KissOdometry, needs_deskew

        for n in kiss:
            if n not in odos:
                opt = kiss_options(n, sc)
                odos[n] = KissOdometry(
                    opt,
                    deskew=needs_deskew(f.scan, interval),
                    ground_mask=_ground_mask() if opt.no_ground else None,
                    T_base_lidar=dataset.T_base_lidar,
                )
            t0 = time.perf_counter()
            T = odos[n].register_frame(f)
            runtime[n] += time.perf_counter() - t0
            poses[n].append((float(f.t), T))
    runs, lidar, lidar_poses = {}, [], None
    for n, odo in odos.items():
        if len(poses[n]) != len(epochs):
            skipped[n] = f"only {len(poses[n])} of {len(epochs)} frames have scans"
            continue
        from roverslam.slam.lidar_odometry import (
            kiss_estimate,
            lidar_increments,
            map_frame_poses,
        )

        Ts = np.array([T for _, T in poses[n]])
        if n == LO_STREAM:
            lidar = lidar_increments(Ts, odo.registrations, dataset.T_base_lidar, LO_FLOOR)
            lidar_poses = map_frame_poses(Ts, dataset.T_base_lidar, _roll_pitch0(epochs))
        times = [t for t, _ in poses[n]]
        runs[n] = kiss_estimate(n, odo, times, Ts, q0, dataset.T_base_lidar, runtime[n])
    return epochs, runs, skipped, (lidar, lidar_poses)


def _roll_pitch0(epochs: list[Epoch]) -> tuple[float, float] | None:
    """The IMU's roll and pitch at the first epoch (None without a sample)."""
    steps = epochs[0].odometry if epochs else ()
    return (float(steps[-1].roll), float(steps[-1].pitch)) if steps else None


def _ground_mask():
    """Perception's ground segmentation as KISS-ICP's ground filter (points in a level frame)."""
    from roverslam.perception.ground import ground_mask

    return ground_mask


# what ``bench`` and ``score`` write into their --out folder: the only entries --force removes
RESULT_ENTRIES = (
    "metrics.json",
    "metrics.md",
    "consistency.json",
    "report.html",
    "*.png",
    "poses/",
    "poses/*_tum.txt",
    "poses/*_kitti.txt",
    "poses/*_cov.csv",
    "poses/*_map.csv",
)


def _is_metrics(data: bytes) -> bool:
    m = json.loads(data)
    return isinstance(m, dict) and isinstance(m.get("variants"), dict)


def prepare_results(out: Path, force: bool) -> Path:
    """The --out folder of ``bench`` or ``score``, checked before any work: new or empty, or
    (with ``force``) an earlier results folder of ours (its metrics.json) holding nothing but
    ``RESULT_ENTRIES``, which are removed; anything else is a DatasetError naming the foreign
    entries, nothing removed (``datasets.io.prepare_output``)."""
    from roverslam.datasets.io import Marker, prepare_output

    return prepare_output(
        Path(out), force=force, ours=RESULT_ENTRIES, marker=Marker("metrics.json", _is_metrics)
    )


def _write_outputs(
    out: Path,
    metrics: dict,
    estimates: dict[str, Estimate],
    truth: np.ndarray | None,
    rocks_xy: np.ndarray,
    figures: bool,
) -> None:
    from roverslam.app import to_json

    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "poses").mkdir(exist_ok=True)
    except OSError as err:
        raise DatasetError(f"{out}: cannot create output folder: {err.strerror}") from None
    files: dict[str, Any] = {
        "poses": {n: _write_poses(e, out / "poses") for n, e in estimates.items()}
    }
    if figures and truth is not None and estimates:
        from roverslam.slam import viz

        dist = M.distance_travelled(truth)
        if "dr" in estimates:
            files["fig5"] = str(
                viz.plot_dead_reckoning(estimates["dr"], truth, out / "fig5_dead_reckoning.png")
            )
        slam = next((e for n, e in estimates.items() if variant_family(n) == "ekf"), None) or next(
            (e for n, e in estimates.items() if variant_family(n) == "graph"), None
        )
        if slam is not None:
            files["fig6"] = str(viz.plot_slam(slam, truth, rocks_xy, out / "fig6_slam.png"))
        curves = {n: M.error_vs_distance(e.poses, truth) for n, e in estimates.items()}
        # Fig. 7a origin-aligned: the unaligned error is dominated by the sampled start's offset
        errs_o = {n: c["error_origin_m"] for n, c in curves.items()}
        title = "Position error, origin-aligned (Fig. 7a)"
        files["fig7a"] = str(
            viz.plot_error_vs_distance(dist, errs_o, out / "fig7a_error.png", title=title)
        )
        errs = {n: c["error_m"] for n, c in curves.items()}
        title = "Position error, unaligned: the start's offset included (Fig. 7a)"
        files["fig7a_unaligned"] = str(
            viz.plot_error_vs_distance(dist, errs, out / "fig7a_error_unaligned.png", title=title)
        )
        dets = {
            n: M.sqrt_det(e.online_covariances)
            for n, e in estimates.items()
            if e.online_covariances is not None
        }
        if dets:
            files["fig7b"] = str(viz.plot_sqrt_det(dist, dets, out / "fig7b_sqrt_det_P.png"))
    series = {n: consistency_series(e, truth) for n, e in estimates.items()}
    atomic_write_bytes(out / "consistency.json", to_json(clean_json(series)).encode())
    files["consistency"] = str(out / "consistency.json")
    metrics["files"] = files
    atomic_write_bytes(out / "metrics.json", to_json(metrics).encode())
    atomic_write_bytes(out / "metrics.md", markdown_table(metrics).encode())
