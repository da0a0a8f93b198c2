"""``roverslam generate``: simulate a traverse, render its LIDAR scans, write a dataset.

    build_site (sim) -> simulate_traverse (sim) -> per LIDAR epoch: render the sweep, extract
    landmark observations from it, and take the ideal sensor's (perception) -> write (datasets)

The sensor stream and the truth stream part here. Extraction levels each scan with the IMU's
roll and pitch at the scan time (the rover's own attitude estimate, never the true pose); the
true rock id of each extracted observation (the majority label of the points it was fitted to),
the ideal sensor's ids and the point labels go to the frame's ``FrameTruth``.

Frames are independent given the traverse, so they render in parallel across processes; each
frame draws its noise from its own stream ``SeedSequence(seed, spawn_key=(FRAME_STREAM, k))``,
so the bytes of frame k do not depend on the number of workers, the order frames finish in,
or on a resumed run. Every frame is written atomically; a killed run resumes at the missing
frames (datasets/format.py). ``point_files=False`` renders and extracts the same but writes no
scans (velodyne, labels, rings): the same observations, ids and truth at a fraction of the
bytes, for runs that read only observations and delete the data after (``sweep``).
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, ThreadPoolExecutor, wait
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from roverslam.datasets.card import card_figures, dataset_card
from roverslam.datasets.config import Scenario
from roverslam.datasets.dataset import Frame
from roverslam.datasets.errors import ConfigError
from roverslam.datasets.format import DatasetWriter, write_frame_files
from roverslam.datasets.records import FrameTruth, OdometryStep, Trajectory

log = logging.getLogger(__name__)
FRAME_STREAM = 0x4C494452  # "LIDR": the spawn-key prefix of the per-frame noise streams


def frame_rng(seed: int, index: int) -> np.random.Generator:
    """The noise stream of frame ``index`` (independent of every other frame's)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(FRAME_STREAM, index)))


def frame_times(truth_times: np.ndarray, period_s: float) -> np.ndarray:
    """LIDAR epochs: every ``period_s`` from the first truth time while the truth lasts."""
    t0, t1 = float(truth_times[0]), float(truth_times[-1])
    n = int(math.floor((t1 - t0) / period_s + 1e-9)) + 1
    return t0 + period_s * np.arange(n, dtype=np.float64)


# --- the per-frame work, run in worker processes ---------------------------------------------


def _window(traj: Trajectory, t: float, span_s: float) -> Trajectory:
    """The poses bracketing [t, t + span_s]: the renderer interpolates over what it is given,
    and a whole traverse (tens of thousands of poses) would cost more than the sweep."""
    lo = max(0, int(np.searchsorted(traj.times, t, side="right")) - 1)
    hi = min(len(traj), int(np.searchsorted(traj.times, t + span_s, side="left")) + 1)
    hi = max(hi, min(len(traj), lo + 2))
    return Trajectory(traj.times[lo:hi], traj.poses[lo:hi])


def attitude_at(
    odometry: tuple[OdometryStep, ...], t: float, times: np.ndarray | None = None
) -> tuple[float, float]:
    """The IMU's (roll, pitch) [rad] of the latest sample at or before ``t`` (NaN: none);
    ``times``: the samples' times, when the caller has them."""
    times = np.array([s.t for s in odometry]) if times is None else times
    k = int(np.searchsorted(times, t + 1e-9, side="right")) - 1
    return (odometry[k].roll, odometry[k].pitch) if k >= 0 else (math.nan, math.nan)


def frame_slips(trav: Any, times: np.ndarray) -> np.ndarray:
    """(F,) the truth stream's slip per frame: the mean over the wheels and over the truth
    samples in (t_{k-1}, t_k] of the longitudinal slip (Eq. 5), NaN for the first frame and
    where the rover was not driving forward (mean speed under 1 mm/s, or turning in place)."""
    t = trav.truth.times
    out = np.full(len(times), np.nan)
    wheel = np.asarray(trav.slip).mean(axis=1)
    for k in range(1, len(times)):
        sel = (t > times[k - 1]) & (t <= times[k] + 1e-9)
        if sel.any() and np.mean(trav.speed_m_s[sel]) > 1e-3:
            out[k] = float(np.mean(wheel[sel]))
    return out


@dataclass(frozen=True)
class LoopFrames:
    """What the closed loop sensed at its epochs, for frames made from them (``--navigate``):
    the IMU's roll and pitch [rad] that levelled each epoch's scan, (F, 2), and the
    observations its estimator and map took, per epoch (None: the loop made no scan there)."""

    attitude: np.ndarray
    observations: tuple[tuple[Any, ...] | None, ...]

    def check(self, index: int, obs: list[Any]) -> None:
        """RuntimeError unless frame ``index``'s observations are the loop's, to the bit."""
        want = self.observations[index]
        if want is not None and not same_observations(want, obs):
            raise RuntimeError(
                f"frame {index}: the observations rendered again differ from the loop's"
            )


def same_observations(a: Any, b: Any) -> bool:
    """Whether two sequences of ``RangeBearing`` hold the same bits (time, range, bearing,
    covariance)."""
    return len(a) == len(b) and all(
        (x.t, x.range, x.bearing) == (y.t, y.range, y.bearing)
        and np.array_equal(x.covariance, y.covariance)
        for x, y in zip(a, b, strict=True)
    )


class FrameMaker:
    """Renders, extracts and observes LIDAR epochs of one traverse: over the sweep along the
    truth, or (``loop``, ``--navigate``) the closed loop's epochs, ``truth`` holding each
    frame's pose, each scan rendered at its pose as the loop renders it (no motion during the
    sweep) and levelled with the loop's IMU reading. Builds the site, the scene and the
    renderer once (Open3D scenes do not pickle, so each worker process makes its
    own; the site is rebuilt from its seed, bit for bit, unless the caller hands it over)."""

    def __init__(
        self,
        scenario: Scenario,
        seed: int,
        truth: Trajectory,
        nthreads: int,
        odometry: tuple[OdometryStep, ...] = (),
        slips: np.ndarray | None = None,
        site: Any = None,
        loop: LoopFrames | None = None,
    ) -> None:
        from roverslam.perception.lidar import lidar_model, mount_from_config
        from roverslam.perception.renderer import LidarRenderer
        from roverslam.perception.scene import LidarScene
        from roverslam.scan_pipeline import extract_params_for
        from roverslam.sim.terrain import build_site

        self.scenario, self.seed, self.truth, self.odometry = scenario, seed, truth, odometry
        self._odometry_t = np.array([s.t for s in odometry])
        self.slips = slips  # per frame index (truth), or None
        self.loop = loop  # the closed loop's epochs: ``truth`` holds the pose of each frame
        self.site = build_site(scenario, seed=seed) if site is None else site
        self.scene = LidarScene.from_site(self.site)
        self.model = lidar_model(scenario.sensors.lidar)
        self.extract_params = extract_params_for(scenario)
        self.mount = mount_from_config(scenario)
        self.lidar_traj = Trajectory(truth.times, truth.poses @ self.mount)
        self.renderer = LidarRenderer(self.scene, self.model, nthreads=nthreads)

    def render(self, index: int, t: float) -> Any:
        """The scan of epoch ``index`` alone (the renderer's own cost, for benchmarks; the
        open-loop frames')."""
        traj = _window(self.lidar_traj, t, self.model.sweep_s)
        return self.renderer.render(traj, t, frame_rng(self.seed, index))

    def __call__(self, index: int, t: float) -> tuple[Frame, FrameTruth, float]:
        """One epoch's frame (scan, extracted and ideal observations), its truth and its
        compute time."""
        from roverslam.perception.evaluation import observation_ids
        from roverslam.perception.ideal import ideal_observations
        from roverslam.perception.landmarks import (
            extract_observations,
            level_from_attitude,
            offset_from_attitude,
        )
        from roverslam.perception.renderer import interpolate_poses

        t0 = time.perf_counter()
        rng = frame_rng(self.seed, index)
        if self.loop is None:
            res = self.renderer.render_full(
                _window(self.lidar_traj, t, self.model.sweep_s), t, rng, truth=False
            )
            roll, pitch = attitude_at(self.odometry, t, self._odometry_t)  # the IMU's
            T_wb = interpolate_poses(_window(self.truth, t, 0.0), np.array([t]))[0]
        else:  # the loop's scan: rendered at the epoch's pose, levelled with its IMU reading
            T_wb = self.truth.poses[index]
            res = self.renderer.render_full(T_wb @ self.mount, t, rng, truth=False)
            roll, pitch = self.loop.attitude[index]
        obs, support = extract_observations(
            res.scan,
            self.model,
            self.extract_params,
            T_level_lidar=level_from_attitude(roll, pitch, self.mount),
            offset_xy=offset_from_attitude(roll, pitch, self.mount),
        )
        if self.loop is not None:
            self.loop.check(index, obs)
        T_wl = T_wb @ self.mount
        ideal, ideal_ids = ideal_observations(
            self.scene,
            T_wl,
            self.site.rocks,
            self.scenario.sensors.lidar,
            t,
            rng,
            T_world_base=T_wb,
        )
        frame = Frame(index, float(t), (), tuple(obs), tuple(ideal), res.scan)
        slip = float(self.slips[index]) if self.slips is not None else float("nan")
        truth = FrameTruth(
            index, T_wb, observation_ids(support, res.labels), tuple(ideal_ids), res.labels, slip
        )
        return frame, truth, time.perf_counter() - t0


_WORKER: FrameMaker | None = None  # one per worker process
_POINT_FILES = True  # whether the worker writes the scans' files


def _init_worker(
    scenario: Scenario,
    seed: int,
    truth: Trajectory,
    nthreads: int,
    odometry: tuple[OdometryStep, ...],
    slips: np.ndarray,
    point_files: bool = True,
    loop: LoopFrames | None = None,
) -> None:
    global _WORKER, _POINT_FILES
    _WORKER = FrameMaker(scenario, seed, truth, nthreads, odometry, slips, loop=loop)
    _POINT_FILES = point_files


def _light(frame: Frame, truth: FrameTruth) -> tuple[Frame, FrameTruth]:
    """The frame and truth without their point arrays (what the writer's record needs)."""
    return replace(frame, scan=None), replace(truth, point_labels=None)


def _worker_frame(index: int, t: float, out: Path) -> tuple[Frame, FrameTruth, float, float, int]:
    """Make and write one frame in a worker: only its observations, ids and point count
    travel back."""
    assert _WORKER is not None, "worker process not initialised"
    frame, truth, dt = _WORKER(index, t)
    t0 = time.perf_counter()
    write_frame_files(out, frame, truth, point_files=_POINT_FILES)
    return (*_light(frame, truth), dt, time.perf_counter() - t0, len(frame.scan))


# --- the pipeline ----------------------------------------------------------------------------


def _progress(total: int, initial: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        desc="generate",
        unit="frame",
        file=sys.stderr,
        disable=not enabled,
        dynamic_ncols=True,
    )


@dataclass
class _Tally:
    """Records each finished frame with the writer and sums its render and write times."""

    writer: DatasetWriter
    bar: Any  # tqdm progress bar
    render_s: float = 0.0
    write_s: float = 0.0

    def __call__(self, frame: Frame, truth: FrameTruth, dt: float, dt_write: float, points: int):
        self.writer.record(frame, truth, points)
        self.render_s += dt
        self.write_s += dt_write
        self.bar.update(1)


def _make_here(
    make: FrameMaker, todo: list[int], times: np.ndarray, out: Path, point_files: bool, tally
) -> None:
    """Frames ``todo`` in this process: the next frame renders while a thread writes this one."""

    def timed_write(frame: Frame, truth: FrameTruth) -> float:
        t_w = time.perf_counter()
        write_frame_files(out, frame, truth, point_files=point_files)
        return time.perf_counter() - t_w

    with ThreadPoolExecutor(1) as io:
        pending = None
        for k in todo:
            frame, truth_k, dt = make(k, float(times[k]))
            if pending is not None:
                tally(*pending[0], pending[1].result(), pending[2])
            fut = io.submit(timed_write, frame, truth_k)
            pending = ((*_light(frame, truth_k), dt), fut, len(frame.scan))
        if pending is not None:
            tally(*pending[0], pending[1].result(), pending[2])


def _make_in_pool(
    workers: int, initargs: tuple, todo: list[int], times: np.ndarray, out: Path, tally
) -> None:
    """Frames ``todo`` in ``workers`` processes (``_init_worker(*initargs)`` in each), each
    writing its own frames; recorded in the order they finish."""
    ctx = multiprocessing.get_context("spawn")  # Open3D/TBB threads do not survive fork
    with ProcessPoolExecutor(
        workers, mp_context=ctx, initializer=_init_worker, initargs=initargs
    ) as pool:
        pending = {pool.submit(_worker_frame, k, float(times[k]), out) for k in todo}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                tally(*fut.result())


@dataclass
class _Drive:
    """The traverse a dataset records: its site and ``TraverseResult``, the frame times (F,)
    [s], the true base pose at each (``truth``), the truth's slip per frame, the
    proprioception stream the dataset holds and the simulation's time [s]; for the closed
    loop also its epochs (``loop``), its modes and its metrics (``roverslam navigate``'s)."""

    site: Any
    trav: Any
    times: np.ndarray
    truth: Trajectory
    slips: np.ndarray
    odometry: tuple[OdometryStep, ...]
    sim_s: float
    loop: LoopFrames | None = None
    mode: dict[str, Any] | None = None
    metrics: dict[str, Any] | None = None

    @property
    def render_truth(self) -> Trajectory:
        """The poses a frame maker renders along: the traverse's truth, or the loop's epochs."""
        return self.trav.truth if self.loop is None else self.truth


def _simulate(scenario: Scenario, seed: int, traverse: Any, progress: bool) -> _Drive:
    """The open-loop traverse (``traverse`` when given): planned on the known rocks, steered on
    the true pose; frames every LIDAR period along it."""
    from roverslam.sim.terrain import build_site
    from roverslam.sim.traverse import simulate_traverse

    site = build_site(scenario, seed=seed)
    t0 = time.perf_counter()
    if traverse is None:
        traverse = simulate_traverse(scenario, site, seed=seed, progress=progress)
    sim_s = time.perf_counter() - t0
    times, truth, slips = _frame_truth(scenario, traverse)
    return _Drive(site, traverse, times, truth, slips, traverse.odometry, sim_s)


def drive_mode(map_: str, pose: str) -> dict[str, Any]:
    """The manifest's ``drive`` record of a closed-loop dataset: the loop's map and pose modes
    (the pose as run, ``navigate_modes.pose_variant``); ConfigError for a mode the loop does
    not run (``navigate_modes.check_modes``, the messages of ``roverslam navigate``)."""
    from roverslam.navigate_modes import check_modes, pose_variant

    check_modes(map_, pose)
    return {"closed_loop": True, "map": map_, "pose": pose_variant(pose)[0]}


def _closed_loop(
    scenario: Scenario, seed: int, pose: str, mode: dict[str, Any], progress: bool
) -> _Drive:
    """The closed loop (``roverslam navigate``, the same run bit for bit; ``pose`` the
    ``--pose`` value, ``mode`` its ``drive_mode``): its frames are its LIDAR epochs, its
    streams the odometry and IMU samples its estimator and map took. RuntimeError if the
    dataset's split of that stream into frames (``datasets.tables.partition_odometry``)
    would not give each epoch its own samples."""
    from roverslam.datasets.tables import partition_odometry
    from roverslam.navigate import navigate
    from roverslam.sim.terrain import build_site

    site = build_site(scenario, seed=seed)
    t0 = time.perf_counter()
    nav = navigate(scenario, None, map=mode["map"], pose=pose, seed=seed, site=site,
                   progress=progress, figure=False)  # fmt: skip
    sim_s = time.perf_counter() - t0
    sensed = nav.sensed
    times = np.array([e.t_s for e in sensed], dtype=np.float64)
    truth = Trajectory(times, np.array([e.T_world_base for e in sensed], dtype=np.float64))
    odometry = tuple(s for e in sensed for s in e.odometry)
    if partition_odometry(odometry, times) != [e.odometry for e in sensed]:
        raise RuntimeError("navigate: the epochs' odometry does not split at the frame times")
    loop = LoopFrames(
        np.array([[e.roll, e.pitch] for e in sensed], dtype=np.float64).reshape(-1, 2),
        tuple(e.observations if e.scanned else None for e in sensed),
    )
    slips = frame_slips(nav.traverse, times)
    metrics = {k: v for k, v in nav.metrics.items() if k != "files"}
    return _Drive(site, nav.traverse, times, truth, slips, odometry, sim_s, loop, mode, metrics)


def _todo(n_frames: int, done: set[int], stop_after: int | None) -> list[int]:
    """The frames still to make, in order: those not ``done``, at most ``stop_after``."""
    todo = [k for k in range(n_frames) if k not in done]
    return todo if stop_after is None else todo[: max(0, stop_after)]


def _frame_truth(scenario: Scenario, trav: Any) -> tuple[np.ndarray, Trajectory, np.ndarray]:
    """The LIDAR epochs of a traverse, the true base pose at each and the truth's slip per
    frame."""
    from roverslam.perception.renderer import interpolate_poses

    times = frame_times(trav.truth.times, scenario.sensors.lidar.period_s)
    return times, Trajectory(times, interpolate_poses(trav.truth, times)), frame_slips(trav, times)


def _finish(
    writer: DatasetWriter, scenario: Scenario, seed: int, drive: _Drive, point_files: bool
) -> tuple[dict[str, Any], float]:
    """Write the streams, the card and the manifest of a complete dataset; returns the card's
    figures and the time [s] the writing took."""
    truth, rocks = drive.truth, drive.site.rocks
    points = writer.points_per_scan(len(truth))
    n_ext, n_ideal = writer.observation_counts()
    figures = card_figures(truth, points, len(rocks), n_ext, n_ideal, len(drive.odometry))
    card = dataset_card(scenario, seed, figures, rocks, point_files=point_files)
    if drive.mode is not None:
        card += closed_loop_card(drive.mode, seed)
    t_w = time.perf_counter()
    writer.finish(truth.times, drive.odometry, truth, rocks, card)
    return figures, time.perf_counter() - t_w


def closed_loop_card(mode: dict[str, Any], seed: int) -> str:
    """The card's section on a dataset driven in the closed loop (``mode``: ``drive_mode``)."""
    planned = "scenario's rocks" if mode["map"] == "known" else "hazard map of its own scans"
    steered = "the true pose" if mode["pose"] == "truth" else f"its {mode['pose']} estimate"
    return (
        "\n## Driven in the closed loop\n\n"
        f"This traverse is `roverslam navigate --map {mode['map']} --pose {mode['pose']} "
        f"--seed {seed}` (manifest.json `drive`): the rover planned on the {planned} and "
        f"steered on {steered}. The frames are the loop's LIDAR epochs; each scan is rendered "
        "at the epoch's true pose (no motion during the sweep, as the loop renders it), and "
        "the scans, extracted observations, odometry and IMU samples are the ones the loop's "
        "estimator and map took. The ideal observations and the truth files are the "
        "simulator's, as in any dataset.\n"
    )


def _workers(workers: int | None, n_todo: int) -> int:
    """The rendering processes: ``workers`` (default the CPU count) capped at the CPUs, with a
    warning, and at the ``n_todo`` frames to render; at least 1."""
    if workers and workers > (os.cpu_count() or 1):  # more processes than CPUs: no faster
        log.warning("--workers %d: more than the %d CPUs; capped", workers, os.cpu_count() or 1)
        workers = os.cpu_count() or 1
    return max(1, min(workers or os.cpu_count() or 1, n_todo or 1))


def _render(workers, scenario, seed, drive: _Drive, todo, out, point_files, tally) -> None:
    """Render and write the ``todo`` frames, here (one worker) or in a pool of ``workers``;
    the tally's progress bar is closed after, whatever happens."""
    d = drive
    try:
        if workers == 1:
            make = FrameMaker(scenario, seed, d.render_truth, 0, d.odometry, d.slips, d.site,
                              d.loop)  # fmt: skip
            _make_here(make, todo, d.times, out, point_files, tally)
        elif todo:
            initargs = (scenario, seed, d.render_truth, 1, d.odometry, d.slips, point_files,
                        d.loop)  # fmt: skip
            _make_in_pool(workers, initargs, todo, d.times, out, tally)
    finally:
        tally.bar.close()


def extraction_stamp() -> dict[str, int]:
    """What a dataset's manifest records of the extractor that made its observations
    (``perception.landmarks.EXTRACTOR_VERSION``)."""
    from roverslam.perception.landmarks import EXTRACTOR_VERSION

    return {"version": EXTRACTOR_VERSION}


def extracted_otherwise(manifest: dict[str, Any]) -> bool:
    """Whether a dataset's ``manifest`` records another extractor than this one (or none): its
    observations are not what ``generate`` would write now."""
    return manifest.get("extraction") != extraction_stamp()


def generate(
    scenario: Scenario,
    out: Path,
    *,
    seed: int | None = None,
    force: bool = False,
    workers: int | None = None,
    progress: bool = False,
    stop_after: int | None = None,
    traverse: Any = None,
    point_files: bool = True,
    navigate: bool = False,
    map: str = "known",  # noqa: A002 - the command's option name
    pose: str = "truth",
) -> dict[str, Any]:
    """Generate the scenario's dataset into ``out``; returns its figures and timings.

    ``navigate``: the traverse is the closed loop ``roverslam navigate --map MAP --pose POSE``
    of this seed (roverslam/navigate.py, the same run bit for bit) instead of the open-loop
    one; the frames are its LIDAR epochs, and the scans, extracted observations, odometry and
    IMU those its estimator and map took (``_closed_loop``); the manifest's ``drive``, the
    card and the result's ``drive`` and ``navigate`` (the loop's metrics) say so. A killed
    run resumes only as the same drive. ConfigError for a mode the loop does not run (before
    the folder is touched) and for a ``traverse`` given with it.

    ``workers``: processes rendering frames (default: the CPU count; 1 renders in this
    process). ``stop_after=k`` writes at most k new frames and stops as a killed run would
    (``complete`` False in the result); running again resumes. ``traverse``: a
    ``TraverseResult`` of this scenario and seed already simulated (the demo reuses its own).
    ``point_files`` False: no velodyne/labels/rings files (the manifest and card say so); the
    observations, ids and truth files are the same bytes as with them. ``force``: replace a
    dataset roverslam wrote at ``out``, removing only its own entries; a folder holding
    anything else, the current folder and symbolic links are refused with a DatasetError
    naming them (``DatasetWriter.begin``, ``datasets.io.prepare_output``).
    """
    from roverslam.perception.lidar import mount_from_config

    t_start = time.perf_counter()
    seed = scenario.seed if seed is None else int(seed)
    out = Path(out)
    mode = drive_mode(map, pose) if navigate else None
    if mode is not None and traverse is not None:
        raise ConfigError("generate --navigate drives its own traverse; pass no traverse")
    mount = mount_from_config(scenario)
    writer = DatasetWriter(
        out,
        scenario,
        seed=seed,
        mount=mount,
        force=force,
        point_files=point_files,
        drive=mode,
        extraction=extraction_stamp(),
    )
    done = writer.begin()
    if mode is None:
        drive = _simulate(scenario, seed, traverse, progress)
    else:
        drive = _closed_loop(scenario, seed, pose, mode, progress)
    times, trav = drive.times, drive.trav
    todo = _todo(len(times), done, stop_after)
    workers = _workers(workers, len(todo))
    tally = _Tally(writer, _progress(len(times), len(done), progress))
    _render(workers, scenario, seed, drive, todo, out, point_files, tally)
    complete = len(done) + len(todo) == len(times)
    summary: dict[str, Any] = {
        "out": str(out),
        "seed": seed,
        "frames": len(times),
        "frames_resumed": len(done),
        "frames_rendered": len(todo),
        "complete": complete,
        "workers": workers,
        "point_files": point_files,
        "traverse": {k: v for k, v in trav.summary.items() if k != "wall_time_s"},
        "timing_s": {
            "simulate": drive.sim_s,
            "render_cpu": tally.render_s,
            "write": tally.write_s,
        },
    }
    if mode is not None:
        summary["drive"], summary["navigate"] = mode, drive.metrics
    if complete:
        summary["figures"], finish_s = _finish(writer, scenario, seed, drive, point_files)
        summary["timing_s"]["write"] = tally.write_s + finish_s
    summary["timing_s"]["wall"] = time.perf_counter() - t_start
    return summary
