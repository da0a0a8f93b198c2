"""Commands: ``suite list``, ``suite run`` (named, versioned scenarios x seeds, with statistics)."""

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
    SCHEDULER_OPT,
    SLIP_MODEL_OPT,
    WORKERS_OPT,
    app,
    emit_json,
)

suite_app = typer.Typer(
    help="Suites: named, versioned lists of scenarios x seeds, run and scored together.",
    no_args_is_help=True,
)
app.add_typer(suite_app, name="suite")

DIR_OPT = typer.Option(None, "--dir", help="Folder of suite files (default: scenarios/suites).")
PAIR_OPT = typer.Option(
    [],
    "--pair",
    help="A:B, compare A against B run by run (repeatable; default: each against the first).",
)


@suite_app.command("list")
def suite_list(dir: Path | None = DIR_OPT, json_: bool = JSON_OPT) -> None:
    """The suites in the folder: name, version, entries, runs."""
    from roverslam.suite import SUITES_DIR, list_suites

    rows = list_suites(dir or SUITES_DIR)
    if json_:
        emit_json(rows)
        return
    for r in rows:
        if "error" in r:
            typer.echo(f"{Path(r['file']).stem:12s} INVALID: {r['error']}")
            continue
        typer.echo(
            f"{r['name']:12s} v{r['version']!s:4s} {len(r['entries'])} entries, {r['runs']:4d} "
            f"runs  {r['description']}"
        )


@suite_app.command("run")
def suite_run(
    suite: str = typer.Argument(..., help="A suite's name (in --dir) or its YAML file."),
    out: Path = OUT_OPT,
    variants: str | None = typer.Option(
        None,
        "--variants",
        help="Comma-separated bench variants (default: the suite's, else roverslam sweep's).",
    ),
    pair: list[str] = PAIR_OPT,
    seeds: str | None = typer.Option(
        None, "--seeds", help="Runs A:B (or N) for every entry, replacing the suite's."
    ),
    workers: int = WORKERS_OPT,
    scheduler: str | None = SCHEDULER_OPT,
    local_cluster: int | None = LOCAL_CLUSTER_OPT,
    observations: str = OBSERVATIONS_OPT,
    association: str = ASSOCIATION_OPT,
    slip_model: bool = SLIP_MODEL_OPT,
    paper: bool = PAPER_OPT,
    keep_data: bool = KEEP_DATA_OPT,
    bootstrap_seed: int = typer.Option(
        0, "--bootstrap-seed", min=0, help="Seed of the bootstrap intervals."
    ),
    dir: Path | None = DIR_OPT,
    plugins: list[str] = PLUGIN_OPT,
    json_: bool = JSON_OPT,
) -> None:
    """Sweep every entry of a suite into OUT/<entry>/ (resumable), then write suite.json
    (median, IQR and bootstrap 95 % interval per entry, variant and metric; paired wins and
    Wilcoxon p-values), suite.md and box plots."""
    from roverslam.bench import resolve_setting
    from roverslam.datasets.errors import ConfigError
    from roverslam.report import write_report
    from roverslam.suite import DEFAULT_VARIANTS, SUITES_DIR, find_suite, load_suite, run_suite
    from roverslam.sweep import make_executor, parse_seeds
    from roverslam.variants import load_plugins, parse_variants

    if scheduler and local_cluster:
        raise ConfigError("--scheduler and --local-cluster: name one, not both")
    if seeds is not None:
        parse_seeds(seeds)
    load_plugins(plugins)
    setting = resolve_setting(observations, association, slip_model, paper)
    path = find_suite(suite, dir or SUITES_DIR)
    spec = load_suite(path)
    try:
        names = parse_variants(
            variants if variants is not None else (spec.variants or DEFAULT_VARIANTS),
            setting["association"],
        )
    except ConfigError as err:
        if variants is not None or not spec.variants:
            raise
        raise ConfigError(f"{path}: variants: {err}") from None
    with make_executor(workers, scheduler, local_cluster) as ex:
        result = run_suite(
            path,
            names,
            out,
            executor=ex,
            bench_options=setting,
            seeds=seeds,
            pairs=pair or None,
            keep_data=keep_data,
            progress=True,
            bootstrap_seed=bootstrap_seed,
            plugins=plugins,
        )
    title = f"Suite {result['suite']['name']} (version {result['suite']['version']})"
    report = write_report(out, result, title=title, kind="suite")
    if json_:
        emit_json(result)
        return
    from roverslam.suite import markdown

    typer.echo(markdown(result), nl=False)
    skipped = sum(e["skipped"] for e in result["entries"].values())
    runs = sum(e["runs"][1] - e["runs"][0] for e in result["entries"].values())
    typer.echo(f"{runs} runs ({skipped} already done) -> {out / 'suite.json'}" + f", {report}")
