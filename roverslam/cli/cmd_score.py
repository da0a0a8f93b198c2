"""Command: ``score`` (trajectories of any SLAM system scored as ``bench`` scores its own)."""

from __future__ import annotations

import re
from pathlib import Path

import typer

from roverslam.cli.app import JSON_OPT, OUT_OPT, app, emit_json

NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")  # a name is also a file name (poses/)
TRAJ_HELP = (
    "NAME=FILE: a TUM or KITTI file, or NAME=BAGDIR:/topic, a ROS 2 bag topic of "
    "nav_msgs/Odometry, geometry_msgs/PoseStamped, geometry_msgs/PoseWithCovarianceStamped or "
    "nav_msgs/Path (its last message). KITTI files take the times.txt beside them, else need "
    "one pose per dataset frame. Repeatable."
)


def parse_named(values: list[str], option: str) -> dict[str, str]:
    """``NAME=VALUE`` options -> {name: value}; a ConfigError names the option and the value."""
    from roverslam.datasets.errors import ConfigError

    out: dict[str, str] = {}
    for v in values:
        name, sep, rest = v.partition("=")
        if not sep or not rest:
            raise ConfigError(f"{option}: expected NAME=FILE, got {v!r}")
        if not NAME_RE.match(name):
            raise ConfigError(
                f"{option}: name {name!r}: letters, digits, '.', '_' and '-' only "
                "(it names the output files)"
            )
        if name in out:
            raise ConfigError(f"{option}: name {name!r} given twice")
        out[name] = rest
    return out


def parse_source(value: str, format_: str):
    """``FILE`` or ``BAGDIR:/topic`` -> TrajectorySource."""
    from roverslam.score import TrajectorySource

    head, sep, tail = value.rpartition(":/")
    if sep and head:
        return TrajectorySource(Path(head), "bag", "/" + tail)
    return TrajectorySource(Path(value), format_)


DATASET_ARG = typer.Argument(..., help="Dataset folder with ground truth.")
TRAJ_OPT = typer.Option(..., "--traj", help=TRAJ_HELP)
MAP_OPT = typer.Option(
    [],
    "--map",
    help="NAME=FILE: the map of trajectory NAME, CSV with a header x,y or x,y,z "
    "(optionally then cxx,cxy,cyy, in m^2); gives map_rmse_m. Repeatable.",
)
FORMAT_OPT = typer.Option(
    "auto", "--format", help="tum | kitti | auto (by the column count); bags are found alone."
)
FRAME_OPT = typer.Option(
    "base",
    "--frame",
    help="base: the poses are T_world_base; lidar: T_world_lidar (turned into the base "
    "with the dataset's T_base_lidar).",
)
T_MAX_DIFF_OPT = typer.Option(
    0.01,
    "--t-max-diff",
    help="Largest |stamp - frame time| [s] for a pose to match a truth frame (as evo's).",
)
FIGURES_OPT = typer.Option(True, "--figures/--no-figures", help="Write Fig. 7a.")


@app.command("score")
def score_cmd(
    dataset: Path = DATASET_ARG,
    traj: list[str] = TRAJ_OPT,
    map_: list[str] = MAP_OPT,
    format_: str = FORMAT_OPT,
    frame: str = FRAME_OPT,
    t_max_diff: float = T_MAX_DIFF_OPT,
    out: Path = OUT_OPT,
    figures: bool = FIGURES_OPT,
    force: bool = typer.Option(
        False, "--force", help="Replace an earlier bench or score output in --out."
    ),
    json_: bool = JSON_OPT,
) -> None:
    """Score trajectories of any SLAM system with bench's metrics: metrics.json/.md, the scored
    poses (TUM) and Fig. 7a. Exit 2 on bad input, naming the file and line (or message)."""
    from roverslam.bench import prepare_results
    from roverslam.datasets import open as open_dataset
    from roverslam.datasets.errors import ConfigError
    from roverslam.report import write_report
    from roverslam.score import score_trajectories

    if format_ not in ("tum", "kitti", "auto"):
        raise ConfigError(f"--format: {format_!r} is not one of tum, kitti, auto")
    sources = {n: parse_source(v, format_) for n, v in parse_named(traj, "--traj").items()}
    maps = {n: Path(v) for n, v in parse_named(map_, "--map").items()}
    prepare_results(out, force)  # before any work: refuse a folder of someone else's
    try:
        ds = open_dataset(dataset, scans=False)
    except TypeError:
        ds = open_dataset(dataset)
    metrics = score_trajectories(
        ds,
        sources,
        maps,
        t_max_diff_s=t_max_diff,
        frame=frame,  # type: ignore[arg-type]
        out=out,
        figures=figures,
    )
    write_report(out, metrics, title=f"score: {dataset}", kind="score")
    if json_:
        emit_json(metrics)
        return
    typer.echo((out / "metrics.md").read_text(), nl=False)
    for name, m in metrics["variants"].items():
        if m["unmatched_truth_frames"]:
            n, of = m["unmatched_truth_frames"], metrics["dataset"]["truth_frames"]
            typer.echo(
                f"note: {name}: {n} of {of} truth frames had no pose within {t_max_diff:g} s "
                f"(scored on {m['matched']})",
                err=True,
            )
