"""The perception pipelines behind ``render`` and ``landmarks``: sim -> perception -> files.

Before a traverse is simulated, a scan time ``t`` puts the rover on the straight start -> target
line at the mission's nominal speed (``mission.v0_m_per_h``), on the terrain (height and tilt
from ``roverslam.sim.terrain``); ``traverse`` takes the pose from ``simulate_traverse`` instead.
Library functions a notebook can call; the commands (roverslam/cli/cmd_perception.py) print.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from roverslam.datasets.config import Scenario
from roverslam.datasets.errors import ConfigError
from roverslam.datasets.io import atomic_write_bytes


def straight_line_pose(scenario, heightfield, t: float) -> np.ndarray:
    """(4, 4) T_world_base at mission time ``t`` on the straight start -> target line at the
    nominal speed, standing on the terrain (z and tilt from the ground under it)."""
    from roverslam.sim.terrain import terrain_height, terrain_normal

    ms = scenario.mission
    s, g = np.asarray(ms.start_m, float), np.asarray(ms.target_m, float)
    length = float(np.hypot(*(g - s)))
    u = (g - s) / length if length > 0 else np.array([1.0, 0.0])
    d = min(ms.v0_m_per_h / 3600.0 * max(t, 0.0), length)
    x, y = s + d * u
    n = terrain_normal(heightfield, x, y)
    h = np.array([u[0], u[1], 0.0])
    ex = h - (h @ n) * n
    ex /= np.linalg.norm(ex)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([ex, np.cross(n, ex), n])
    T[:3, 3] = [x, y, float(terrain_height(heightfield, x, y))]
    return T


def straight_line_end_s(scenario) -> float:
    """Mission time [s] at which the straight line reaches the target at the nominal speed
    (0 when the speed is 0: the rover stays at the start)."""
    ms = scenario.mission
    v = ms.v0_m_per_h / 3600.0
    return math.dist(ms.start_m, ms.target_m) / v if v > 0 else 0.0


def check_at(t: float, end_s: float | None, what: str) -> None:
    """Refuse a scan time outside [0, end of the traverse] (ConfigError naming ``--at``)."""
    if not math.isfinite(t) or t < 0.0 or (end_s is not None and t > end_s):
        span = f"[0, {end_s:.6g}] s ({what})" if end_s is not None else "at least 0 s"
        raise ConfigError(f"--at: {t:g} s is outside the traverse: give a time in {span}")


def _lidar_trajectory(scenario, site, t: float, sweep_s: float, traverse: bool):
    """T_world_lidar over the sweep [t, t + sweep] and T_world_base at t; ConfigError naming
    ``--at`` for a ``t`` outside [0, end of the traverse] (the simulated one with ``traverse``,
    else the straight line's arrival at the nominal speed)."""
    from roverslam.datasets.records import Trajectory
    from roverslam.perception.lidar import mount_from_config
    from roverslam.perception.renderer import interpolate_poses

    mount = mount_from_config(scenario)
    times = np.array([t, t + sweep_s])
    if traverse:
        from roverslam.sim.traverse import simulate_traverse

        truth = simulate_traverse(scenario, site).truth
        check_at(t, float(truth.times[-1]), "the simulated traverse")
        base = interpolate_poses(truth, times)
    else:
        check_at(t, straight_line_end_s(scenario), "the straight line at mission.v0_m_per_h")
        base = np.stack([straight_line_pose(scenario, site.heightfield, tt) for tt in times])
    return Trajectory(times, base @ mount), base[0]


def lidar_for(scenario, preset: str | None):
    """The LIDAR model: the named preset, else the scenario's ``sensors.lidar``."""
    from roverslam.perception.lidar import lidar_model
    from roverslam.perception.lidar import preset as get_preset

    return get_preset(preset) if preset else lidar_model(scenario.sensors.lidar)


def extract_params_for(scenario):
    """The landmark extractor's parameters for ``scenario``: ``ExtractParams()`` with the
    scenario's rock population as its size prior (``site_prior``)."""
    from roverslam.perception.landmarks import ExtractParams

    return site_prior(ExtractParams(), scenario)


def site_prior(params, scenario):
    """``params`` (``ExtractParams``) with the scenario's rock population (its Golombek-Rapp
    abundance, diameters and burial, ``site.rocks``: the site knowledge a mission has from
    orbit) as the size prior, where ``params`` keep the defaults' population; a population
    set otherwise stays."""
    from dataclasses import replace

    from roverslam.perception.landmarks import ExtractParams

    d = ExtractParams()
    keys = ("population_k", "population_diameter_m", "population_burial_fraction")
    if any(getattr(params, k) != getattr(d, k) for k in keys):
        return params
    rocks = scenario.site.rocks
    return replace(
        params,
        population_k=rocks.abundance_k,
        population_diameter_m=(rocks.min_diameter_m, rocks.max_diameter_m),
        population_burial_fraction=rocks.burial_fraction,
    )


def render_scan(
    scenario, out: Path, t: float, preset: str | None, seed: int | None, traverse: bool = False
) -> dict[str, Any]:
    """Render one scan at mission time ``t``; write scan.ply, scan.pcd, range_image.png."""
    from roverslam.datasets.ply import write_points_ply
    from roverslam.perception.pcd import write_scan_pcd
    from roverslam.perception.renderer import LidarRenderer
    from roverslam.perception.scene import LidarScene
    from roverslam.perception.viz import plot_range_image
    from roverslam.sim.terrain import build_site

    model = lidar_for(scenario, preset)
    site = build_site(scenario)
    t0 = time.perf_counter()
    scene = LidarScene.from_site(site)
    scene_s = time.perf_counter() - t0
    traj, T_wb = _lidar_trajectory(scenario, site, t, model.sweep_s, traverse)
    renderer = LidarRenderer(scene, model)
    rng = np.random.default_rng(scenario.seed if seed is None else seed)
    t0 = time.perf_counter()
    res = renderer.render_full(traj, t, rng)
    render_s = time.perf_counter() - t0
    scan, labels = res.scan, res.labels
    files = {
        "ply": out / "scan.ply",
        "pcd": out / "scan.pcd",
        "range_image": out / "range_image.png",
        "undistorted_ply": out / "undistorted.ply",
    }
    attrs = dict(
        intensity=scan.intensity, ring=scan.ring, time_offset=scan.time_offset, label=labels
    )
    write_points_ply(files["ply"], scan.points, **attrs)
    write_points_ply(files["undistorted_ply"], res.undistorted, **attrs)
    write_scan_pcd(files["pcd"], scan, labels)
    plot_range_image(scan, model, files["range_image"], labels=labels)
    return {
        "preset": model.name,
        "t_s": t,
        "n_rays": model.n_rays,
        "n_points": len(scan),
        "n_rock_points": int((labels > 0).sum()),
        "rocks_hit": int(len(np.unique(labels[labels > 0]))),
        "T_world_base": T_wb,
        "scene_build_s": scene_s,
        "render_s": render_s,
        "files": {k: str(v) for k, v in files.items()},
    }


def _stations(scenario, spacing_m: float) -> np.ndarray:
    ms = scenario.mission
    length = math.dist(ms.start_m, ms.target_m)
    d = np.arange(0.0, length + 1e-9, spacing_m)
    v = ms.v0_m_per_h / 3600.0
    return d / v if v > 0 else np.zeros(1)


class _Scores:
    """Per-scan extraction scores, timings and counts of one ``evaluate_landmarks`` run."""

    def __init__(self) -> None:
        self.scores: list = []
        self.times_ms: list[float] = []
        self.n_points: list[int] = []
        self.n_ideal: list[int] = []

    def add(self, scan, labels, model, T_wl, T_wb, rocks, ideal=None, params=None) -> None:
        """Extract rocks from ``scan`` levelled by the pose (with ``params``, see
        ``extract_params_for``), score them against ``rocks``; ``ideal``: a callable giving
        the ideal sensor's observations of the same pose."""
        from roverslam.perception.evaluation import score_scan
        from roverslam.perception.landmarks import detect_rocks, level_from_pose

        T_lev = level_from_pose(T_wl, T_wb)
        t0 = time.perf_counter()
        dets = detect_rocks(scan, model, params, T_level_lidar=T_lev)
        self.times_ms.append((time.perf_counter() - t0) * 1e3)
        self.n_points.append(len(scan))
        self.scores.append(score_scan(dets, labels, rocks, T_wl, T_lev))
        if ideal is not None:
            self.n_ideal.append(len(ideal()[0]))


def _score_dataset(source: Path, preset: str | None, acc: _Scores, progress: bool):
    """Score every scan of the dataset at ``source``; returns (model, coverage)."""
    from tqdm import tqdm

    from roverslam.datasets import open as open_dataset
    from roverslam.datasets.errors import DatasetError
    from roverslam.perception.evaluation import dataset_coverage

    ds = open_dataset(source)
    scenario = ds.scenario
    if ds.groundtruth is None or not ds.landmarks:
        raise DatasetError(f"{source}: no ground truth or landmarks to score against")
    coverage = dataset_coverage(ds)
    model = lidar_for(scenario or Scenario(), preset)
    params = extract_params_for(scenario or Scenario())
    mount = ds.T_base_lidar
    for i in tqdm(range(len(ds)), desc="landmarks", disable=not progress, file=sys.stderr):
        frame, truth = ds[i], ds.frame_truth(i)
        if frame.scan is None or truth.point_labels is None:
            continue
        T_wb = ds.groundtruth.poses[i]
        acc.add(
            frame.scan, truth.point_labels, model, T_wb @ mount, T_wb, ds.landmarks, None, params
        )
    return model, coverage


def _score_scenario(
    scenario: Scenario,
    preset: str | None,
    seed: int | None,
    spacing_m: float,
    acc: _Scores,
    progress: bool,
):
    """Render and score a scan every ``spacing_m`` along the straight line; returns the model."""
    from tqdm import tqdm

    from roverslam.perception.ideal import ideal_observations
    from roverslam.perception.lidar import mount_from_config
    from roverslam.perception.renderer import LidarRenderer
    from roverslam.perception.scene import LidarScene
    from roverslam.sim.terrain import build_site

    model = lidar_for(scenario, preset)
    params = extract_params_for(scenario)
    site = build_site(scenario)
    scene = LidarScene.from_site(site)
    renderer = LidarRenderer(scene, model)
    mount = mount_from_config(scenario)
    root = np.random.SeedSequence(scenario.seed if seed is None else seed)
    stations = _stations(scenario, spacing_m)
    runs = list(zip(stations, root.spawn(len(stations)), strict=True))
    for t, ss in tqdm(runs, desc="landmarks", disable=not progress, file=sys.stderr):
        rng = np.random.default_rng(ss)
        T_wb = straight_line_pose(scenario, site.heightfield, float(t))
        T_wl = T_wb @ mount
        res = renderer.render_full(T_wl, float(t), rng, truth=False)

        def ideal(T_wl=T_wl, T_wb=T_wb, t=t, rng=rng):
            lidar_cfg = scenario.sensors.lidar
            return ideal_observations(
                scene, T_wl, site.rocks, lidar_cfg, float(t), rng, T_world_base=T_wb
            )

        acc.add(res.scan, res.labels, model, T_wl, T_wb, site.rocks, ideal, params)
    return model


def evaluate_landmarks(
    source: Path | None,
    out: Path,
    preset: str | None,
    seed: int | None,
    spacing_m: float = 10.0,
    progress: bool = True,
) -> dict[str, Any]:
    """Extract landmarks from every scan (a dataset's, or rendered along the scenario's
    straight line every ``spacing_m``) and measure them against the true rocks; writes
    landmarks.json, landmarks.png (and coverage.png for a dataset) into ``out``."""
    from roverslam.datasets.config import load_scenario
    from roverslam.jsonio import to_json
    from roverslam.perception.evaluation import population_errors, summarise
    from roverslam.perception.viz import plot_coverage, plot_landmark_metrics

    acc, coverage = _Scores(), None
    if source is not None and source.is_dir():
        model, coverage = _score_dataset(source, preset, acc, progress)
        kind = "dataset"
    else:
        scenario = load_scenario(source)
        model = _score_scenario(scenario, preset, seed, spacing_m, acc, progress)
        kind = "scenario"
    summary = summarise(acc.scores)
    summary.update(
        {
            "source": kind,
            "preset": model.name,
            "scans": len(acc.scores),
            "points_per_scan_median": float(np.median(acc.n_points)) if acc.n_points else None,
            "extract_ms_median": float(np.median(acc.times_ms)) if acc.times_ms else None,
            "ideal_observations_per_scan": float(np.mean(acc.n_ideal)) if acc.n_ideal else None,
        }
    )
    files = {"metrics": out / "landmarks.json", "plot": out / "landmarks.png"}
    plot_landmark_metrics(summary, population_errors(acc.scores), files["plot"])
    if coverage is not None:  # the stored observations against the ideal sensor's
        summary["coverage"] = coverage
        files["coverage_plot"] = out / "coverage.png"
        plot_coverage(coverage, files["coverage_plot"])
    atomic_write_bytes(files["metrics"], to_json(summary).encode())
    summary["files"] = {k: str(v) for k, v in files.items()}
    return summary
