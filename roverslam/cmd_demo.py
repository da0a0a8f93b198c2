"""Command: ``demo``, the paper's scenario end to end (what ``make demo`` runs)."""

from __future__ import annotations

from pathlib import Path

import typer

from roverslam.app import JSON_OPT, SCENARIO_ARG, app, emit_json, ensure_out


@app.command("demo")
def demo(
    scenario: Path | None = SCENARIO_ARG,
    out: Path = typer.Option(Path("runs/demo"), "--out", "-o", help="Folder for everything."),
    json_: bool = JSON_OPT,
) -> None:
    """Run the seed paper's scenario end to end and name the folder with the results."""
    from roverslam.datasets.config import load_scenario
    from roverslam.pipeline import run_demo

    summary = run_demo(load_scenario(scenario), ensure_out(out))
    if json_:
        emit_json(summary)
        return
    site = summary["site"]
    typer.echo(f"site: {site['n_rocks']} rocks over {site['extent_m']} m")
    for name, path in site["files"].items():
        typer.echo(f"  {name:10s} {path}")
    typer.echo(f"results in {out.resolve()}")
