"""The rover (paper Table I), its mission (paper Sec. III) and its dynamics' settings."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from .base import _Model


class Rover(_Model):
    """ExoMars-class rover, paper Table I (and the ExoMars mast for the LIDAR height). The
    upper bounds keep the model's forces finite, ten times past the heaviest planetary rover
    (Perseverance, 1,025 kg, NASA JPL's mission facts) and its dimensions."""

    mass_kg: float = Field(310.0, gt=0.0, le=1e4, description="m, Table I")
    p_gr_Pa: float = Field(
        14600.0, gt=0.0, le=1e7, description="tyre ground pressure p_gr, Table I"
    )
    wheel_radius_m: float = Field(0.1425, gt=0.0, le=5.0, description="R_w, Table I")
    wheel_width_m: float = Field(0.12, gt=0.0, le=5.0, description="b, Table I")
    wheelbase_m: float = Field(1.35, gt=0.0, le=20.0, description="L, Table I")
    track_m: float = Field(1.2, gt=0.0, le=20.0, description="t, Table I")
    v_max_m_per_h: float = Field(100.0, gt=0.0, description="v_max, Table I")
    v_c_m_per_h: float = Field(40.0, gt=0.0, description="nominal speed v_c, Table I")
    n_wheels: int = Field(6, ge=4, le=8, description="ExoMars has 6 wheels")
    lidar_height_m: float = Field(
        1.8, gt=0.0, le=5.0, description="LIDAR above the base frame (ExoMars mast, about 2 m)"
    )
    cg_height_m: float = Field(0.5, gt=0.0, description="centre of mass above the ground")

    @model_validator(mode="after")
    def _speeds(self) -> Rover:
        if self.v_c_m_per_h > self.v_max_m_per_h:
            raise ValueError("v_c_m_per_h must not exceed v_max_m_per_h")
        return self


class Mission(_Model):
    """Paper Sec. III: start at the origin, target (100, 350) m, initial speed 38 m/h."""

    start_m: tuple[float, float] = (0.0, 0.0)
    start_heading_deg: float = Field(90.0, description="from +x (east) counter-clockwise")
    target_m: tuple[float, float] = (100.0, 350.0)
    v0_m_per_h: float = Field(38.0, ge=0.0)
    approach_radius_m: float = Field(20.0, gt=0.0, description="proportional steering inside")
    via_m: tuple[tuple[float, float], ...] = Field(
        (), description="points the route passes through, in order, before the target"
    )
    laps: int = Field(1, ge=1, le=100, description="times the via points and target are driven")


class Dynamics(_Model):
    """Rover dynamics (``roverslam.sim``): integration, wheel model, speed and steering control,
    planner. See sim/vehicle.py for why the body velocities are integrated implicitly."""

    dt_s: float = Field(1.0, gt=0.0, le=10.0, description="integration step (backward Euler)")
    wheel_model: Literal["auto", "flexible", "rigid"] = Field(
        "auto",
        description="auto = flexible: the flexible tyre, Wong's critical pressure picks its "
        "elastic or rigid mode; rigid: the Wong-Reece rigid wheel",
    )
    load_model: Literal["equal", "lateral", "transfer", "bogie"] = Field(
        "bogie",
        description="equal: F_z = m g cos(i) / n_w (paper Eq. 1); transfer: plus the "
        "static load transfer of the in-plane gravity at the centre-of-mass height; lateral: "
        "Eq. (1) along the rover, the roll load transfer across it; bogie: the ExoMars 3-bogie "
        "statics",
    )
    wheel_speed_policy: Literal["shared", "kinematic"] = Field(
        "shared",
        description="shared: all wheels at the one commanded Omega R_w (paper Eq. 5); "
        "kinematic: each wheel at its own arc speed",
    )
    speed_kp_per_s: float = Field(0.15, ge=0.0, description="PD gain on the speed error")
    speed_kd: float = Field(0.3, ge=0.0, description="PD gain on the speed-error rate")
    min_rim_speed_m_per_h: float = Field(2.0, gt=0.0, description="never lock the wheels")
    max_rim_speed_m_per_h: float = Field(400.0, gt=0.0, description="wheel-speed limit")
    steer_max_deg: float = Field(12.0, gt=0.0, lt=45.0, description="guidance steering limit")
    steer_gain: float = Field(2.0, gt=0.0, description="steering per heading error [-]")
    lookahead_m: float = Field(2.0, gt=0.0, description="pure-pursuit lookahead on the legs")
    planner_clearance_m: float = Field(0.6, ge=0.0, description="margin beyond the footprint")
    planner_resolution_m: float = Field(0.5, gt=0.0, le=5.0)
    arrive_radius_m: float = Field(0.15, gt=0.0, description="stop commanding speed inside")
    max_time_s: float = Field(60000.0, gt=0.0, description="traverse time limit")
