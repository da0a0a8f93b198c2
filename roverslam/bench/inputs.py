"""What a bench run reads from a dataset: the estimators' epochs and the KISS-ICP runs (one pass
over the frames), the start pose, the sensor inputs the dataset offers, and, apart, the truth
stream's ids and slip that only the scoring and the ``*-oracle`` variants get.

Seeds: ``np.random.SeedSequence(seed).spawn(2)`` gives the start draw and the EKF's random
landmark choice, independent of the generator that made the data (sharing one stream lets the
choice "see" the noise).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from roverslam.bench.detect import Redetector, detector_name, detector_spec
from roverslam.bench.settings import LO_FLOOR, LO_STREAM, initial_covariance, noise_from_scenario
from roverslam.datasets.config import Scenario
from roverslam.datasets.dataset import Dataset
from roverslam.resources import measured
from roverslam.slam.estimate import Epoch, Estimate, epoch_from_frame
from roverslam.slam.motion import OdometryNoise
from roverslam.slip_prior import with_slip_prior
from roverslam.variants import VariantSpec, missing_inputs, spec


@dataclass
class BenchInputs:
    """The sensor stream of one bench run and what it was read with (no truth but the start)."""

    specs: dict[str, VariantSpec]  # the run's variants, in order
    kiss: list[str]  # its KISS-ICP variants
    lo: list[str]  # its variants fusing LIDAR odometry (LO_STREAM)
    noise: OdometryNoise  # with the slip prior where the run has a slip model
    P0: np.ndarray  # (3, 3) initial covariance [m^2, m^2, rad^2]
    walk: float  # landmark_walk_m of the EKF and graph [m]
    truth: np.ndarray | None  # (N, 3) true planar poses, for the start and scoring only
    q0: np.ndarray  # (3,) start pose (x [m], y [m], psi [rad]), world frame
    choice_seed: int  # the EKF's random landmark choice
    epochs: list[Epoch]
    kiss_runs: dict[str, Estimate]
    skipped: dict[str, str]  # variant -> why it cannot run on the dataset
    lidar: list  # LO_STREAM's checked increments, per frame
    lidar_poses: np.ndarray | None  # LO_STREAM's base poses in its map frame
    pass_cost: dict[str, Any]  # time and peak memory of the frame pass
    available: frozenset[str]  # the dataset's sensor inputs (variants.INPUTS)
    detector: Redetector | None = None  # observations rocks:NAME: the detector that made them


def read_inputs(
    dataset: Dataset,
    names: list[str],
    *,
    seed: int,
    observations: str,
    start: str,
    slip_model: bool,
    progress: bool,
    walk_m: float | None = None,
) -> BenchInputs:
    """The run's sensor stream and settings: the noise (``slip_model`` False: the paper's, no
    slip expected; else the scenario's ``estimation`` with its slip prior), P0, the start
    pose, one pass over the frames, and the reasons of variants the dataset cannot run.
    ``observations`` ``rocks:NAME``: each scan's rocks re-detected by NAME (bench/detect.py;
    DatasetError when the dataset has no scans). ``walk_m``: the landmark walk [m] of the
    EKF and graphs in place of the rule below (the scenario's ``estimation.landmark_walk_m``
    on extracted or re-detected observations, none on the ideal sensor's)."""
    sc = dataset.scenario
    noise, P0 = noise_from_scenario(sc, slip_model), initial_covariance(sc)
    # observations from the scans (recorded or re-detected): their per-rock share of error
    # (slam/ekf.py, landmark_walk_m); the ideal sensor's errors are white
    if walk_m is not None:
        walk = float(walk_m)
    elif observations == "ideal":
        walk = 0.0
    else:
        walk = (sc or Scenario()).estimation.landmark_walk_m
    detector = None
    if detector_name(observations) is not None:
        detector = Redetector(detector_spec(observations), dataset)
    gt = dataset.groundtruth
    truth = gt.planar if gt is not None else None
    ss_start, ss_choice = np.random.SeedSequence(seed).spawn(2)
    q0 = start_pose(truth, start, sc, P0, ss_start)
    specs = {n: spec(n) for n in names}
    kiss = [n for n in names if specs[n].family == "kiss"]
    lo = [n for n in names if getattr(specs[n].options, "motion", None) is not None]
    streams = kiss + [LO_STREAM] * (bool(lo) and LO_STREAM not in kiss)
    with measured() as pass_cost:  # the frame pass, KISS-ICP's registrations in it
        epochs, kiss_runs, skipped, (lidar, lidar_poses) = read_epochs(
            dataset, observations, streams, q0, progress, sc, detector
        )
    available = dataset_inputs(dataset, epochs)
    if slip_model:  # estimation.slip_prior: the constant, or the slip table at the IMU's pitch
        noise = with_slip_prior(noise, sc, epochs)
    inputs = BenchInputs(
        specs=specs,
        kiss=kiss,
        lo=lo,
        noise=noise,
        P0=P0,
        walk=walk,
        truth=truth,
        q0=q0,
        choice_seed=int(ss_choice.generate_state(1)[0]),
        epochs=epochs,
        kiss_runs=kiss_runs,
        skipped=skipped,
        lidar=lidar,
        lidar_poses=lidar_poses,
        pass_cost=pass_cost,
        available=available,
        detector=detector,
    )
    _skip_missing(inputs, names)
    return inputs


def _skip_missing(inputs: BenchInputs, names: list[str]) -> None:
    """Adds to ``inputs.skipped`` each variant whose inputs the dataset lacks, with the reason."""
    skipped, kiss_runs = inputs.skipped, inputs.kiss_runs
    # the shared LIDAR stream's reason when only ekf-lo asked for it
    lo_why = skipped.get(LO_STREAM) if LO_STREAM in names else skipped.pop(LO_STREAM, None)
    for n in names:
        why = missing_inputs(n, inputs.available)
        if why is None and n in inputs.kiss and n not in kiss_runs:
            why = skipped.get(n, "the dataset has no scans")
        if why is None and n in inputs.lo and LO_STREAM not in kiss_runs:
            why = lo_why or "the dataset has no scans"
        if why is not None:
            skipped[n] = why


def start_pose(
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


def dataset_inputs(dataset: Dataset, epochs: list[Epoch]) -> frozenset[str]:
    """The sensor inputs (variants.INPUTS) of a run: the dataset's streams
    (``Dataset.sensor_streams``), odometry only where the epochs hold samples."""
    have = set(dataset.sensor_streams)
    if not any(e.odometry for e in epochs):
        have.discard("odometry")
    return frozenset(have)


def truth_stream(
    dataset: Dataset, observations: str
) -> tuple[list[tuple[int | None, ...]], np.ndarray]:
    """One pass over the truth stream (point labels not read): per frame, the id of each
    observation of the chosen kind (``rocks:NAME``: the recorded extracted ones'; its own are
    ``detect.detected_ids``'), and the simulator's slip (NaN where unknown)."""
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


def read_epochs(
    dataset: Dataset,
    observations: str,
    kiss: list[str],
    q0: np.ndarray,
    progress: bool,
    sc: Scenario | None = None,
    detector: Redetector | None = None,
) -> tuple[list[Epoch], dict[str, Estimate], dict[str, str], tuple[list, np.ndarray | None]]:
    """One pass over the frames: epochs for the filters (their observations the
    ``detector``'s when given), scans streamed into every KISS-ICP variant (each scan read
    once). The no-ground variant gets perception's ground segmentation (the one landmark
    extraction uses), levelled with the IMU's attitude; the odometry-seeded variant gets each
    frame's odometry samples as its initial guess, and its checked increments
    (``lidar_increments``, per frame) are returned last."""
    from tqdm import tqdm

    epochs: list[Epoch] = []
    odos: dict[str, Any] = {}
    poses: dict[str, list] = {n: [] for n in kiss}
    runtime = dict.fromkeys(kiss, 0.0)
    t = np.asarray(dataset.times) if kiss else np.zeros(0)
    interval = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    it = tqdm(range(len(dataset)), desc="frames", disable=not progress, leave=False)
    for i in it:
        f = dataset[i]
        epoch = epoch_from_frame(f, "ideal" if detector else observations)  # type: ignore[arg-type]
        epochs.append(epoch if detector is None else replace(epoch, observations=detector(f)))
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
    return epochs, *_kiss_runs(dataset, epochs, odos, poses, runtime, q0)


def _kiss_runs(
    dataset: Dataset,
    epochs: list[Epoch],
    odos: dict[str, Any],
    poses: dict[str, list],
    runtime: dict[str, float],
    q0: np.ndarray,
) -> tuple[dict[str, Estimate], dict[str, str], tuple[list, np.ndarray | None]]:
    """The KISS-ICP estimates of a frame pass, the variants short of scans (skipped, with the
    reason), and LO_STREAM's checked increments and map-frame base poses."""
    runs, skipped, lidar, lidar_poses = {}, {}, [], None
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
    return runs, skipped, (lidar, lidar_poses)


def _roll_pitch0(epochs: list[Epoch]) -> tuple[float, float] | None:
    """The IMU's roll and pitch at the first epoch (None without a sample)."""
    steps = epochs[0].odometry if epochs else ()
    return (float(steps[-1].roll), float(steps[-1].pitch)) if steps else None


def _ground_mask():
    """Perception's ground segmentation as KISS-ICP's ground filter (points in a level frame)."""
    from roverslam.perception.ground import ground_mask

    return ground_mask
