"""Command: ``perceive``, perception methods side by side, scored against a dataset's point
labels and rocks (the pipeline: roverslam/perceive.py; the methods'
registry: roverslam/perception_methods.py)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from roverslam.cli.app import JSON_OPT, OUT_OPT, app, emit_json

# what ``perceive`` writes into its --out folder: the only entries --force removes
RESULT_ENTRIES = ("metrics.json", "metrics.md", "report.html", "*.png")


def _is_ours(data: bytes) -> bool:
    m = json.loads(data)
    return isinstance(m, dict) and isinstance(m.get("methods"), dict)


DATASET_ARG = typer.Argument(..., help="Dataset folder with scans and point labels.")
PLUGIN_OPT = typer.Option(
    [],
    "--plugin",
    help="A plug-in perception method, module:attr (a PerceptionMethodSpec or a list of them); "
    "repeatable. Installed packages' 'roverslam.perception' entry points load by themselves.",
)


@app.command("perceive")
def perceive(
    dataset: Path = DATASET_ARG,
    methods: str = typer.Option(
        "",
        "--methods",
        help="Comma-separated perception methods (default: the built-ins ours-ground, "
        "patchworkpp, ours-rocks, ours-rocks-low-clutter, euclidean, and the plug-ins).",
    ),
    out: Path = OUT_OPT,
    every: int = typer.Option(1, "--every", min=1, help="Score every N-th frame."),
    preset: str | None = typer.Option(
        None, "--preset", help="LIDAR preset of the scans (default: the dataset's scenario's)."
    ),
    plugin: list[str] = PLUGIN_OPT,
    force: bool = typer.Option(False, "--force", help="Replace an earlier perceive output."),
    json_: bool = JSON_OPT,
) -> None:
    """Ground segmentation and rock detection of each method, scored against the dataset's
    point labels and rocks: ground precision, recall, F1, IoU; rock point IoU, instance and
    detection recall and precision by range, size and number of returns, centre error, NEES;
    time per scan. Writes metrics.json, metrics.md, perception.png and report.html."""
    from roverslam.datasets.io import Marker, prepare_output
    from roverslam.perceive import dataset_scans
    from roverslam.perceive import perceive as run
    from roverslam.perception_methods import DEFAULT_METHODS, load_plugins, parse_methods

    names = load_plugins(plugin)
    specs = parse_methods(methods or ",".join([*DEFAULT_METHODS, *names]))
    scans, n_frames = dataset_scans(dataset, every, preset)
    prepare_output(out, force=force, ours=RESULT_ENTRIES, marker=Marker("metrics.json", _is_ours))
    metrics = run(
        scans, specs, out, dataset=str(dataset), extra={"every": every, "frames": n_frames}
    )
    if json_:
        emit_json({k: v for k, v in metrics.items() if k != "methods"})
        return
    f = lambda v, d=4: "n/a" if v is None else f"{v:.{d}f}"  # noqa: E731
    typer.echo(f"{metrics['scans']} scans of {n_frames} frames (every {every}) -> {out}")
    w = max([14, *map(len, metrics["variants"]), *map(len, metrics["skipped"])])
    for name, row in metrics["variants"].items():
        t = f(row["time_ms_median"], 1)
        if row["kind"] == "ground":
            typer.echo(
                f"  {name:{w}s} ground F1 {f(row['ground_f1'])}, precision "
                f"{f(row['ground_precision'])}, recall {f(row['ground_recall'])}, {t} ms/scan"
            )
        else:
            typer.echo(
                f"  {name:{w}s} rocks recall {f(row['rock_recall'], 3)} (>= 10 returns "
                f"{f(row['rock_recall_10plus_returns'], 3)}), precision "
                f"{f(row['rock_precision'], 3)}, {t} ms/scan"
            )
    for name, why in metrics["skipped"].items():
        typer.echo(f"  {name:{w}s} skipped: {why}")
