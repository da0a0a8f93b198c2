"""Commands: ``generate`` (a dataset), ``export`` (ROS 2 bag, PLY), ``sweep`` (Monte Carlo)."""

from __future__ import annotations

from pathlib import Path

import typer

from roverslam.cli.app import (
    ASSOCIATION_OPT,
    JSON_OPT,
    KEEP_DATA_OPT,
    LOCAL_CLUSTER_OPT,
    OBSERVATIONS_OPT,
    OUT_OPT,
    PAPER_OPT,
    PLUGIN_OPT,
    SCENARIO_ARG,
    SCHEDULER_OPT,
    SLIP_MODEL_OPT,
    WORKERS_OPT,
    app,
    emit_json,
)

FORCE_OPT = typer.Option(
    False,
    "--force",
    help="Replace a dataset or export roverslam wrote there (refused if the folder holds "
    "anything else; nothing else is ever removed).",
)
DATASET_ARG = typer.Argument(..., help="A dataset folder (ours, KITTI, or scans).")


@app.command("generate")
def generate_cmd(
    scenario: Path | None = SCENARIO_ARG,
    out: Path = OUT_OPT,
    seed: int | None = typer.Option(None, "--seed", help="Root seed (default: the scenario's)."),
    workers: int | None = typer.Option(
        None, "--workers", "-j", min=1, help="Processes rendering frames (default: all CPUs)."
    ),
    force: bool = FORCE_OPT,
    point_files: bool = typer.Option(
        True,
        "--point-files/--no-point-files",
        help="Write the scans (velodyne, labels, rings); without them only observations, ids "
        "and truth (what the landmark estimators read).",
    ),
    navigate: bool = typer.Option(
        False,
        "--navigate",
        help="Record the closed loop (`roverslam navigate --map MAP --pose POSE`) instead of "
        "the open-loop traverse: its LIDAR epochs are the frames, its scans, observations, "
        "odometry and IMU the ones its estimator and map took.",
    ),
    map_: str = typer.Option(
        "known", "--map", help="With --navigate: what the planner plans on (known, perceived)."
    ),
    pose: str = typer.Option(
        "truth",
        "--pose",
        help="With --navigate: what guidance steers on (truth, dr or an EKF variant).",
    ),
    json_: bool = JSON_OPT,
) -> None:
    """Simulate the traverse, render its LIDAR scans and write a dataset (resumes if killed).
    With --navigate the traverse is the closed loop's (`roverslam navigate`)."""
    from roverslam.datasets.config import load_scenario
    from roverslam.datasets.errors import ConfigError
    from roverslam.generate import drive_mode, generate

    if navigate:
        drive_mode(map_, pose)  # a bad mode exits 2 before the scenario is read
    elif (map_, pose) != ("known", "truth"):
        raise ConfigError("--map/--pose: only with --navigate (the closed loop's modes)")
    summary = generate(
        load_scenario(scenario),
        out,
        seed=seed,
        workers=workers,
        force=force,
        progress=True,
        point_files=point_files,
        navigate=navigate,
        map=map_,
        pose=pose,
    )
    if json_:
        emit_json(summary)
        return
    f = summary["figures"]
    resumed = f" ({summary['frames_resumed']} resumed)" if summary["frames_resumed"] else ""
    d = summary.get("drive")
    loop = f", closed loop --map {d['map']} --pose {d['pose']}" if d else ""
    typer.echo(
        f"dataset{loop}: {f['frames']} frames{resumed}, {f['path_length_m']:.1f} m in "
        f"{f['duration_s']:.0f} s, {f['points_per_scan_mean']:.0f} points per scan, "
        f"{f['extracted_observations']} extracted / {f['ideal_observations']} ideal "
        f"observations -> {out}"
    )


@app.command("export")
def export_cmd(
    dataset: Path = DATASET_ARG,
    format: str = typer.Option("rosbag2", "--format", "-f", help="rosbag2 or ply."),
    out: Path = OUT_OPT,
    storage: str = typer.Option("mcap", "--storage", help="rosbag2 storage: mcap or sqlite3."),
    labels: bool = typer.Option(
        False,
        "--labels/--no-labels",
        help="rosbag2: also write the truth's point labels on /groundtruth/labels (default: "
        "no per-point truth in the bag).",
    ),
    force: bool = FORCE_OPT,
    json_: bool = JSON_OPT,
) -> None:
    """Export a dataset as a ROS 2 bag (MCAP or sqlite3) or a folder of PLY scans."""
    from roverslam.datasets.errors import ConfigError
    from roverslam.datasets.loaders import open as open_dataset
    from roverslam.export import export_dataset

    if labels and format != "rosbag2":
        raise ConfigError("--labels: only the rosbag2 export takes it")
    options = {"storage": storage, "labels": labels} if format == "rosbag2" else {}
    summary = export_dataset(open_dataset(dataset), out, format, force=force, **options)
    if json_:
        emit_json(summary)
    elif format == "rosbag2":
        counts = ", ".join(f"{k} {v}" for k, v in summary["messages"].items())
        typer.echo(f"bag ({storage}): {counts} -> {out}")
    else:
        typer.echo(f"ply: {summary['scans']} scans -> {out}")


@app.command("sweep")
def sweep_cmd(
    scenario: Path | None = SCENARIO_ARG,
    out: Path = OUT_OPT,
    seeds: str = typer.Option("0:10", "--seeds", help="Runs A:B (or N for 0:N)."),
    variants: str = typer.Option(
        "dr,ekf,ekf-all,ekf-fej,ekf-all-fej,isam2",
        "--variants",
        help="Comma-separated bench variants (a bare landmark back end takes --association).",
    ),
    root_seed: int | None = typer.Option(None, "--root-seed", help="Default: the scenario's."),
    workers: int = WORKERS_OPT,
    scheduler: str | None = SCHEDULER_OPT,
    local_cluster: int | None = LOCAL_CLUSTER_OPT,
    observations: str = OBSERVATIONS_OPT,
    association: str = ASSOCIATION_OPT,
    slip_model: bool = SLIP_MODEL_OPT,
    paper: bool = PAPER_OPT,
    keep_data: bool = KEEP_DATA_OPT,
    paper_beside: bool = typer.Option(
        False,
        "--paper-beside",
        help="Also bench the landmark variants in the paper's setting (ideal observations, "
        "oracle association) on the same data: a second table beside the first.",
    ),
    plugins: list[str] = PLUGIN_OPT,
    json_: bool = JSON_OPT,
) -> None:
    """Monte Carlo: generate and bench one run per seed; table of mean/median/spread."""
    from roverslam.datasets.config import load_scenario
    from roverslam.datasets.errors import ConfigError
    from roverslam.sweep import make_executor, parse_seeds, sweep

    if scheduler and local_cluster:
        raise ConfigError("--scheduler and --local-cluster: name one, not both")
    from roverslam.bench import resolve_setting
    from roverslam.variants import load_plugins, paper_variants, parse_variants

    load_plugins(plugins)
    setting = resolve_setting(observations, association, slip_model, paper)
    # names before any run starts: a typo costs nothing
    names = parse_variants(variants, setting["association"])
    paper_names = paper_variants(names) if paper_beside else []
    sc = load_scenario(scenario)
    runs = parse_seeds(seeds)
    with make_executor(workers, scheduler, local_cluster) as ex:
        summary = sweep(
            sc,
            runs,
            names,
            out,
            root_seed=root_seed,
            executor=ex,
            bench_options=setting,
            keep_data=keep_data,
            progress=True,
            paper_variants=paper_names or None,
            plugins=plugins,
        )
    from roverslam.report import write_report

    summary["report"] = str(write_report(out, summary, title=f"sweep: {sc.name}", kind="sweep"))
    if json_:
        emit_json(summary)
        return
    _print_sweep(summary, out, len(runs))


def _print_sweep(summary: dict, out: Path, n_runs: int) -> None:
    """The ranking table over the runs (the full one is summary.csv), the Monte Carlo
    consistency table, the paper-setting table beside, and where it all went."""
    from roverslam.cli.console import consistency_table, sweep_table, wrote_line

    typer.echo(f"{summary['setting']}: {n_runs} runs ({summary['skipped']} already done)")
    typer.echo(sweep_table(summary["table"]))
    if summary.get("consistency"):
        typer.echo(consistency_table(summary["consistency"]))
    if "table_paper" in summary:
        typer.echo("paper (ideal observations, oracle association), same runs:")
        typer.echo(sweep_table(summary["table_paper"]))
    files = ["summary.json", "summary.csv (every metric)", Path(summary["report"]).name]
    files += [Path(summary[k]).name for k in ("plot", "consistency_plot") if summary.get(k)]
    typer.echo(wrote_line(out, files))
