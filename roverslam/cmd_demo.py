"""Command: ``demo``, the paper's scenario end to end (what ``make demo`` runs)."""

from __future__ import annotations

from pathlib import Path

import typer

from roverslam.app import JSON_OPT, SCENARIO_ARG, app, emit_json, ensure_out

DEMO_OUT = typer.Option(Path("runs/demo"), "--out", "-o", help="Folder for everything.")
TABLE_METRICS = (
    "final_error_m",
    "final_error_origin_m",
    "ate_se2_rmse_m",
    "map_rmse_m",
    "nees_mean",
    "runtime_s",
)


def results_table(metrics: dict) -> str:
    """The bench's headline figures, one row per variant."""
    head = f"{'variant':20s}" + "".join(f"{m:>22s}" for m in TABLE_METRICS)
    rows = [head]
    for name, vals in metrics.get("variants", {}).items():
        cells = []
        for m in TABLE_METRICS:
            v = vals.get(m)
            cells.append(f"{v:22.4g}" if isinstance(v, (int, float)) else f"{'-':>22s}")
        rows.append(f"{name:20s}" + "".join(cells))
    return "\n".join(rows)


@app.command("demo")
def demo(
    scenario: Path | None = SCENARIO_ARG,
    out: Path = DEMO_OUT,
    workers: int | None = typer.Option(None, "--workers", "-j", min=1, help="Render processes."),
    variants: str | None = typer.Option(None, "--variants", help="Default: every variant."),
    force: bool = typer.Option(False, "--force", help="Regenerate the dataset."),
    slope_duration: float = typer.Option(
        20000.0, "--slope-duration", min=1.0, help="Simulated seconds of each Fig. 2 slope run."
    ),
    json_: bool = JSON_OPT,
) -> None:
    """Run the seed paper's scenario end to end (generate, then bench every variant) and name
    the folder with the dataset, the figures (Figs. 2-7) and the metrics."""
    from roverslam.datasets.config import load_scenario
    from roverslam.pipeline import run_demo

    names = [v.strip() for v in variants.split(",") if v.strip()] if variants else None
    summary = run_demo(
        load_scenario(scenario),
        ensure_out(out),
        workers=workers,
        force=force,
        variants=names,
        slope_duration_s=slope_duration,
    )
    if json_:
        emit_json(summary)
        return
    for key in ("metrics", "metrics_paper"):
        m = summary[key]
        typer.echo(f"{m['options']['setting']}:")
        typer.echo(results_table(m))
    root = out.resolve()
    typer.echo(f"\nresults in {root} ({summary['wall_s']['total']:.0f} s):")
    for name, path in summary["folders"].items():
        typer.echo(f"  {name + '/':10s} {path}")
    typer.echo(f"  figures: {', '.join(Path(f).name for f in summary['figures'])}")
    rec = summary.get("recording")
    if rec is not None:
        typer.echo(f"  3-D view: {rec['out']} ({rec['bytes'] / 1e6:.0f} MB; rerun {rec['out']})")
