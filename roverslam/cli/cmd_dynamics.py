"""Commands: ``slope`` (Fig. 2), ``wheel`` (drawbar pull), ``traverse`` (Figs. 3-4)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import typer

from roverslam.cli.app import JSON_OPT, OUT_OPT, SCENARIO_ARG, app, emit_json, ensure_out, to_json

SOILS = "cloddy, mixed or drift (or a soil of the scenario)"
SCENARIO_OPT = typer.Option(None, "--scenario", help="Scenario YAML (default: the paper's).")
OUT_OPTIONAL = typer.Option(None, "--out", "-o", help="Folder for the CSV, JSON and plots.")


def _write_json(path: Path, obj: dict) -> None:
    path.write_text(to_json(obj) + "\n")


def _write_slope_csv(run, path: Path) -> None:
    data = np.column_stack([run.t, run.xy, np.degrees(run.yaw), run.speed * 3600.0, run.slip])
    np.savetxt(
        path,
        data,
        delimiter=",",
        fmt="%.6g",
        header="t_s,x_m,y_m,yaw_deg,speed_m_per_h,slip",
        comments="",
    )


def _with_policy(sc, policy: str | None):
    """The scenario with ``--policy`` as its wheel-speed policy (ConfigError if unknown)."""
    from roverslam.datasets.errors import ConfigError

    if policy is None:
        return sc
    if policy not in ("shared", "kinematic"):
        raise ConfigError(f"--policy: {policy!r} is not shared or kinematic")
    dyn = sc.dynamics.model_copy(update={"wheel_speed_policy": policy})
    return sc.model_copy(update={"dynamics": dyn})


def _max_slip_table(summaries: list[dict]) -> str:
    rows = [
        "| soil | slope [deg] | max slip | steady uphill slip | heading change [deg] |",
        "|---|---|---|---|---|",
    ]
    rows += [
        f"| {s['soil']} | {s['slope_deg']:g} | {s['max_slip']:.3f} | "
        f"{s['steady_uphill_slip']:.3f} | {s['heading_change_deg']:.1f} |"
        for s in summaries
    ]
    return "\n".join(rows) + "\n"


def _write_slope_outputs(runs, result: dict, out: Path, paper: bool) -> None:
    """trajectory_SOIL_SLOPE.csv per run, Fig. 2 per slope, slope.json (and max_slip.md)."""
    from roverslam.pipeline import plot_slope_figures

    ensure_out(out)
    for r in runs:
        tag = f"{r.summary['soil']}_{r.summary['slope_deg']:g}"
        _write_slope_csv(r, out / f"trajectory_{tag}.csv")
    plot_slope_figures(runs, out)
    _write_json(out / "slope.json", result)
    if paper:
        (out / "max_slip.md").write_text(_max_slip_table([r.summary for r in runs]))


@app.command("slope")
def slope(
    soil: str = typer.Option("drift", "--soil", help=SOILS),
    slope_deg: float = typer.Option(21.0, "--slope", help="Slope angle [deg]."),
    steer_deg: float = typer.Option(4.0, "--steer", help="Constant steering delta [deg]."),
    v0: float = typer.Option(38.0, "--v0", help="Initial speed [m/h]."),
    duration: float = typer.Option(20000.0, "--duration", help="Simulated time [s]."),
    heading: float = typer.Option(90.0, "--heading", help="Start heading, 90 = up the slope."),
    dt: float | None = typer.Option(None, "--dt", help="Step [s] (default: dynamics.dt_s)."),
    paper: bool = typer.Option(False, "--paper", help="All Fig. 2 panels: 21 and 26 deg."),
    policy: str | None = typer.Option(
        None, "--policy", help="Wheel speeds: shared (paper) or kinematic (default: scenario)."
    ),
    scenario: Path | None = SCENARIO_OPT,
    out: Path | None = OUT_OPTIONAL,
    json_: bool = JSON_OPT,
) -> None:
    """The rover on a uniform slope with constant steering (paper Fig. 2)."""
    from roverslam.datasets.config import load_scenario
    from roverslam.sim.slope import PAPER_CASES, run_slope

    sc = _with_policy(load_scenario(scenario), policy)
    cases = PAPER_CASES if paper else ((slope_deg, sc.soil_name(soil, "--soil")),)
    options = dict(steer_deg=steer_deg, v0_m_per_h=v0, duration_s=duration, heading_deg=heading)
    runs = [run_slope(sc, so, sl, dt_s=dt, **options) for sl, so in cases]
    summaries = [r.summary for r in runs]
    result = {"runs": summaries} if paper else dict(summaries[0])
    if paper:
        result["max_slip_table"] = {
            f"{s['soil']}_{s['slope_deg']:g}": s["max_slip"] for s in summaries
        }
    if out is not None:
        _write_slope_outputs(runs, result, out, paper)
    if json_:
        emit_json(result)
        return
    for s in summaries:
        typer.echo(
            f"{s['soil']:7s} {s['slope_deg']:5.1f} deg: max slip {s['max_slip']:.3f}, steady "
            f"uphill {s['steady_uphill_slip']:.3f}, immobilized {s['immobilized']}, heading "
            f"change {s['heading_change_deg']:.1f} deg "
            f"(late {s['heading_change_late_deg']:.1f})"
            f", distance {s['distance_m']:.1f} m"
        )


@app.command("wheel")
def wheel(
    soil: str = typer.Option("cloddy", "--soil", help=SOILS),
    load: float | None = typer.Option(None, "--load", help="Wheel load [N] (default m g / n)."),
    model: str = typer.Option("flexible", "--model", help="flexible, rigid or auto."),
    scenario: Path | None = SCENARIO_OPT,
    out: Path | None = OUT_OPTIONAL,
    json_: bool = JSON_OPT,
) -> None:
    """Drawbar pull over weight and sinkage against slip on level ground."""
    from roverslam.datasets.config import load_scenario
    from roverslam.datasets.errors import ConfigError
    from roverslam.sim.terramechanics import (
        MODEL_CODES,
        drawbar_curve,
        soil_array,
        wheel_array,
    )

    sc = load_scenario(scenario)
    soil = sc.soil_name(soil, "--soil")  # any case; the canonical name in every output
    if model not in MODEL_CODES:
        raise ConfigError(f"--model: {model!r} is not one of {', '.join(MODEL_CODES)}")
    g = sc.planet.gravity_m_s2
    W = load if load is not None else sc.rover.mass_kg * g / sc.rover.n_wheels
    if W <= 0.0:
        raise ConfigError("--load: must be positive")
    slips = np.round(np.linspace(0.0, 0.95, 20), 4)
    dp, sink = drawbar_curve(soil_array(sc.soils[soil]), wheel_array(sc.rover), W, g, slips, model)
    if out is not None:
        from roverslam.sim.dynamics_viz import plot_drawbar

        ensure_out(out)
        np.savetxt(
            out / "drawbar.csv",
            np.column_stack([slips, dp, sink]),
            delimiter=",",
            fmt="%.6g",
            header="slip,dp_over_w,sinkage_m",
            comments="",
        )
        plot_drawbar(slips, dp, sink, out / "drawbar.png", f"{soil}, {model}, W = {W:.0f} N")
    if json_:
        emit_json({"slip": slips, "dp_over_w": dp, "sinkage_m": sink})
    else:
        typer.echo(f"{soil}, {model} wheel, load {W:.1f} N")
        typer.echo("  slip   DP/W   sinkage [mm]")
        for s, d, z in zip(slips, dp, sink, strict=True):
            typer.echo(f"  {s:5.2f}  {d:6.3f}  {1e3 * z:6.2f}")


@app.command("traverse")
def traverse(
    scenario: Path | None = SCENARIO_ARG,
    out: Path = OUT_OPT,
    seed: int | None = typer.Option(None, "--seed", help="Sensor-noise seed (default: scenario)."),
    json_: bool = JSON_OPT,
) -> None:
    """The paper's mission to the target: truth, odometry, summary.json, Figs. 3 and 4.

    Stops early once the rover is immobilised (summary: immobilized); summary.json carries the
    steady slip (steady_slip, comparable to the slope command's steady uphill slip)."""
    from roverslam.datasets.config import load_scenario
    from roverslam.pipeline import plot_traverse_figures
    from roverslam.sim.terrain import build_site
    from roverslam.sim.traverse import simulate_traverse

    sc = load_scenario(scenario)
    ensure_out(out)
    site = build_site(sc)
    res = simulate_traverse(sc, site, seed=seed, progress=True)
    P = res.truth.poses
    roll = np.degrees(np.arctan2(P[:, 2, 1], P[:, 2, 2]))
    pitch = np.degrees(-np.arcsin(np.clip(P[:, 2, 0], -1, 1)))
    yaw = np.degrees(np.arctan2(P[:, 1, 0], P[:, 0, 0]))
    cols = [
        res.truth.times,
        P[:, 0, 3],
        P[:, 1, 3],
        P[:, 2, 3],
        roll,
        pitch,
        yaw,
        res.speed_m_s,
        res.speed_ref_m_s,
        *res.slip.T,
    ]
    head = "t_s,x_m,y_m,z_m,roll_deg,pitch_deg,yaw_deg,speed_m_s,speed_ref_m_s," + ",".join(
        f"slip_{i}" for i in range(res.slip.shape[1])
    )
    np.savetxt(
        out / "truth.csv",
        np.column_stack(cols),
        delimiter=",",
        fmt="%.9g",
        header=head,
        comments="",
    )
    odo = np.array([[o.t, o.dt, o.distance, o.yaw] for o in res.odometry]).reshape(-1, 4)
    np.savetxt(
        out / "odometry.csv",
        odo,
        delimiter=",",
        fmt="%.9g",
        header="t_s,dt_s,distance_m,imu_yaw_rad",
        comments="",
    )
    summary = dict(res.summary, waypoints_m=res.waypoints.tolist())
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    plot_traverse_figures(sc, site, res, out)
    if json_:
        emit_json(summary)
    else:
        s = res.summary
        slip = "n/a" if s["steady_slip"] is None else f"{s['steady_slip']:.3f}"
        verdict = "IMMOBILISED, " if s["immobilized"] else ""
        typer.echo(
            f"{verdict}final position ({s['final_position_m'][0]:.3f}, "
            f"{s['final_position_m'][1]:.3f}) m, speed {s['final_speed_m_s']:.2e} m/s, "
            f"steady slip {slip}, min clearance {s['min_clearance_m']:.2f} m, "
            f"{s['sim_time_s']:.0f} s simulated in {s['wall_time_s']:.1f} s -> {out}"
        )
