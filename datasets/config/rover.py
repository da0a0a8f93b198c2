"""The rover (paper Table I), its mission (paper Sec. III) and its dynamics' settings."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from .base import OURS, PAPER_SEC_III, PAPER_TABLE_I, _Model, cite

_EXOMARS = "ExoMars rover (ESA): 6 wheels, a mast of about 2 m"
_CONTROL = "roverslam's controller (sim/control.py), not in the paper"
_PLANNER = "roverslam's planner (sim/planner.py), not in the paper"


class Rover(_Model):
    """ExoMars-class rover, paper Table I (and the ExoMars mast for the LIDAR height). The
    upper bounds keep the model's forces finite (docs/design/scenario_defaults.md)."""

    mass_kg: float = Field(
        310.0, gt=0.0, le=1e4, description="m", json_schema_extra=cite(PAPER_TABLE_I)
    )
    p_gr_Pa: float = Field(
        14600.0,
        gt=0.0,
        le=1e7,
        description="tyre ground pressure p_gr",
        json_schema_extra=cite(PAPER_TABLE_I),
    )
    wheel_radius_m: float = Field(
        0.1425, gt=0.0, le=5.0, description="R_w", json_schema_extra=cite(PAPER_TABLE_I)
    )
    wheel_width_m: float = Field(
        0.12, gt=0.0, le=5.0, description="b", json_schema_extra=cite(PAPER_TABLE_I)
    )
    wheelbase_m: float = Field(
        1.35, gt=0.0, le=20.0, description="L", json_schema_extra=cite(PAPER_TABLE_I)
    )
    track_m: float = Field(
        1.2, gt=0.0, le=20.0, description="t", json_schema_extra=cite(PAPER_TABLE_I)
    )
    v_max_m_per_h: float = Field(
        100.0, gt=0.0, description="v_max", json_schema_extra=cite(PAPER_TABLE_I)
    )
    v_c_m_per_h: float = Field(
        40.0, gt=0.0, description="nominal speed v_c", json_schema_extra=cite(PAPER_TABLE_I)
    )
    n_wheels: int = Field(6, ge=4, le=8, json_schema_extra=cite(_EXOMARS))
    lidar_height_m: float = Field(
        1.8,
        gt=0.0,
        le=5.0,
        description="LIDAR above the base frame",
        json_schema_extra=cite(_EXOMARS),
    )
    cg_height_m: float = Field(
        0.5, gt=0.0, description="centre of mass above the ground", json_schema_extra=cite(OURS)
    )

    @model_validator(mode="after")
    def _speeds(self) -> Rover:
        if self.v_c_m_per_h > self.v_max_m_per_h:
            raise ValueError("v_c_m_per_h must not exceed v_max_m_per_h")
        return self


class Mission(_Model):
    """Paper Sec. III: start at the origin, target (100, 350) m, initial speed 38 m/h; positions
    [m] in the site's frame, headings [deg] from +x counter-clockwise."""

    start_m: tuple[float, float] = Field((0.0, 0.0), json_schema_extra=cite(PAPER_SEC_III))
    start_heading_deg: float = Field(
        90.0,
        description="from +x (east) counter-clockwise",
        json_schema_extra=cite("roverslam's choice: facing +y, towards the paper's target"),
    )
    target_m: tuple[float, float] = Field((100.0, 350.0), json_schema_extra=cite(PAPER_SEC_III))
    v0_m_per_h: float = Field(38.0, ge=0.0, json_schema_extra=cite(PAPER_SEC_III))
    approach_radius_m: float = Field(
        20.0,
        gt=0.0,
        description="proportional steering inside",
        json_schema_extra=cite(_CONTROL),
    )
    via_m: tuple[tuple[float, float], ...] = Field(
        (),
        description="points the route passes through, in order, before the target",
        json_schema_extra=cite("none: the paper's single leg (Sec. III)"),
    )
    laps: int = Field(
        1,
        ge=1,
        le=100,
        description="times the via points and target are driven",
        json_schema_extra=cite("one: the paper's traverse (Sec. III)"),
    )


class Dynamics(_Model):
    """Rover dynamics (``roverslam.sim``): integration, wheel model, speed and steering control,
    planner. See sim/vehicle.py for why the body velocities are integrated implicitly."""

    dt_s: float = Field(
        1.0,
        gt=0.0,
        le=10.0,
        description="integration step (backward Euler)",
        json_schema_extra=cite("roverslam's integrator (sim/vehicle.py), not in the paper"),
    )
    wheel_model: Literal["auto", "flexible", "rigid"] = Field(
        "auto",
        description="auto = flexible: the flexible tyre, Wong's critical pressure picks its "
        "elastic or rigid mode; rigid: the Wong-Reece rigid wheel",
        json_schema_extra=cite("Wong, Theory of Ground Vehicles: the flexible tyre's modes"),
    )
    load_model: Literal["equal", "lateral", "transfer", "bogie"] = Field(
        "bogie",
        description="equal: F_z = m g cos(i) / n_w (paper Eq. 1); transfer: plus the "
        "static load transfer of the in-plane gravity at the centre-of-mass height; lateral: "
        "Eq. (1) along the rover, the roll load transfer across it; bogie: the ExoMars 3-bogie "
        "statics",
        json_schema_extra=cite("roverslam's choice: the ExoMars 3-bogie statics (paper: Eq. 1)"),
    )
    wheel_speed_policy: Literal["shared", "kinematic"] = Field(
        "shared",
        description="shared: all wheels at the one commanded Omega R_w (paper Eq. 5); "
        "kinematic: each wheel at its own arc speed",
        json_schema_extra=cite("paper Eq. (5)"),
    )
    speed_kp_per_s: float = Field(
        0.15, ge=0.0, description="PD gain on the speed error", json_schema_extra=cite(_CONTROL)
    )
    speed_kd: float = Field(
        0.3, ge=0.0, description="PD gain on the speed-error rate", json_schema_extra=cite(_CONTROL)
    )
    min_rim_speed_m_per_h: float = Field(
        2.0, gt=0.0, description="never lock the wheels", json_schema_extra=cite(_CONTROL)
    )
    max_rim_speed_m_per_h: float = Field(
        400.0, gt=0.0, description="wheel-speed limit", json_schema_extra=cite(_CONTROL)
    )
    steer_max_deg: float = Field(
        12.0,
        gt=0.0,
        lt=45.0,
        description="guidance steering limit",
        json_schema_extra=cite(_CONTROL),
    )
    steer_gain: float = Field(
        2.0,
        gt=0.0,
        description="steering per heading error [-]",
        json_schema_extra=cite(_CONTROL),
    )
    lookahead_m: float = Field(
        2.0,
        gt=0.0,
        description="pure-pursuit lookahead on the legs",
        json_schema_extra=cite("pure pursuit (Coulter 1992); roverslam's choice of value"),
    )
    planner_clearance_m: float = Field(
        0.6, ge=0.0, description="margin beyond the footprint", json_schema_extra=cite(_PLANNER)
    )
    planner_resolution_m: float = Field(0.5, gt=0.0, le=5.0, json_schema_extra=cite(_PLANNER))
    arrive_radius_m: float = Field(
        0.15, gt=0.0, description="stop commanding speed inside", json_schema_extra=cite(_CONTROL)
    )
    max_time_s: float = Field(
        60000.0,
        gt=0.0,
        description="traverse time limit",
        json_schema_extra=cite(OURS),
    )
