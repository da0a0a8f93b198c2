"""Pipelines: the composition root that wires sim -> perception -> datasets -> slam.

The only module family (with the CLI) that imports more than one domain package.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from concurrent.futures import Future
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import Any

from roverslam.datasets.config import Scenario, dump_yaml
from roverslam.datasets.io import atomic_write_bytes
from roverslam.datasets.site_io import write_site

log = logging.getLogger(__name__)


def build_and_write_site(scenario: Scenario, out: Path, site: Any | None = None) -> dict[str, Any]:
    """Build the scenario's site (unless given) and write its files and top view into ``out``."""
    import numpy as np

    from roverslam.sim.terrain import build_site
    from roverslam.sim.viz import plot_site_top_view

    build_s = None  # [s], when built here
    if site is None:
        t0 = time.perf_counter()
        site = build_site(scenario)
        build_s = time.perf_counter() - t0
    files = write_site(site, Path(out))
    atomic_write_bytes(Path(out) / "scenario.yaml", dump_yaml(scenario).encode())
    files["scenario"] = Path(out) / "scenario.yaml"
    files["top_view"] = plot_site_top_view(
        site, Path(out) / "site.png", scenario.mission.start_m, scenario.mission.target_m
    )
    diam = 2.0 * site.rock_radii
    return {
        "n_rocks": len(site.rocks),
        "n_terrain_triangles": int(len(site.terrain.triangles)),
        "n_rock_triangles": int(len(site.rock_mesh.triangles)),
        "extent_m": list(site.extent),
        "rock_diameter_m": {
            "min": float(diam.min()) if len(diam) else None,
            "median": float(np.median(diam)) if len(diam) else None,
            "max": float(diam.max()) if len(diam) else None,
        },
        "build_time_s": build_s,
        "files": {k: str(v) for k, v in files.items()},
    }


def _dataset_reusable(path: Path, scenario: Scenario) -> bool:
    """A complete dataset of this very scenario and seed is there already, of the open-loop
    traverse the demo drives (not a closed-loop one of ``generate --navigate``)."""
    from roverslam.datasets.errors import DatasetError
    from roverslam.datasets.format import read_manifest

    try:
        m = read_manifest(path)
    except DatasetError:
        return False
    same = m.get("config_hash") == scenario.digest() and m.get("seed") == scenario.seed
    return same and m.get("drive") is None


def plot_slope_figures(runs: list, out: Path) -> list[Path]:
    """Fig. 2 of slope runs (``sim.slope.run_slope``): per slope angle, the trajectories and
    the longitudinal slip of every soil run on it."""
    from roverslam.sim.dynamics_viz import plot_slope_slip, plot_slope_trajectories

    files = []
    for slope in sorted({r.summary["slope_deg"] for r in runs}):
        group = [r for r in runs if r.summary["slope_deg"] == slope]
        title = f"on the {slope:g} deg slope"
        traj = out / f"fig2_trajectory_{slope:g}deg.png"
        files.append(plot_slope_trajectories(group, traj, f"Trajectories {title}"))
        slip = out / f"fig2_slip_{slope:g}deg.png"
        files.append(plot_slope_slip(group, slip, f"Longitudinal slip {title}"))
    return [Path(f) for f in files]


def plot_traverse_figures(scenario: Scenario, site: Any, trav: Any, out: Path) -> list[Path]:
    """Figs. 3 and 4 of a traverse (``sim.traverse.simulate_traverse``): the path on the site
    and the speed against its command."""
    from roverslam.sim.dynamics_viz import plot_speed
    from roverslam.sim.viz import plot_site_top_view

    ms, truth = scenario.mission, trav.truth
    path = plot_site_top_view(
        site, out / "fig3_path.png", ms.start_m, ms.target_m, truth.positions_xyz[:, :2],
        title="Simulated traverse",
    )  # fmt: skip
    speed = plot_speed(truth.times, trav.speed_m_s, trav.speed_ref_m_s, out / "fig4_speed.png")
    return [Path(path), Path(speed)]


def slope_study(scenario: Scenario, duration_s: float = 20000.0) -> list:
    """The paper's slope study (``sim.slope.PAPER_CASES``: 21 and 26 deg, the paper's soils),
    ``duration_s`` [s] of simulated time each: the runs of Fig. 2."""
    from roverslam.sim.slope import PAPER_CASES, run_slope

    return [run_slope(scenario, soil, slope, duration_s=duration_s) for slope, soil in PAPER_CASES]


class _InProcess:
    """An executor whose ``submit`` runs the call at once, in this process."""

    def submit(self, fn: Any, *args: Any) -> Future:
        done: Future = Future()
        done.set_result(fn(*args))
        return done


@contextmanager
def _stage(wall: dict[str, float], name: str, cpu: dict[str, float]) -> Iterator[None]:
    """Time the block into ``wall[name]`` (wall clock) and ``cpu[name]`` (this process's CPU
    time, all its threads) [s], when it completes."""
    t0, c0 = time.perf_counter(), time.process_time()
    yield
    wall[name] = time.perf_counter() - t0
    cpu[name] = time.process_time() - c0


def _demo_dataset(
    scenario: Scenario, data: Path, trav: Any, workers: int | None, force: bool, progress: bool
) -> dict[str, Any]:
    """``generate`` into ``data`` from the traverse ``trav``, unless a complete dataset of
    the same scenario and seed is there already (and not ``force``)."""
    from roverslam.generate import generate

    if not force and _dataset_reusable(data, scenario):
        log.info("%s: reusing the complete dataset of this scenario", data)
        return {"out": str(data), "reused": True}
    return generate(scenario, data, workers=workers, force=force, progress=progress, traverse=trav)


def _demo_bench(
    data: Path, names: list[str], out: Path, seed: int, progress: bool, beside: Any = None
) -> dict:
    """The bench of ``names`` on the full chain into ``out/bench``, with its report;
    ``beside``: ``run_bench``'s (the part of the variants run in another process)."""
    from roverslam.bench import FULL_CHAIN, run_bench
    from roverslam.datasets.loaders import open as open_dataset
    from roverslam.report import write_report

    # the scans are the bench part's (``beside``) alone: not read (nor hashed) here
    ds = open_dataset(data, verify="sizes", scans=beside is None)
    metrics = run_bench(
        ds, names, out / "bench", seed=seed, progress=progress, beside=beside, **FULL_CHAIN
    )
    write_report(out / "bench", metrics, title="demo: the full chain", kind="bench")
    return metrics


def demo_bench_part(data: Path, names: list[str], part: list[str], seed: int) -> Any:
    """``run_part`` of the full-chain bench of ``names`` (``_demo_bench``) on the dataset
    folder ``data``: the variants ``part`` (those that need scans), for ``beside``."""
    from roverslam.bench import FULL_CHAIN
    from roverslam.bench.run import run_part

    return run_part(data, names, part, seed=seed, **FULL_CHAIN)


def demo_side_start(
    scenario: Scenario, duration_s: float, out: Path
) -> tuple[list[Path], float, float, dict]:
    """The side process's first job, beside the site and the traverse: Fig. 2
    (``plot_slope_figures``) of the slope study (``slope_study``) into ``out``, then the
    bench's slip table (``with_slip_prior``, memoised here for the bench part) and its
    modules loaded. (The figures' paths, wall and CPU time [s], the slip-table memo for
    the main process: ``sim.slip_prediction.remember_tables``.)"""
    t0, c0 = time.perf_counter(), time.process_time()
    out.mkdir(parents=True, exist_ok=True)
    files = plot_slope_figures(slope_study(scenario, duration_s), out)
    import roverslam.bench.run
    import roverslam.report
    import roverslam.slam.graph
    import roverslam.slam.lidar_odometry  # noqa: F401  (loaded before the bench part needs it)
    from roverslam.bench import noise_from_scenario
    from roverslam.sim.slip_prediction import memoised_tables
    from roverslam.slip_prior import with_slip_prior

    with_slip_prior(noise_from_scenario(scenario, True), scenario, None)
    return files, time.perf_counter() - t0, time.process_time() - c0, memoised_tables()


def demo_bench_paper(
    data: Path, names: list[str], out: Path, seed: int
) -> tuple[dict, float, float]:
    """The paper twins of ``names`` in the paper's idealised setting (no scans needed) into
    ``out/bench_paper``, with its report; (metrics, wall time [s], CPU time [s])."""
    from roverslam.bench import PAPER_SETTING, paper_variants, run_bench
    from roverslam.datasets.loaders import open as open_dataset
    from roverslam.report import write_report

    t0, c0 = time.perf_counter(), time.process_time()
    ds = open_dataset(data, verify="sizes", scans=False)
    metrics = run_bench(
        ds, paper_variants(names), out / "bench_paper", seed=seed, figures=False,
        progress=False, **PAPER_SETTING,
    )  # fmt: skip
    write_report(out / "bench_paper", metrics, title="demo: the paper's setting")
    return metrics, time.perf_counter() - t0, time.process_time() - c0


def _demo_recording(data: Path, out: Path, site: Any) -> dict[str, Any] | None:
    """``out/recording.rrd`` (``roverslam view``) of the dataset and the full-chain bench;
    None, with a warning, where rerun-sdk (the ``viz`` extra) is not installed."""
    import importlib.util

    from roverslam.rrd import INSTALL_HINT
    from roverslam.view import write_recording

    if importlib.util.find_spec("rerun") is None:
        log.warning("no recording.rrd: rerun-sdk is not installed (%s)", INSTALL_HINT)
        return None
    return write_recording(data, out / "recording.rrd", run=out / "bench", site=site)


def run_demo(
    scenario: Scenario,
    out: Path,
    *,
    workers: int | None = None,
    force: bool = False,
    variants: list[str] | None = None,
    progress: bool = True,
    slope_duration_s: float = 20000.0,
) -> dict[str, Any]:
    """``make demo``: the paper's scenario end to end.

    ``out/site`` (terrain, rocks, top view), ``out/dataset`` (``generate``; reused when a
    complete dataset of the same scenario and seed is there), ``out/figures`` (Figs. 2-4 from
    the dynamics, Figs. 5-7 from the bench), ``out/bench`` (``metrics.json`` of every variant
    on the full chain: extracted observations, JCBB), ``out/bench_paper`` (the paper's setting:
    ideal observations, oracle association, no slip model), ``out/recording.rrd`` (the rerun
    recording of the dataset and the full-chain bench: roverslam/view.py) and
    ``out/demo.json`` (this summary, with wall times per stage and in all, and CPU times per
    stage: the generate workers' not counted, the side process's per job). A second process
    runs, in turn, the slope study of Fig. 2 and the bench's slip table (beside the site and
    the traverse: ``demo_side_start``), the full-chain bench's variants that need scans
    (``run_part``: the frame pass, beside the bench's other variants) and the paper bench
    (beside the rest of the bench and the recording)."""
    import json
    import shutil

    from roverslam.bench import DEFAULT_VARIANTS, FULL_CHAIN, parse_variants
    from roverslam.bench.run import scan_variants
    from roverslam.executor import make_executor
    from roverslam.sim.slip_prediction import remember_tables
    from roverslam.sim.terrain import build_site
    from roverslam.sim.traverse import simulate_traverse

    out = Path(out)
    wall: dict[str, float] = {}
    cpu: dict[str, float] = {}  # this process's stages, and the side process's jobs
    t_start = time.perf_counter()
    data, figures = out / "dataset", out / "figures"
    # the side process (a second core): its jobs run in the order submitted
    side = nullcontext(_InProcess()) if workers == 1 else make_executor(1)
    with side as pool:  # --workers 1: the whole demo in this process
        slopes = pool.submit(demo_side_start, scenario, slope_duration_s, figures)
        with _stage(wall, "site_and_traverse", cpu):
            site = build_site(scenario)
            summary: dict[str, Any] = {"site": build_and_write_site(scenario, out / "site", site)}
            trav = simulate_traverse(scenario, site, seed=scenario.seed, progress=progress)
        with _stage(wall, "generate", cpu):
            summary["dataset"] = _demo_dataset(scenario, data, trav, workers, force, progress)
        names = parse_variants(list(variants or DEFAULT_VARIANTS), FULL_CHAIN["association"])
        files, wall["side_start"], cpu["side_start"], tables = slopes.result()
        remember_tables(tables)  # the bench's slip table, built beside the traverse
        part = scan_variants(names)  # the frame pass's variants, in the side process
        beside = None
        if part:
            beside = (part, pool.submit(demo_bench_part, data, names, part, scenario.seed))
        paper = pool.submit(demo_bench_paper, data, names, out, scenario.seed)
        with _stage(wall, "bench", cpu):
            metrics = _demo_bench(data, names, out, scenario.seed, progress, beside)
        if beside is not None:  # the side process's part of it
            done = beside[1].result()
            wall["bench_part"], cpu["bench_part"] = done.wall_s, done.cpu_s
        with _stage(wall, "recording", cpu):
            summary["recording"] = _demo_recording(data, out, site)
        with _stage(wall, "figures_2_4", cpu):  # Figs. 3 and 4 (Fig. 2 beside the traverse)
            files += plot_traverse_figures(scenario, site, trav, figures)
        metrics_paper, wall["bench_paper"], cpu["bench_paper"] = paper.result()
    for fig in sorted((out / "bench").rglob("fig*.png")):  # Figs. 5-7 beside Figs. 2-4
        shutil.copyfile(fig, figures / fig.name)
        files.append(figures / fig.name)
    summary.update(
        variants=names,
        metrics=metrics,
        metrics_paper=metrics_paper,
        figures=sorted({str(f) for f in files}),
        folders={k: str(out / k) for k in ("site", "dataset", "figures", "bench")},
        wall_s=wall | {"total": time.perf_counter() - t_start},
        cpu_s=cpu,
    )
    (out / "demo.json").write_text(json.dumps(summary, indent=1, default=str) + "\n")
    return summary
