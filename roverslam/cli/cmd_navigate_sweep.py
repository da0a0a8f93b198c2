"""Command: ``navigate-sweep``, a Monte Carlo of the closed loop over seeds and scenario
settings (the library: roverslam/navigate_sweep.py)."""

from __future__ import annotations

from pathlib import Path

import typer

from roverslam.cli.app import (
    JSON_OPT,
    LOCAL_CLUSTER_OPT,
    OUT_OPT,
    SCENARIO_ARG,
    SCHEDULER_OPT,
    WORKERS_OPT,
    app,
    emit_json,
)

LEGEND = (
    "rate: successes / runs (within 1 m, no collision, inside the time budget); wilson-95: "
    "its Wilson score interval; err: runs the loop could not run (left out); arrival [m] "
    "and path-ratio (driven / optimal): medians; spl: mean"
)

VARY_OPT = typer.Option(
    [],
    "--vary",
    help="FIELD=V1,V2,...: a dotted scenario field and its values, e.g. "
    "site.rocks.abundance_k=0.05,0.10 (with site.rocks.model=golombek) or "
    "site.slope_deg=0,10 [deg]; a list field's values in brackets, e.g. "
    "mission.target_m=[5,12],[8,20]; repeatable: the settings are every combination.",
)


@app.command("navigate-sweep")
def navigate_sweep_cmd(
    scenario: Path | None = SCENARIO_ARG,
    out: Path = OUT_OPT,
    seeds: str = typer.Option(
        "0:10", "--seeds", help="Runs A:B (or N for 0:N), the same seeds in every setting."
    ),
    vary: list[str] = VARY_OPT,
    map_: str = typer.Option(
        "known", "--map", help="What the planner plans on: known or perceived (as navigate)."
    ),
    pose: str = typer.Option(
        "truth",
        "--pose",
        help="What guidance steers on: truth, dr or an EKF variant (as navigate).",
    ),
    root_seed: int | None = typer.Option(None, "--root-seed", help="Default: the scenario's."),
    workers: int = WORKERS_OPT,
    scheduler: str | None = SCHEDULER_OPT,
    local_cluster: int | None = LOCAL_CLUSTER_OPT,
    figure: bool = typer.Option(
        False, "--figure/--no-figure", help="Write each run's navigate.png."
    ),
    json_: bool = JSON_OPT,
) -> None:
    """Monte Carlo of the closed loop: one navigate run per setting and seed (skipping
    finished ones); per setting the success rate with its Wilson 95 % interval, collisions,
    median arrival error, median path-length ratio and mean SPL. Writes DIR/SETTING/seed-NNNN/
    (navigate's files), summary.json and summary.csv."""
    from roverslam.datasets.config import load_scenario
    from roverslam.datasets.errors import ConfigError
    from roverslam.navigate_modes import check_modes
    from roverslam.navigate_sweep import make_settings, navigate_sweep, parse_vary
    from roverslam.sweep import make_executor, parse_seeds

    if scheduler and local_cluster:
        raise ConfigError("--scheduler and --local-cluster: name one, not both")
    check_modes(map_, pose)
    runs = parse_seeds(seeds)
    settings = make_settings(load_scenario(scenario), parse_vary(vary))
    with make_executor(workers, scheduler, local_cluster) as ex:
        summary = navigate_sweep(
            settings,
            runs,
            out,
            map_=map_,
            pose=pose,
            root_seed=root_seed,
            executor=ex,
            figure=figure,
            progress=not json_,
        )
    if json_:
        emit_json(summary)
        return
    _print(summary, out)


def _print(summary: dict, out: Path) -> None:
    """The table of the settings, its legend and where it wrote."""
    import textwrap

    from roverslam.cli.console import WIDTH, cell, fit_table, wrote_line
    from roverslam.navigate_sweep import short_names

    fields = list(summary["vary"])
    mode = summary["mode"]
    n_runs = summary["runs"][1] - summary["runs"][0]
    typer.echo(
        f"{summary['scenario']}: --map {mode['map']} --pose {mode['pose']}, "
        f"{len(summary['settings'])} settings x {n_runs} seeds ({summary['skipped']} runs "
        "already done)"
    )
    header = [*(short_names(fields) or ["setting"]), "runs", "succ", "rate", "wilson-95"]
    header += ["coll", "err", "arrival", "path-ratio", "spl"]
    rows = []
    for r in summary["settings"]:
        values = [str(r["values"][f]) for f in fields] or [r["slug"]]
        rows.append(
            [
                *values,
                str(r["runs"]),
                str(r["successes"]),
                cell(r["success_rate"]),
                f"{r['wilson95_lo']:.2f}-{r['wilson95_hi']:.2f}",
                str(r["collisions"]),
                str(r["errors"]),
                cell(r["arrival_error_median_m"]),
                cell(r["path_length_ratio_median"]),
                cell(r["spl_mean"]),
            ]
        )
    lines = fit_table(header, rows, WIDTH)
    typer.echo("\n".join([*lines, *textwrap.wrap(LEGEND, WIDTH)]))
    typer.echo(wrote_line(out, ["summary.json", "summary.csv", "SETTING/seed-NNNN/ (each run)"]))
