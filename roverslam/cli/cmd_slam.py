"""Command: ``bench`` (SLAM variants on a dataset, metrics, figures and CI accuracy gates)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer
from typer.core import TyperCommand, TyperOption

from roverslam.cli.app import (
    ASSOCIATION_OPT,
    JSON_OPT,
    OUT_OPT,
    PAPER_OPT,
    PLUGIN_OPT,
    SLIP_MODEL_OPT,
    app,
    emit_json,
)

DATASET_ARG = typer.Argument(
    None,
    help="Dataset folder (roverslam.datasets.open); omit with --synthetic.",
    show_default=False,
)
ASSERT_OPT = typer.Option([], "--assert", help="Gate, e.g. 'ekf.final_error_m < 0.5' (repeatable).")
BASELINE_OPT = typer.Option(None, "--baseline", help="An earlier metrics.json to compare with.")
OBSERVATIONS_OPT = typer.Option(
    "extracted",
    "--observations",
    help="extracted (recorded from the scans at generate time) | ideal (the paper's sensor) | "
    "rocks:NAME (each scan's rocks re-detected by the rock detector NAME of `roverslam "
    "perceive`: ours-rocks, euclidean or a plug-in's; needs the scans).",
)
PERCEPTION_PLUGIN_OPT = typer.Option(
    [],
    "--perception-plugin",
    help="A plug-in rock detector for --observations rocks:NAME, module:attr (a "
    "PerceptionMethodSpec or a list of them); repeatable. Installed packages' "
    "'roverslam.perception' entry points load by themselves.",
)


# the names are the registry's (roverslam/variants.py), filled in when the help is shown
VARIANTS_HELP = (
    "Comma-separated: {names}. A landmark back end takes --association unless named with its "
    "own: ekf-oracle, ekf-all-nn, isam2-jcbb, ... KISS-ICP's settings: the scenario's "
    "estimation.lidar_odometry."
)


class _BenchCommand(TyperCommand):
    """``bench`` with its ``--variants`` help and default read from the registry when the help
    is shown, so that starting the CLI does not import the estimators."""

    def format_help(self, ctx: typer.Context, formatter: Any) -> None:
        from roverslam.variants import DEFAULT_VARIANTS, registry

        for p in self.params:
            if p.name == "variants" and isinstance(p, TyperOption):
                p.help = VARIANTS_HELP.format(names=", ".join(registry()))
                p.show_default = ",".join(DEFAULT_VARIANTS)
        return super().format_help(ctx, formatter)


@app.command("bench", cls=_BenchCommand)
def bench(
    dataset: Path | None = DATASET_ARG,
    out: Path = OUT_OPT,
    variants: str | None = typer.Option(None, "--variants", help=VARIANTS_HELP),
    synthetic: bool = typer.Option(
        False, "--synthetic", help="Run on the paper-like synthetic dataset (seeded by --seed)."
    ),
    synthetic_scans: bool = typer.Option(
        False, "--synthetic-scans", help="With --synthetic: also render point clouds (slow)."
    ),
    epochs: int | None = typer.Option(None, "--epochs", help="With --synthetic: at most N epochs."),
    seed: int = typer.Option(
        0,
        "--seed",
        help="Start draw and EKF landmark choice (and the synthetic data). A sweep's run used "
        "the seed in its dataset's manifest.json: pass it to repeat that run.",
    ),
    observations: str = OBSERVATIONS_OPT,
    association: str = ASSOCIATION_OPT,
    slip_model: bool = SLIP_MODEL_OPT,
    paper: bool = PAPER_OPT,
    start: str = typer.Option("sampled", "--start", help="sampled (from P0) | truth"),
    order: str = typer.Option(
        "insert-first", "--order", help="EKF order in an epoch: insert-first (paper) | update-first"
    ),
    joseph: bool = typer.Option(False, "--joseph", help="Joseph-form EKF updates."),
    landmark_walk: float | None = typer.Option(
        None,
        "--landmark-walk",
        help="The EKF's and graphs' landmark walk [m] per re-observation, in place of the "
        "scenario's estimation.landmark_walk_m (0: each rock one fixed point).",
    ),
    figures: bool = typer.Option(True, "--figures/--no-figures", help="Write Figs. 5-7."),
    gates: list[str] = ASSERT_OPT,
    baseline: Path | None = BASELINE_OPT,
    tolerance: str = typer.Option("10%", "--tolerance", help="Baseline tolerance (10% or 0.1)."),
    plugins: list[str] = PLUGIN_OPT,
    perception_plugins: list[str] = PERCEPTION_PLUGIN_OPT,
    force: bool = typer.Option(False, "--force", help="Replace an earlier bench output in --out."),
    json_: bool = JSON_OPT,
) -> None:
    """Run SLAM variants, write metrics.json/.md, poses (TUM, KITTI) and Figs. 5, 6, 7a, 7b.

    Exit 1 when a gate fails (each failed gate named with its figures) or a variant failed
    (its error in metrics.json, the others' results written), 2 on bad input.
    """
    from roverslam.bench import prepare_results, run_bench
    from roverslam.report import write_report
    from roverslam.variants import parse_variants

    _load_plugins(plugins, perception_plugins)
    setting, names, gates, tol, base = _checked(
        variants, observations, association, slip_model, paper, gates, tolerance, baseline
    )
    _check_choices(start, order, synthetic, dataset, landmark_walk)
    prepare_results(out, force)  # before any work: never into a folder of someone else's
    if dataset is not None and str(dataset).startswith("gtsam:"):
        real = None if variants is None else parse_variants(variants, setting["association"])
        _bench_real(str(dataset), out, json_, real)
        return
    ds = _bench_dataset(dataset, names, seed, synthetic_scans, epochs, setting["observations"])
    metrics = run_bench(
        ds,
        names,
        out,
        seed=seed,
        start=start,  # type: ignore[arg-type]
        order=order,  # type: ignore[arg-type]
        joseph=joseph,
        figures=figures,
        progress=not json_,
        landmark_walk_m=landmark_walk,
        **setting,
    )
    title = f"bench: {dataset if dataset is not None else f'synthetic, seed {seed}'}"
    write_report(out, metrics, title=title, kind="bench")
    lines, failures = _verdicts(metrics, gates, base, tol)
    failed = [f"FAILED variant {n}: {why}" for n, why in metrics.get("failed", {}).items()]
    _report(metrics, out, lines + failed, failures + failed, json_)


def _checked(variants, observations, association, slip_model, paper, gates, tolerance, baseline):
    """(setting, variant names, gates, tolerance, baseline metrics or None), each checked
    before any work. Gates and the baseline name variants as the user typed them (ekf for
    ekf-jcbb): resolved, and checked against the run's variants."""
    from roverslam.bench import resolve_setting
    from roverslam.slam.gates import parse_tolerance, read_metrics
    from roverslam.variants import (
        DEFAULT_VARIANTS,
        parse_variants,
        resolve_gates,
        resolve_metrics_names,
    )

    setting = resolve_setting(observations, association, slip_model, paper, redetect=True)
    names = parse_variants(
        list(DEFAULT_VARIANTS) if variants is None else variants, setting["association"]
    )
    gates = resolve_gates(gates, setting["association"], names)
    tol = parse_tolerance(tolerance)
    base = read_metrics(baseline) if baseline is not None else None
    if base is not None:
        base = resolve_metrics_names(base, setting["association"])
    return setting, names, gates, tol, base


def _check_choices(
    start: str, order: str, synthetic: bool, dataset: Path | None, walk: float | None = None
) -> None:
    """ConfigError naming the option: --start, --order, --landmark-walk (in [0, 1) m, as
    ``estimation.landmark_walk_m``), or neither/both of DATASET and --synthetic."""
    from roverslam.datasets.errors import ConfigError

    if walk is not None and not 0.0 <= walk < 1.0:
        raise ConfigError(f"--landmark-walk: {walk!r} m is not in [0, 1)")
    for field, value, allowed in (
        ("--start", start, ("sampled", "truth")),
        ("--order", order, ("update-first", "insert-first")),
    ):
        if value not in allowed:
            raise ConfigError(f"{field}: {value!r} is not one of {', '.join(allowed)}")
    if synthetic == (dataset is not None):
        raise ConfigError("give a DATASET folder or --synthetic (one of them)")


def _verdicts(metrics: dict, gates: list, base: dict | None, tol: Any) -> tuple[list, list]:
    """(lines to print, failures) of the gates and the baseline comparison."""
    from roverslam.slam.gates import assertion_verdicts, baseline_report, check_baseline

    verdicts = assertion_verdicts(gates, metrics)
    failures = [line for ok, line in verdicts if not ok]
    lines = [line for _, line in verdicts]
    if base is not None:
        moved, verdict = baseline_report(metrics, base, tol)
        failures += check_baseline(metrics, base, tol)
        lines += [*moved, verdict]
    return lines, failures


def _load_plugins(variants: list[str], perception: list[str]) -> None:
    """The ``--plugin`` estimators and the ``--perception-plugin`` rock detectors."""
    from roverslam.variants import load_plugins

    load_plugins(variants)
    if perception:
        from roverslam.perception_methods import load_plugins as load_perception

        load_perception(perception)


def _bench_dataset(
    dataset: Path | None,
    names: list[str],
    seed: int,
    scans: bool,
    epochs: int | None,
    observations: str = "extracted",
):
    """The folder's dataset, without its point clouds when neither a variant nor the
    ``observations`` (``rocks:NAME``: re-detected in them) read them (loaders that allow
    it), or (``dataset`` None) the synthetic one of ``seed`` (its scans rendered with
    ``scans`` or for ``rocks:NAME``)."""
    scans = scans or observations.startswith("rocks:")
    if dataset is None:
        from roverslam.synthetic import synthetic_dataset

        return synthetic_dataset(seed=seed, scans=scans, n_epochs=epochs)
    from roverslam.datasets import open as open_dataset
    from roverslam.variants import spec

    wants_scans = scans or any("scans" in spec(n).needs for n in names)
    try:
        return open_dataset(dataset) if wants_scans else open_dataset(dataset, scans=False)
    except TypeError:
        return open_dataset(dataset)


def _report(metrics: dict, out: Path, verdicts: list[str], failures: list[str], json_: bool):
    """The table that ranks (or the JSON) and where the results went on stdout; the skipped
    variants, then one verdict line per gate on stderr (a baseline: the figures that moved
    beyond the tolerance and a closing line), a failed variant last; exit 1 on a failure."""
    from roverslam.cli.console import bench_table, wrote_line

    if json_:
        emit_json(metrics | {"gates_failed": failures})
    else:
        typer.echo(bench_table(metrics))
        figures = sorted(p.name for p in out.glob("*.png"))
        typer.echo(f"full table: {(out / 'metrics.md').resolve()}")
        typer.echo(wrote_line(out, ["metrics.json", "report.html", "poses/", *figures]))
        for name, why in metrics.get("skipped", {}).items():
            typer.echo(f"note: {name} skipped: {why}", err=True)
    for line in verdicts if not json_ else failures:
        typer.echo(line, err=True)
    if failures:
        raise typer.Exit(1)


def _bench_real(name: str, out: Path, json_: bool, variants: list[str] | None = None) -> None:
    """``roverslam bench gtsam:victoria_park``: real data, scored against the best optimum
    of the file's graph (roverslam/realdata/); metrics.json, metrics.md, poses (TUM, the pose
    index as the time stamp) and the map figure."""
    from roverslam import realdata as R
    from roverslam.bench import write_poses as _write_poses
    from roverslam.datasets import open as open_dataset
    from roverslam.datasets.io import atomic_write_bytes
    from roverslam.jsonio import to_json

    ds = open_dataset(name)
    report = R.benchmark(ds, R.VARIANTS if variants is None else variants)
    (out / "poses").mkdir(exist_ok=True)
    files = {n: _write_poses(e, out / "poses") for n, e in report.estimates.items()}
    from roverslam.slam import viz

    ref = report.reference
    files["map"] = str(
        viz.plot_slam(
            report.estimates.get("ekf-all-fej-jcbb", ref),
            ref.poses,
            ref.landmark_xy,
            out / "map.png",
        )
    )
    metrics = report.to_dict() | {"files": files}
    atomic_write_bytes(out / "metrics.json", to_json(metrics).encode())
    atomic_write_bytes(out / "metrics.md", (R.format_table(report) + "\n").encode())
    from roverslam.report import write_report

    write_report(out, metrics, title=f"bench: {name} (against {R.REFERENCE})", kind="bench")
    if json_:
        emit_json(metrics)
    else:
        from roverslam.cli.console import wrote_line

        typer.echo(R.format_table(report))
        names = ["metrics.json", "metrics.md", "report.html", "poses/", "map.png"]
        typer.echo(wrote_line(out, names))


@app.command("variants")
def variants_(plugins: list[str] = PLUGIN_OPT, json_: bool = JSON_OPT) -> None:
    """List every SLAM variant, built-in and plug-in: what it is and which inputs it needs.

    A landmark back end runs as NAME-oracle, NAME-nn or NAME-jcbb; its bare name takes the
    run's --association. (*) marks the bench's defaults.
    """
    from roverslam.variants import describe, load_plugins

    load_plugins(plugins)
    rows = describe()
    if json_:
        emit_json({"variants": rows})
        return
    width = max(len(r["name"]) for r in rows) + 2
    for r in rows:
        mark = "*" if r["default"] else " "
        typer.echo(f"{mark} {r['name']:<{width}}{r['description']}")
        assoc = "; runs as NAME-oracle|nn|jcbb" if len(r["runs_as"]) > 1 else ""
        src = "" if r["source"] == "built-in" else f"; from {r['source']}"
        typer.echo(f"  {'':<{width}}needs {', '.join(r['needs'])}{assoc}{src}")
