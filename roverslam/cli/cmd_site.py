"""Commands: ``config dump``, ``config check``, ``scene``."""

from __future__ import annotations

from pathlib import Path

import typer

from roverslam.cli.app import JSON_OPT, OUT_OPT, SCENARIO_ARG, app, emit_json

config_app = typer.Typer(help="Show or validate scenario configurations.", no_args_is_help=True)
app.add_typer(config_app, name="config")

CONFIG_FILE_ARG = typer.Argument(..., help="Scenario YAML to validate.")
COMMENTS_OPT = typer.Option(
    False, "--comments", help="Name each default's source (paper table or section) in a comment."
)


@config_app.command("dump")
def config_dump(comments: bool = COMMENTS_OPT) -> None:
    """Print the seed paper's scenario as YAML (a starting point for your own)."""
    from roverslam.datasets.config import Scenario, dump_commented_yaml, dump_yaml

    dump = dump_commented_yaml if comments else dump_yaml
    typer.echo(dump(Scenario()), nl=False)


@config_app.command("check")
def config_check(
    file: Path = CONFIG_FILE_ARG,
    json_: bool = JSON_OPT,
) -> None:
    """Validate a scenario YAML: prints OK, or names each bad field and exits 2."""
    from roverslam.datasets.config import load_scenario

    sc = load_scenario(file)
    if json_:
        emit_json({"file": str(file), "valid": True, "name": sc.name, "digest": sc.digest()})
    else:
        typer.echo(f"{file}: OK (scenario {sc.name!r}, digest {sc.digest()[:12]})")


@app.command("scene")
def scene(
    scenario: Path | None = SCENARIO_ARG,
    out: Path = OUT_OPT,
    json_: bool = JSON_OPT,
) -> None:
    """Build the scenario's site; write terrain.ply, rocks.ply, landmarks.csv, site.png."""
    from roverslam.datasets.config import load_scenario
    from roverslam.pipeline import build_and_write_site

    summary = build_and_write_site(load_scenario(scenario), out)
    if json_:
        emit_json(summary)
    else:
        typer.echo(
            f"site: {summary['n_rocks']} rocks, {summary['n_terrain_triangles']} terrain "
            f"triangles -> {out}"
        )
