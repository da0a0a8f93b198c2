"""Commands: ``render`` (one LIDAR scan to PLY, PCD and a range image) and ``landmarks``
(landmark extraction measured against the true rocks); the pipelines are in
roverslam/scan_pipeline.py.
"""

from __future__ import annotations

from pathlib import Path

import typer

from roverslam.cli.app import JSON_OPT, OUT_OPT, app, emit_json, ensure_out
from roverslam.scan_pipeline import check_at, evaluate_landmarks, render_scan, straight_line_end_s

SOURCE_ARG = typer.Argument(
    None,
    help="Scenario YAML or dataset folder (default: the seed paper's scenario).",
    show_default=False,
)
PRESET_OPT = typer.Option(None, "--preset", help="LIDAR preset (default: the scenario's).")
SEED_OPT = typer.Option(None, "--seed", help="Noise seed (default: the scenario's seed).")


# --- commands ---------------------------------------------------------------------------------


@app.command("render")
def render(
    scenario: Path | None = SOURCE_ARG,
    at: float = typer.Option(0.0, "--at", help="Mission time of the scan [s]."),
    preset: str | None = PRESET_OPT,
    out: Path = OUT_OPT,
    seed: int | None = SEED_OPT,
    traverse: bool = typer.Option(
        False, "--traverse", help="Pose from the simulated traverse, not the straight line."
    ),
    json_: bool = JSON_OPT,
) -> None:
    """Render one LIDAR scan; write scan.ply, scan.pcd, undistorted.ply and range_image.png.
    --at must lie in the traverse: [0, arrival] on the straight line, [0, end] with
    --traverse."""
    from roverslam.datasets.config import load_scenario
    from roverslam.datasets.errors import DatasetError

    if scenario is not None and scenario.is_dir():  # a dataset folder: the scenario that made it
        if not (scenario / "scenario.yaml").is_file():
            raise DatasetError(f"{scenario}: a folder without scenario.yaml (not a dataset)")
        scenario = scenario / "scenario.yaml"
    sc = load_scenario(scenario)
    check_at(
        at, None if traverse else straight_line_end_s(sc), "the straight line at mission.v0_m_per_h"
    )
    summary = render_scan(sc, ensure_out(out), at, preset, seed, traverse)
    if json_:
        emit_json(summary)
    else:
        typer.echo(
            f"{summary['preset']}: {summary['n_points']} points "
            f"({summary['n_rock_points']} on {summary['rocks_hit']} rocks) -> {out}"
        )


@app.command("landmarks")
def landmarks(
    source: Path | None = SOURCE_ARG,
    out: Path = OUT_OPT,
    preset: str | None = PRESET_OPT,
    seed: int | None = SEED_OPT,
    spacing_m: float = typer.Option(
        10.0, "--spacing", min=0.5, help="Scenario form: metres between scans on the line."
    ),
    json_: bool = JSON_OPT,
) -> None:
    """Landmark extraction against the true rocks: precision/recall by range and size,
    centre error; on a dataset also its coverage (the stored observations' recall against the
    ideal sensor's visible rocks, by range and size); writes landmarks.json, landmarks.png and
    coverage.png."""
    summary = evaluate_landmarks(
        source, ensure_out(out), preset, seed, spacing_m, progress=not json_
    )
    if json_:
        emit_json(summary)
        return
    from roverslam.cli.console import landmarks_line, wrote_line

    f = lambda v: "n/a" if v is None else f"{v:.3f}"  # noqa: E731
    typer.echo(landmarks_line(summary))
    cov = summary.get("coverage")
    if cov:
        bins = ", ".join(f"{r['lo']:g}-{r['hi']:g} m {f(r['recall'])}" for r in cov["by_range"])
        typer.echo(
            f"coverage against the ideal sensor's visible rocks: {bins}; rocks >= "
            f"{cov['min_diameter_m']:g} m within {cov['near_m']:g} m {f(cov['recall_near_big'])}"
        )
    names = [Path(str(p)).name for p in summary.get("files", {}).values()]
    typer.echo(wrote_line(out, names or ["landmarks.json"]))
