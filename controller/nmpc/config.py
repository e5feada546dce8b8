"""Configuration of the whole-body NMPC: horizon, weights, limits, margins, solver options.

Every number carries its unit. The generalized velocity is ``(v, omega, dq...)``: base forward
speed (m/s), base yaw rate (rad/s), arm joint rates (rad/s, root to tip); accelerations and jerks
follow the same order with one more and two more time derivatives. The per-axis vectors
(limits, velocity/acceleration/jerk weights) default to the default robot's sizes;
:meth:`NmpcConfig.for_robot` sizes them for a robot (its own limits where the config sets none).

The guidance's own section, :class:`GuidanceConfig`, lives in
:mod:`controller.nmpc.guidance_config` and is importable from here.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import (
    Field,
    NonNegativeFloat,
    PositiveFloat,
    PositiveInt,
    field_validator,
    model_validator,
)

from sloshless.controller.nmpc.guidance_config import GuidanceConfig
from sloshless.controller.nmpc.hpipm_native import IPM_OPTIONS
from sloshless.controller.robot_description import RobotDescription, default_robot_description
from sloshless.controller.tray_workspace import TrayWorkspace, tray_workspace
from sloshless.controller.validation import FiniteFrozenModel

Vec3 = tuple[float, float, float]
#: One number per axis of the generalized velocity: the base's inputs then the arm's joints.
AxisVec = tuple[float, ...]

_DEFAULT_ROBOT = default_robot_description()
#: The default robot's base inputs ``(v, omega)``, their axes, and its arm joints.
_DEFAULT_AXES = _DEFAULT_ROBOT.base_motion.axes
_N_BASE = len(_DEFAULT_AXES)
_N_ARM = _DEFAULT_ROBOT.n_arm


def _v8(base: tuple[float, float], arm: tuple[float, ...] | float) -> AxisVec:
    """A per-axis vector of the default robot: the base's two, then ``arm`` (one per joint, or
    one number for every joint)."""
    arm = (float(arm),) * _N_ARM if isinstance(arm, (int, float)) else tuple(arm)
    return (*base, *arm)


def _base_part(planar: Any, axes: tuple[str, ...]) -> tuple[float, ...]:
    """One number per base input of a base whose inputs move along ``axes`` (``linear``,
    ``angular``), from ``planar``'s ``linear`` and ``angular`` numbers."""
    return tuple(float(getattr(planar, a)) for a in axes)


def _robot_limits(description: RobotDescription) -> dict[str, AxisVec]:
    """A robot's velocity, acceleration and jerk limits per axis (its file's)."""
    lim, axes = description.base_limits, description.base_motion.axes
    out = {
        "velocity": (*_base_part(lim and lim.speed, axes), *description.velocity_limits),
        "acceleration": (*_base_part(lim and lim.acceleration, axes),
                         *description.acceleration_limits),
        "jerk": (*_base_part(lim and lim.jerk, axes), *description.jerk_limits),
    }
    return {k: tuple(float(x) for x in v) for k, v in out.items()}


def _default_workspace() -> TrayWorkspace:
    """The default robot's tray box (computed on first use, not at import)."""
    return tray_workspace(_DEFAULT_ROBOT)


#: The guidance's limits of the base's turn and the base limit each is tuned against: (the
#: limit's kind, its axis). The reference's speed, acceleration and jerk along the path are the
#: tray's (what the cup takes, GuidanceConfig.liquid_scaling), not the base's: a reference
#: ahead of a slower base waits for it (lag_start, lag_stop) while the NMPC drives the base at
#: its own limits; a turn ahead of the base is taken up by the arm swinging the tray round.
_GUIDANCE_BASE_LIMITS = {
    "turn_rate": ("speed", "angular"), "turn_acceleration": ("acceleration", "angular"),
    "turn_jerk": ("jerk", "angular"),
}


def _guidance_for_robot(guidance: GuidanceConfig, description: RobotDescription
                       ) -> GuidanceConfig:
    """``guidance`` for a robot's base and arm: each limit of the base's turn the config does
    not set (:data:`_GUIDANCE_BASE_LIMITS`) times the robot's limit over the default robot's on
    the same axis, and the shoulder's turn rate (``shoulder_rate``) times the ratio of the arm's
    first joints' rate limits, so the turns keep the proportions tuned on the default robot (the
    default robot's own: unchanged)."""
    lim, ref = description.base_limits, _DEFAULT_ROBOT.base_limits
    if lim is None or ref is None or not description.base_motion.moves:
        return guidance
    update = {}
    for name, (kind, axis) in _GUIDANCE_BASE_LIMITS.items():
        value = getattr(guidance, name)
        if name in guidance.model_fields_set or value is None:
            continue
        ratio = getattr(getattr(lim, kind), axis) / getattr(getattr(ref, kind), axis)
        if ratio != 1.0:
            update[name] = value * ratio
    # the shoulder's turn: the same fraction of the arm's first joint's rate limit
    ratio = description.velocity_limits[0] / _DEFAULT_ROBOT.velocity_limits[0]
    if "shoulder_rate" not in guidance.model_fields_set and ratio != 1.0:
        update["shoulder_rate"] = guidance.shoulder_rate * ratio
    return guidance.model_copy(update=update) if update else guidance


class LimitsConfig(FiniteFrozenModel):
    """Box limits of the generalized velocity, acceleration and jerk (planning limits).

    The base's hardware limits are |v| <= 2 m/s and |omega| <= 4 rad/s; the defaults here are
    lower, as the design asks. Arm velocity limits are Kinova's (36 deg/s joints 1-3, 48 deg/s 4-6).
    """

    velocity: AxisVec = Field(
        _robot_limits(_DEFAULT_ROBOT)["velocity"], min_length=3,
        description="|v| m/s, |omega| rad/s, |dq| rad/s (one per joint); default: the robot "
        "file's")
    acceleration: AxisVec = Field(
        _robot_limits(_DEFAULT_ROBOT)["acceleration"], min_length=3,
        description="m/s^2, rad/s^2, rad/s^2 (one per joint); default: the robot file's")
    jerk: AxisVec = Field(
        _robot_limits(_DEFAULT_ROBOT)["jerk"], min_length=3,
        description="m/s^3, rad/s^3, rad/s^3 (one per joint); default: the robot file's")
    workspace_lower: Vec3 = Field(
        default_factory=lambda: _default_workspace().lower,
        description="tray origin box in base_link, lower corner, m; default: the robot's "
        "level-tray reach above its base (controller.tray_workspace)")
    workspace_upper: Vec3 = Field(
        default_factory=lambda: _default_workspace().upper,
        description="tray origin box in base_link, upper corner, m; default: the robot's "
        "level-tray reach above its base (controller.tray_workspace)")
    manipulability_min: float = Field(
        2e-6,
        ge=0.0,
        description="epsilon of det(J J^T) > epsilon (seed eq. 7e), J the 6x6 EE Jacobian",
    )

    @model_validator(mode="after")
    def _positive(self) -> LimitsConfig:
        for name in ("velocity", "acceleration", "jerk"):
            if any(v <= 0 for v in getattr(self, name)):
                raise ValueError(f"{name} limits must be positive")
        if any(lo >= hi for lo, hi in zip(self.workspace_lower, self.workspace_upper, strict=True)):
            raise ValueError("workspace_lower must be below workspace_upper on every axis")
        return self


#: the default of ``limits.manipulability_min`` (a default argument's, without building a
#: LimitsConfig, whose tray box is computed on first use)
MANIPULABILITY_MIN: float = LimitsConfig.model_fields["manipulability_min"].default


class MarginsConfig(FiniteFrozenModel):
    """Safety margins of the contact and water constraints, the same for every object and liquid
    of the payload (dimensionless unless stated). The friction coefficients themselves are the
    payload's (``Scenario.model_payload()``: the tray's friction already applied)."""

    normal_min: float = Field(
        3.0, ge=0.0, description="least normal specific force of each object on its support, "
        "m/s^2"
    )
    friction_margin: float = Field(
        0.25, ge=0.0, lt=1.0, description="use mu*(1-margin) in the friction cone"
    )
    tip_margin: float = Field(
        0.3, ge=0.0, lt=1.0,
        description="keep the resultant within (1-margin) of each footprint's radius/half extent"
    )
    spill_margin_min: float = Field(
        0.45, ge=0.0, lt=1.0, description="least spill margin (1 - wall rise / freeboard)"
    )


class RobustConfig(FiniteFrozenModel):
    """Worst-case planning against a model that is off (the robust mode; 0: plan with the
    model as it is). The friction of every contact is planned at ``(1 - friction)`` of the
    model's (on top of ``margins.friction_margin``), and every liquid at ``fill_m`` above its
    model fill (less freeboard, the worst case for spilling), kept 2 mm below the rim."""

    friction: float = Field(
        0.0, ge=0.0, lt=1.0, description="relative uncertainty of the friction coefficients")
    fill_m: float = Field(0.0, ge=0.0, le=0.05, description="uncertainty of the fill heights, m")


class WeightsConfig(FiniteFrozenModel):
    """Square roots of the diagonal weights of the least-squares cost (eq. 5), per residual.

    ``*_transport`` apply while the guidance reference moves, ``*_goal`` once it has arrived.
    """

    position_transport: PositiveFloat = Field(8.0, description="1/m")
    position_goal: PositiveFloat = Field(
        20.0, description="on the tray's position error once the reference has arrived, 1/m "
        "(> 0); heavier makes the plan correct millimetre overshoots faster than the rest speed")
    tilt_transport: float = Field(0.3, ge=0.0, description="on e_z - R^T e_z (level tray)")
    tilt_goal: float = Field(6.0, ge=0.0, description="on e_z - R^T e_z (level tray)")
    yaw_transport: float = Field(0.5, ge=0.0, description="on the first two columns of I - R^T R_r")
    yaw_goal: float = Field(6.0, ge=0.0, description="on the first two columns of I - R^T R_r")
    base_transport: float = Field(2.0, ge=0.0, description="base pose vs guidance, 1/m and 1/rad")
    base_goal: float = Field(
        0.0, ge=0.0, description="base pose vs its placement at the goal, 1/m and 1/rad"
    )
    posture: float = Field(
        0.3, ge=0.0,
        description="arm joints vs the nominal posture while transporting, 1/rad (fades to 0 at "
        "the goal, where the tray pose fixes the arm)",
    )
    velocity: AxisVec = Field(_v8((0.05, 0.05), 0.1), min_length=3, description="s/m, s/rad")
    velocity_goal_scale: PositiveFloat = Field(
        5.0, description="the arm's velocity weights times this at the goal (> 0, "
        "dimensionless): damps the last motions, so the arm corrects an overshoot below the "
        "rest rate"
    )
    base_velocity_goal_scale: PositiveFloat = Field(
        10.0,
        description="base (v, omega) velocity weights times this at the goal: the base parks and "
        "the arm (6 joints for the 6-D tray pose, no null space) places the tray, so no slow "
        "base/arm null-space drift delays the arrival",
    )
    acceleration: AxisVec = Field(_v8((0.05, 0.05), 0.05), min_length=3,
                                  description="s^2/m, s^2/rad")
    jerk: AxisVec = Field(_v8((0.003, 0.003), 0.003), min_length=3, description="s^3/m, s^3/rad")
    smoothing_goal_scale: PositiveFloat = Field(
        0.3, description="acceleration and jerk weights times this at the goal (blended with the "
        "phase): with the velocity weights they set how quickly the last motions die out (the "
        "plan's velocity decays with a time constant of about sqrt(w_jerk / w_velocity) s)")
    slosh: float = Field(
        0.5, ge=0.0, description="on the slosh state (pendulum angles and rates) while "
        "transporting; each liquid's state is scaled by the default cup's slosh bound over its "
        "own (PathConstraints.slosh_weight_scale), so a fuller cup is damped harder")
    slosh_goal: float = Field(
        0.1, ge=0.0, description="on the slosh state at the goal (blended with the phase like "
        "the other *_goal weights, scaled per liquid like slosh): light, so the default cup's "
        "water is nearly free there (damping it keeps the arm moving after the tray has "
        "arrived) while a nearly full cup's is calmed before its bound leaves no room")
    arrival_velocity_time: float = Field(
        60.0, ge=0.0, description="1/s: on the nodes where the reference has arrived "
        "(Guidance.arrival), node k's velocity weights grow by arrival_velocity_time * t_k "
        "(t_k its time from now, s), as the stop's (StopConfig.time_weight): motion left late "
        "in the plan costs more than motion now, so the plan comes to rest at the goal instead "
        "of ringing about it (>= 0; 0: off)")
    arrival_pose_time: float = Field(
        30.0, ge=0.0, description="1/s: the same growth on the position, tilt and heading "
        "weights there, so the grown velocity weights do not keep the arm from levelling the "
        "tray (>= 0; 0: off)")
    hold_scale: float = Field(
        300.0, ge=1.0, le=1000.0, description="once the reference has arrived and the tray is "
        "within hold_radius_m, hold_tilt_deg and hold_yaw_deg of the goal (blended in from "
        "twice each; controller.nmpc.costs.hold_factor), every stage's velocity weights are at "
        "least this times their value (dimensionless, 1 to 1000; 1: off): the plan brings the "
        "robot to rest inside the loop's tolerances and creeps the rest of the way below the "
        "rest speed instead of pulling the last millimetres out above it. Very large values "
        "leave HPIPM's step inexact and the held tray drifts")
    hold_radius_m: PositiveFloat = Field(0.008, le=1.0, description="see hold_scale, m")
    hold_tilt_deg: PositiveFloat = Field(1.5, le=90.0, description="see hold_scale, deg")
    hold_yaw_deg: PositiveFloat = Field(1.5, le=180.0, description="see hold_scale, deg")
    hold_tolerance_fraction: float = Field(
        0.8, gt=0.0, le=1.0, description="each hold bound at most this fraction of the loop's "
        "reach tolerance (in (0, 1]; NmpcController.set_reach_tolerance: a goal judged at 5 mm "
        "is held within 4 mm, not 8), so the hold never engages outside the tolerance")
    terminal_scale: PositiveFloat = Field(
        3.0, description="terminal weights S = scale * stage weights Q (position, orientation)"
    )
    terminal_rest: PositiveFloat = Field(
        1.0, description="terminal weight on velocity/acceleration (ending at rest), s/m"
    )
    slack_l1: PositiveFloat = Field(
        200.0, description="exact L1 penalty of a soft-constraint violation (per unit slack) of "
        "the contact, water and arm rows (> 0); larger holds the rows more exactly and costs "
        "HPIPM more interior-point iterations"
    )
    slack_l1_obstacle: PositiveFloat = Field(
        500.0, description="the same for the obstacle rows (> 0): above their multipliers, so a "
        "feasible clearance holds exactly against the reference's pull; much larger slows the "
        "detours"
    )
    slack_l2: PositiveFloat = Field(5.0, description="small quadratic slack weight (strict QP)")


class SolverConfig(FiniteFrozenModel):
    """How the OCP is solved each control tick."""

    qp_solver: str = Field("hpipm", description="CasADi conic plugin: hpipm | osqp | qrqp")
    hpipm_backend: Literal["auto", "native", "casadi"] = Field(
        "auto",
        description="with qp_solver hpipm: 'native' builds and solves the QP in C on the AVX2 "
        "HPIPM/BLASFEO build (controller.nmpc.hpipm_native, ~3x faster); 'casadi' uses CasADi's "
        "hpipm plugin; 'auto' takes native where it is installed and this CPU runs it",
    )
    hpipm_mode: Literal["speed_abs", "speed", "balance", "robust"] = Field(
        "speed_abs", description="HPIPM's interior-point mode"
    )
    rti_phases: Literal["joint", "split"] = Field(
        "split",
        description="'joint': each tick linearises at the measured state and solves; 'split': "
        "the tick's preparation (guidance, parameters, the QP linearised at the predicted state) "
        "runs after the command is sent and the next tick only folds its measurement into the "
        "first stage and solves (controller.nmpc.prepared_tick)",
    )
    qp_max_iter: PositiveInt = Field(
        20,
        description="interior-point iterations per RTI QP at most (a cap: HPIPM usually stops "
        "at its tolerance, qp_mu_tol, before it)",
    )
    qp_mu_tol: PositiveFloat = Field(
        1e-5,
        description="HPIPM stops once the duality measure mu is below this (its res_m_max; "
        "HPIPM's default is 1e-8): looser is fewer iterations and a less exact RTI step",
    )
    qp_mu0: PositiveFloat = Field(
        100.0,
        description="HPIPM's initial duality measure (mu0; HPIPM's default is 10): the "
        "interior-point method's starting point, the constraints' slacks times multipliers "
        "(an hpipm_options mu0 overrides it)",
    )
    mask_redundant_rows: bool = Field(
        False,
        description="native HPIPM: leave out of each node's QP the path rows no step can make "
        "active (independent of the state and satisfied over the whole input box: an empty "
        "obstacle slot, one beyond the clearance cap); the QP's solution is the same",
    )
    hpipm_options: dict[str, float] = Field(
        default_factory=dict,
        description="further interior-point arguments of the native HPIPM driver, by HPIPM's "
        "names (d_ocp_qp_ipm_arg_set: mu0, warm_start, pred_corr, tol_stat, ...), over the "
        "mode's defaults",
    )

    @field_validator("hpipm_options")
    @classmethod
    def _known_hpipm_options(cls, v: dict[str, float]) -> dict[str, float]:
        unknown = sorted(set(v) - set(IPM_OPTIONS))
        if unknown:
            raise ValueError(f"unknown HPIPM option {unknown[0]!r}; known: "
                             f"{', '.join(sorted(IPM_OPTIONS))}")
        return v

    codegen: bool = Field(True, description="compile the stage functions to C (gcc) and cache")
    cache_dir: str | None = Field(
        None, description="where compiled code is cached; None: ~/.cache/sloshless/nmpc"
    )
    time_budget_ms: float | None = Field(
        50.0,
        ge=0.0,
        description="a tick whose solve takes longer (ms) falls back to the safe stop; None: off",
    )
    full_step_max: PositiveFloat = Field(
        0.25,
        description="largest change of any planned jerk, as a fraction of its limit, for which "
        "the RTI takes the full Gauss-Newton step; a larger step (a new goal far away: the "
        "linearisation at rest says nothing about the water and friction rows, which are "
        "quadratic in the tray's acceleration) is taken at ``damped_step``; undamped, the "
        "iteration can overshoot there and diverge (> 0, dimensionless)",
    )
    damped_step: float = Field(
        0.5, gt=0.0, le=1.0, description="step length of a step larger than full_step_max"
    )
    resync_velocity: PositiveFloat = Field(
        0.25, description="measured vs commanded velocity gap (m/s, rad/s) that resets the chain"
    )
    max_consecutive_failures: PositiveInt | None = Field(
        None,
        description="failed ticks in a row during which the last good plan is followed before "
        "the safe stop engages (>= 1); None: as long as that plan lasts (horizon_s - dt_s). "
        "The plan keeps the cup and water constraints over its whole horizon, so following it "
        "is the safer stop",
    )
    follow_max_slack: NonNegativeFloat = Field(
        3.0,
        description="the last plan is followed after a failed tick only where the largest slack "
        "its soft constraints needed is at most this (each row is scaled so that 1 is about its "
        "whole margin; the shipped scenarios' plans need at most 1.5, a diverged one 15); a plan "
        "that broke them more is no safe way on, and the safe stop brakes at once",
    )


class ObstacleAvoidanceConfig(FiniteFrozenModel):
    """Obstacle clearance (controller.robot_spheres, controller.nmpc.constraints group 3) and
    the base path around static obstacles (controller.nmpc.guidance)."""

    margin_m: float = Field(
        0.08, ge=0.0, le=1.0,
        description="clearance each covering sphere keeps from every obstacle, m")
    sharpness: PositiveFloat = Field(
        40.0, description="1/m of the smooth minimum over the spheres (one row per obstacle; "
        "it underestimates the true minimum by at most ln(n_spheres)/sharpness)")
    row_scale_m: PositiveFloat = Field(
        0.05, description="the clearance row is divided by this (m): one unit of slack, penalised "
        "like the other soft constraints, is this much intrusion")
    path_margin_m: float = Field(
        0.25, ge=0.0, le=2.0,
        description="extra clearance of the guidance's base path around static obstacles, m")
    payload_margin_m: float = Field(
        0.02, ge=0.0, le=0.5,
        description="clearance the arm's covering spheres keep from every object on the tray, m "
        "(the spheres of the links that move relative to the tray; a sphere closer than this "
        "at the robot's home keeps its home clearance less 1 cm)")
    payload_sharpness: PositiveFloat = Field(
        150.0, description="1/m of the smooth minimum of the payload's clearance rows (one row "
        "per object over the arm's spheres)")


class StopConfig(FiniteFrozenModel):
    """The stopping MPC (:mod:`controller.nmpc.stop`): the NMPC's own OCP and RTI solver with a
    stop objective in its stage parameters. Square roots of weights, as :class:`WeightsConfig`."""

    velocity: AxisVec = Field(
        _v8((4.0, 2.0), 1.0), min_length=3,
        description="on the generalized velocity at every node (s/m, s/rad), times "
        "(1 + time_weight t): the sum of squared speeds over the horizon, least when every axis "
        "brakes as hard as the constraints let it",
    )
    time_weight: float = Field(
        150.0, ge=0.0,
        description="1/s: node k's velocity weight grows by time_weight * t_k (t_k = k dt_s), "
        "so motion left late in the plan costs more than motion now (>= 0; 0: a flat "
        "quadratic, whose pull vanishes with the speed; larger is closer to minimum time)",
    )
    tilt: float = Field(
        0.0, ge=0.0, description="on the tray's tilt while braking; 0: free, it tilts against "
        "the deceleration as the constraints allow (a pull towards level keeps the arm moving "
        "after the base has stopped, and slows the stop)")
    tilt_terminal: float = Field(
        0.0, ge=0.0, description="on the tilt at the horizon's end; 0: the tray comes to rest "
        "as tilted as the contacts and the water allow (the landing levels it only beyond "
        "SafeStop.needs_leveling)")
    slosh: float = Field(
        0.0, ge=0.0, description="on the water's state (pendulum angles and rates); 0: the "
        "water is not damped actively (its bound holds at every node): damping it keeps the "
        "arm moving")
    rest_terminal: PositiveFloat = Field(
        10.0, description="on velocity and acceleration at the horizon's end, s/m"
    )
    reverse_tolerance: float = Field(
        0.02, ge=0.0,
        description="base v (m/s) and omega (rad/s) may plan this far past rest (the QP stays "
        "feasible however hard the axis is braking); the command itself never crosses rest",
    )
    rest_speed: PositiveFloat = Field(
        0.05, description="every axis below this (m/s, rad/s): the proportional braking lands "
        "the last of it (jerk-limited)"
    )
    slack_scale: PositiveFloat = Field(
        25.0, description="the soft constraints' penalties (weights.slack_l1, slack_l2) times "
        "this in the stop (> 0, dimensionless): against the velocity weights grown by "
        "time_weight, the transport's penalty alone would let the stop brake through the "
        "friction rows; larger keeps the payload from sliding more strictly and stops more "
        "slowly")
    mpc_time_s: PositiveFloat = Field(
        1.5, description="the stopping MPC's time at most, s (> 0); then the landing "
        "(proportional braking, levelling the tray where its tilt would not hold) brings what "
        "still moves to rest")
    dt_s: PositiveFloat = Field(
        0.05, le=1.0, description="the stop's shooting interval on the NMPC's N nodes, s "
        "(in (0, 1] s, uniform; its horizon is N dt_s, 1 s on the default 20 nodes; the "
        "transport's grid is NmpcConfig.grid). Fine enough to place the end of a stop that "
        "lasts a few tenths of a second")


def node_times(intervals: np.ndarray) -> np.ndarray:
    """The N+1 nodes' times from now (s, 0 first) of the N shooting ``intervals`` (s)."""
    return np.concatenate([[0.0], np.cumsum(np.asarray(intervals, float))])


#: The default shooting grid: (count, interval s) runs, fine first, coarse later (2.0 s).
DEFAULT_GRID: tuple[tuple[int, float], ...] = ((8, 0.05), (8, 0.1), (4, 0.2))


class NmpcConfig(FiniteFrozenModel):
    """The whole-body NMPC (seed section 3.0.1 extended with cup and water constraints).

    The shooting grid is ``grid`` (runs of equal intervals, fine first) or, where ``grid`` is
    None, ``horizon_s / dt_s`` intervals of ``dt_s``. A config that sets ``horizon_s`` or
    ``dt_s`` without ``grid`` gets the uniform grid on its numbers; one that sets ``grid``
    without them gets them from the grid (its total and its first interval).
    """

    horizon_s: PositiveFloat = Field(2.0, le=10.0, description="prediction horizon, s")
    dt_s: PositiveFloat = Field(
        0.05, le=1.0, description="shooting interval, s (with a grid: its first interval)")
    grid: tuple[tuple[PositiveInt, PositiveFloat], ...] | None = Field(
        DEFAULT_GRID,
        description="shooting intervals as (count, interval s) runs in order; None: uniform "
        "dt_s. A fine start plans the next moves at a fine step (the settle at a goal), a "
        "coarse end sees far at the same number of nodes (the solve time grows with them)",
    )
    substeps: PositiveInt = Field(
        4, le=32, description="RK4 substeps per interval for the base pose and the water"
    )
    control_period_s: PositiveFloat = Field(0.01, description="control tick, s (100 Hz)")
    latency_s: float = Field(
        0.0, ge=0.0, le=0.5,
        description="the loop's known latency (age of the measured state + delay of the "
        "command), s: the measured pose and joints are predicted forward by it with the "
        "velocities this controller commanded over that time (0: none)")
    limits: LimitsConfig = Field(default_factory=LimitsConfig)
    margins: MarginsConfig = MarginsConfig()
    robust: RobustConfig = RobustConfig()
    weights: WeightsConfig = WeightsConfig()
    solver: SolverConfig = SolverConfig()
    guidance: GuidanceConfig = GuidanceConfig()
    obstacles: ObstacleAvoidanceConfig = ObstacleAvoidanceConfig()
    stop: StopConfig = StopConfig()

    @model_validator(mode="before")
    @classmethod
    def _grid_defaults(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        if "grid" not in data and ("horizon_s" in data or "dt_s" in data):
            return {**data, "grid": None}
        grid = data.get("grid")
        if grid and "horizon_s" not in data and "dt_s" not in data:
            try:
                runs = [(int(n), float(h)) for n, h in grid]
            except (TypeError, ValueError):
                return data  # the field's own validation names what is wrong
            return {**data, "horizon_s": sum(n * h for n, h in runs), "dt_s": runs[0][1]}
        return data

    def for_robot(self, description: RobotDescription) -> NmpcConfig:
        """This config sized for a robot: every per-axis vector with one entry per base input
        (:class:`~controller.base_motion.BaseMotion`) and arm joint. Limits the config does not
        set are the robot file's; weights it does not set give each base input the default
        robot's entry for its axis (linear or angular) and every joint the default's (uniform)
        arm weight; the guidance's turn (rate, acceleration and jerk) and the shoulder's turn
        rate it does not set are the default's scaled by the robot's angular base limits and
        first joint's rate limit over the default robot's (:func:`_guidance_for_robot`). A tray
        box (``limits.workspace_lower``, ``workspace_upper``) it does not set is the robot's
        (:func:`controller.tray_workspace.tray_workspace`).

        Raises:
            ValueError: a vector the config sets with the wrong length (names the field).
        """
        axes = description.base_motion.axes
        n_base = len(axes)
        n = n_base + description.n_arm

        def sized(model: FiniteFrozenModel, name: str, where: str, own: dict[str, AxisVec]
                  ) -> AxisVec | None:
            values = tuple(getattr(model, name))
            if name in model.model_fields_set:
                if len(values) != n:
                    raise ValueError(
                        f"{where}.{name}: {len(values)} values, the robot has {n_base} base "
                        f"inputs and {description.n_arm} arm joints ({n})")
                return None
            if name in own:
                return own[name] if own[name] != values else None
            if len(values) == n and axes == _DEFAULT_AXES:
                return None
            # the default robot's (linear, angular) base entries, its first arm joint's for all
            default = {"linear": values[0], "angular": values[1]}
            return (*(default[a] for a in axes), *(values[_N_BASE],) * description.n_arm)

        def resized(model: FiniteFrozenModel, names: tuple[str, ...], where: str,
                    own: dict[str, AxisVec]) -> FiniteFrozenModel:
            update = {k: v for k in names if (v := sized(model, k, where, own)) is not None}
            return model.model_copy(update=update) if update else model

        vectors = ("velocity", "acceleration", "jerk")
        limits = resized(self.limits, vectors, "limits", _robot_limits(description))
        box = tray_workspace(description)
        corners = {k: v for k, v in (("workspace_lower", box.lower), ("workspace_upper", box.upper))
                   if k not in self.limits.model_fields_set and getattr(limits, k) != v}
        update = {
            "limits": limits.model_copy(update=corners) if corners else limits,
            "weights": resized(self.weights, vectors, "weights", {}),
            "stop": resized(self.stop, ("velocity",), "stop", {}),
            "guidance": _guidance_for_robot(self.guidance, description),
        }
        if all(update[k] is getattr(self, k) for k in update):
            return self
        return self.model_copy(update=update)

    @model_validator(mode="after")
    def _grid(self) -> NmpcConfig:
        if self.grid is not None:
            if not self.grid:
                raise ValueError("grid must hold at least one (count, interval) run")
            total = sum(n * h for n, h in self.grid)
            if abs(total - self.horizon_s) > 1e-6:
                raise ValueError(f"grid: its intervals sum to {total:g} s, horizon_s is "
                                 f"{self.horizon_s:g} s")
            if abs(self.grid[0][1] - self.dt_s) > 1e-9:
                raise ValueError(f"grid: its first interval is {self.grid[0][1]:g} s, dt_s is "
                                 f"{self.dt_s:g} s")
            if sum(n for n, _ in self.grid) < 2:
                raise ValueError("grid must hold at least 2 intervals")
            if self.control_period_s > min(h for _, h in self.grid):
                raise ValueError("control_period_s must not exceed the grid's intervals")
            return self
        n = self.horizon_s / self.dt_s
        if abs(n - round(n)) > 1e-6 or round(n) < 2:
            raise ValueError("horizon_s must be an integer multiple (>= 2) of dt_s")
        if self.control_period_s > self.dt_s:
            raise ValueError("control_period_s must not exceed dt_s")
        return self

    @property
    def horizon_steps(self) -> int:
        """Number of shooting intervals N."""
        if self.grid is not None:
            return sum(n for n, _ in self.grid)
        return int(round(self.horizon_s / self.dt_s))

    @property
    def intervals_s(self) -> np.ndarray:
        """The N shooting intervals, s."""
        if self.grid is not None:
            return np.concatenate([np.full(n, h) for n, h in self.grid])
        return np.full(self.horizon_steps, self.dt_s)

    @property
    def node_times_s(self) -> np.ndarray:
        """The N+1 nodes' times from now, s (0 first)."""
        return node_times(self.intervals_s)


__all__ = [
    "GuidanceConfig", "LimitsConfig", "MarginsConfig", "NmpcConfig", "ObstacleAvoidanceConfig",
    "RobustConfig", "SolverConfig", "StopConfig", "WeightsConfig", "node_times",
]
