"""Commands: ``render`` (one LIDAR scan to PLY, PCD and a range image) and ``landmarks``
(landmark extraction measured against the true rocks).

The composition lives here: sim (site, rover pose) -> perception (render, extract) -> files.
Before a traverse is simulated, ``--at T`` puts the rover on the straight start -> target line
at the mission's nominal speed (``mission.v0_m_per_h``), on the terrain (height and tilt from
``roverslam.sim.terrain``); ``--traverse`` takes the pose from ``simulate_traverse`` instead.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import typer

from roverslam.app import JSON_OPT, OUT_OPT, app, emit_json, ensure_out
from roverslam.datasets.errors import ConfigError

SOURCE_ARG = typer.Argument(
    None,
    help="Scenario YAML or dataset folder (default: the seed paper's scenario).",
    show_default=False,
)
PRESET_OPT = typer.Option(None, "--preset", help="LIDAR preset (default: the scenario's).")
SEED_OPT = typer.Option(None, "--seed", help="Noise seed (default: the scenario's seed).")


# --- composition helpers ----------------------------------------------------------------------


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


def _check_at(t: float, end_s: float | None, what: str) -> None:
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
        _check_at(t, float(truth.times[-1]), "the simulated traverse")
        base = interpolate_poses(truth, times)
    else:
        _check_at(t, straight_line_end_s(scenario), "the straight line at mission.v0_m_per_h")
        base = np.stack([straight_line_pose(scenario, site.heightfield, tt) for tt in times])
    return Trajectory(times, base @ mount), base[0]


def _model(scenario, preset: str | None):
    from roverslam.perception.lidar import lidar_model
    from roverslam.perception.lidar import preset as get_preset

    return get_preset(preset) if preset else lidar_model(scenario.sensors.lidar)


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

    model = _model(scenario, preset)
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


def evaluate_landmarks(
    source: Path | None,
    out: Path,
    preset: str | None,
    seed: int | None,
    spacing_m: float = 10.0,
    progress: bool = True,
) -> dict[str, Any]:
    """Extract landmarks from every scan (a dataset's, or rendered along the scenario's
    straight line every ``spacing_m``) and measure them against the true rocks."""
    from tqdm import tqdm

    from roverslam.app import to_json
    from roverslam.datasets.config import load_scenario
    from roverslam.datasets.ply import atomic_write_bytes
    from roverslam.perception.evaluation import population_errors, score_scan, summarise
    from roverslam.perception.ideal import ideal_observations
    from roverslam.perception.landmarks import detect_rocks, level_from_pose
    from roverslam.perception.viz import plot_landmark_metrics

    scores, times_ms, n_points, n_ideal = [], [], [], []
    coverage = None

    def run(scan, labels, model, T_wl, T_wb, rocks, ideal):
        T_lev = level_from_pose(T_wl, T_wb)
        t0 = time.perf_counter()
        dets = detect_rocks(scan, model, T_level_lidar=T_lev)
        times_ms.append((time.perf_counter() - t0) * 1e3)
        n_points.append(len(scan))
        scores.append(score_scan(dets, labels, rocks, T_wl, T_lev))
        if ideal is not None:
            n_ideal.append(len(ideal()[0]))

    if source is not None and source.is_dir():
        from roverslam.datasets import open as open_dataset

        ds = open_dataset(source)
        scenario = ds.scenario
        if ds.groundtruth is None or not ds.landmarks:
            from roverslam.datasets.errors import DatasetError

            raise DatasetError(f"{source}: no ground truth or landmarks to score against")
        from roverslam.perception.evaluation import dataset_coverage

        coverage = dataset_coverage(ds)
        model = _model(scenario, preset) if scenario is not None else _model_default(preset)
        mount = ds.T_base_lidar
        for i in tqdm(range(len(ds)), desc="landmarks", disable=not progress, file=_stderr()):
            frame, truth = ds[i], ds.frame_truth(i)
            if frame.scan is None or truth.point_labels is None:
                continue
            T_wb = ds.groundtruth.poses[i]
            run(frame.scan, truth.point_labels, model, T_wb @ mount, T_wb, ds.landmarks, None)
        kind = "dataset"
    else:
        from roverslam.perception.lidar import mount_from_config
        from roverslam.perception.renderer import LidarRenderer
        from roverslam.perception.scene import LidarScene
        from roverslam.sim.terrain import build_site

        scenario = load_scenario(source)
        model = _model(scenario, preset)
        site = build_site(scenario)
        scene = LidarScene.from_site(site)
        renderer = LidarRenderer(scene, model)
        mount = mount_from_config(scenario)
        root = np.random.SeedSequence(scenario.seed if seed is None else seed)
        stations = _stations(scenario, spacing_m)
        for t, ss in tqdm(
            list(zip(stations, root.spawn(len(stations)), strict=True)),
            desc="landmarks",
            disable=not progress,
            file=_stderr(),
        ):
            rng = np.random.default_rng(ss)
            T_wb = straight_line_pose(scenario, site.heightfield, float(t))
            T_wl = T_wb @ mount
            res = renderer.render_full(T_wl, float(t), rng, truth=False)
            run(
                res.scan,
                res.labels,
                model,
                T_wl,
                T_wb,
                site.rocks,
                lambda T_wl=T_wl, T_wb=T_wb, t=t, rng=rng: ideal_observations(
                    scene,
                    T_wl,
                    site.rocks,
                    scenario.sensors.lidar,
                    float(t),
                    rng,
                    T_world_base=T_wb,
                ),
            )
        kind = "scenario"
    summary = summarise(scores)
    errors = population_errors(scores)
    summary.update(
        {
            "source": kind,
            "preset": model.name,
            "scans": len(scores),
            "points_per_scan_median": float(np.median(n_points)) if n_points else None,
            "extract_ms_median": float(np.median(times_ms)) if times_ms else None,
            "ideal_observations_per_scan": float(np.mean(n_ideal)) if n_ideal else None,
        }
    )
    files = {"metrics": out / "landmarks.json", "plot": out / "landmarks.png"}
    plot_landmark_metrics(summary, errors, files["plot"])
    if coverage is not None:  # the stored observations against the ideal sensor's
        from roverslam.perception.viz import plot_coverage

        summary["coverage"] = coverage
        files["coverage_plot"] = out / "coverage.png"
        plot_coverage(coverage, files["coverage_plot"])
    atomic_write_bytes(files["metrics"], to_json(summary).encode())
    summary["files"] = {k: str(v) for k, v in files.items()}
    return summary


def _model_default(preset: str | None):
    from roverslam.datasets.config import Scenario

    return _model(Scenario(), preset)


def _stderr():
    import sys

    return sys.stderr


# --- commands ---------------------------------------------------------------------------------


@app.command("render")
def render(
    scenario: Path | None = SOURCE_ARG,
    at: float = typer.Option(0.0, "--at", help="Mission time of the scan [s]."),
    preset: str | None = PRESET_OPT,
    out: Path = OUT_OPT,
    seed: int | None = SEED_OPT,
    traverse: bool = typer.Option(
        False, "--traverse", help="Pose from the simulated traverse, not the straight line."
    ),
    json_: bool = JSON_OPT,
) -> None:
    """Render one LIDAR scan; write scan.ply, scan.pcd, undistorted.ply and range_image.png.
    ``--at`` must lie in the traverse: [0, arrival] on the straight line, [0, end] with
    ``--traverse``."""
    from roverslam.datasets.config import load_scenario

    sc = load_scenario(scenario)
    _check_at(
        at, None if traverse else straight_line_end_s(sc), "the straight line at mission.v0_m_per_h"
    )
    summary = render_scan(sc, ensure_out(out), at, preset, seed, traverse)
    if json_:
        emit_json(summary)
    else:
        typer.echo(
            f"{summary['preset']}: {summary['n_points']} points "
            f"({summary['n_rock_points']} on {summary['rocks_hit']} rocks) -> {out}"
        )


@app.command("landmarks")
def landmarks(
    source: Path | None = SOURCE_ARG,
    out: Path = OUT_OPT,
    preset: str | None = PRESET_OPT,
    seed: int | None = SEED_OPT,
    spacing_m: float = typer.Option(
        10.0, "--spacing", min=0.5, help="Scenario form: metres between scans on the line."
    ),
    json_: bool = JSON_OPT,
) -> None:
    """Landmark extraction against the true rocks: precision/recall by range and size,
    centre error; on a dataset also its coverage (the stored observations' recall against the
    ideal sensor's visible rocks, by range and size); writes landmarks.json, landmarks.png and
    coverage.png."""
    summary = evaluate_landmarks(
        source, ensure_out(out), preset, seed, spacing_m, progress=not json_
    )
    if json_:
        emit_json(summary)
        return
    f = lambda v: "n/a" if v is None else f"{v:.3f}"  # noqa: E731
    typer.echo(
        f"{summary['scans']} scans, {summary['population']['rocks']} rock sightings: "
        f"recall {f(summary['recall'])}, precision {f(summary['precision'])}, "
        f"centre error median {f(summary['centre_error_median_m'])} m, "
        f"p95 {f(summary['centre_error_p95_m'])} m -> {out}"
    )
    cov = summary.get("coverage")
    if cov:
        bins = ", ".join(f"{r['lo']:g}-{r['hi']:g} m {f(r['recall'])}" for r in cov["by_range"])
        typer.echo(
            f"coverage against the ideal sensor's visible rocks: {bins}; rocks >= "
            f"{cov['min_diameter_m']:g} m within {cov['near_m']:g} m {f(cov['recall_near_big'])}"
        )
