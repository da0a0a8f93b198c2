"""Command: ``navigate``, the closed loop (plan, drive, replan at each LIDAR epoch) scored on
the truth side (the library: roverslam/navigate.py)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from roverslam.cli.app import JSON_OPT, OUT_OPT, SCENARIO_ARG, app, emit_json


def _is_ours(data: bytes) -> bool:
    m = json.loads(data)
    return isinstance(m, dict) and isinstance(m.get("mode"), dict) and "spl" in m


@app.command("navigate")
def navigate(
    scenario: Path | None = SCENARIO_ARG,
    out: Path = OUT_OPT,
    map_: str = typer.Option(
        "known",
        "--map",
        help="What the planner plans on: known (the scenario's rocks, the paper's phase) or "
        "perceived (the rover's hazard map from its own scans).",
    ),
    pose: str = typer.Option(
        "truth",
        "--pose",
        help="What guidance steers on: truth (the simulator's pose), dr, an EKF variant of "
        "the registry (ekf-all-fej, ...) or an iSAM2 variant (isam2, isam2-dogleg: the online "
        "pose; not lm, a batch smoother); `roverslam variants`.",
    ),
    seed: int | None = typer.Option(
        None, "--seed", help="Site and sensor-noise seed (default: the scenario's)."
    ),
    figure: bool = typer.Option(True, "--figure/--no-figure", help="Write navigate.png."),
    force: bool = typer.Option(False, "--force", help="Replace an earlier navigate output."),
    json_: bool = JSON_OPT,
) -> None:
    """Drive the mission in the closed loop: at each LIDAR epoch sense (scan, odometry),
    update the pose estimate and the map, plan from the pose to the target on the map, then
    advance the simulator to the next epoch under the guidance.
    Scored on the truth: success (within 1 m, no collision, inside the time budget), the
    smallest clearance to the rocks and terrain, arrival error, path length against the
    known-map optimal path, SPL, drive rate [m/h], planning time per cycle. Writes
    metrics.json, cycles.csv and navigate.png, and what `roverslam view` reads: plans.csv,
    scenario.yaml, groundtruth.tum, poses/ (the believed poses) and, with --map perceived,
    hazard_map.npy, hazard_map_known.npy and hazard_map.json."""
    from roverslam.datasets.config import load_scenario
    from roverslam.datasets.io import Marker, prepare_output
    from roverslam.navigate import navigate as run
    from roverslam.navigate_io import RESULT_ENTRIES
    from roverslam.navigate_modes import check_modes

    check_modes(map_, pose)
    sc = load_scenario(scenario)
    prepare_output(out, force=force, ours=RESULT_ENTRIES, marker=Marker("metrics.json", _is_ours))
    m = run(sc, out, map=map_, pose=pose, seed=seed, progress=not json_, figure=figure).metrics
    if json_:
        emit_json(m)
        return
    verdict = "SUCCESS" if m["success"] else "FAILURE"
    est = m.get("estimator_time_s_mean")
    est = "" if est is None else f", {1e3 * est:.1f} ms estimating each"
    typer.echo(
        f"{verdict}: arrival error {m['arrival_error_m']:.3f} m, final position "
        f"({m['final_position_m'][0]:.3f}, {m['final_position_m'][1]:.3f}) m, "
        f"min clearance {m['min_clearance_m']:.2f} m, path {m['path_length_m']:.1f} m "
        f"({m['path_length_ratio']:.3f} x optimal), SPL {m['spl']:.3f}, "
        f"{m['drive_rate_m_per_h']:.1f} m/h, {m['cycles']} cycles "
        f"({1e3 * m['planning_time_s_mean']:.1f} ms planning each, {m['replans']} replans"
        f"{est}), "
        f"{m['sim_time_s']:.0f} s simulated in {m['wall_time_s']:.1f} s -> {out}"
    )
