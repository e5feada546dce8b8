"""The guidance's configuration: the moving reference the NMPC tracks toward goals beyond its
horizon (turn, drive, turn), its speed, acceleration and jerk limits, the placement of the base and
the arm's turn; a section of :class:`controller.nmpc.config.NmpcConfig`."""

from __future__ import annotations

from math import radians

from pydantic import Field, PositiveFloat, model_validator

from sloshless.controller.validation import FiniteFrozenModel


class GuidanceConfig(FiniteFrozenModel):
    """The moving reference for goals beyond the horizon (turn, drive, turn)."""

    speed: PositiveFloat = Field(1.9, description="cruise speed of the base reference, m/s")
    acceleration: PositiveFloat = Field(
        2.8, description="base reference acceleration (peak), m/s^2")
    turn_rate: PositiveFloat = Field(3.0, description="turn-in-place rate, rad/s")
    turn_acceleration: PositiveFloat = Field(6.0, description="rad/s^2")
    jerk: PositiveFloat | None = Field(
        20.0, description="base reference jerk, m/s^3: jerk-limited ramps (constant "
        "acceleration between, the time-optimal ramp within speed, acceleration and jerk); "
        "None: raised-cosine ramps (mean acceleration 2/pi of the peak)")
    turn_jerk: PositiveFloat | None = Field(60.0, description="rad/s^3, as jerk, for the turns")
    lateral_acceleration: PositiveFloat = Field(
        4.0,
        description="the tray's lateral acceleration through a detour's corners (the base's "
        "v^2 kappa plus the tray's centripetal acceleration about the base), m/s^2: sets the "
        "speed of each corner (controller.nmpc.smooth_path); the NMPC's contact and water "
        "rows hold the tray's real limit, so this only shapes the reference (> 0)",
    )
    overlap: float = Field(
        0.8,
        ge=0.0,
        description="s by which the drive starts before the first turn ends (and the last turn "
        "before the drive ends), at most overlap_fraction of the shorter segment; > 0 turns "
        "those stretches into arcs (the path stays nonholonomic and still ends on the "
        "placement)",
    )
    overlap_fraction: float = Field(
        1.0, ge=0.0, le=1.0, description="the most of the shorter segment an overlap takes "
        "(fraction, 0 to 1): 1 lets a turn run wholly while the base drives, 0.5 overlaps at "
        "most half of it, 0 none",
    )
    reverse: bool = Field(
        True, description="the base path may drive in reverse where that is quicker (a goal "
        "behind the base whose placement faces away from the way there); False: forward only")
    liquid_scaling: bool = Field(
        True, description="the reference's accelerations (acceleration, "
        "lateral_acceleration, turn_acceleration) times the fullest liquid's slosh bound over "
        "the default cup's (tan of each, at most 1: PathConstraints.liquid_bound_ratio) to "
        "liquid_scaling_power, so a nearly full cup gets a reference it can follow (a bound "
        "ratio of 0.5 gives 2.8 x 0.5^0.65 = 1.78 m/s^2); False: the same reference for every "
        "payload")
    liquid_scaling_power: float = Field(
        0.65, gt=0.0, le=1.0, description="liquid_scaling's factor is the bound ratio to this "
        "power (dimensionless, in (0, 1]; 1: the ratio itself, smaller scales less): the NMPC "
        "tilts the tray against the water's slosh, so a fuller cup can follow a reference "
        "above its bound ratio")
    shoulder_turn: float = Field(
        0.8, ge=0.0, le=1.5, description="rad: the arm's first joint alone may turn the tray by "
        "up to this much of a goal's heading change (the placement then faces less far round, "
        "the base turns less) where that makes the base path quicker (Guidance._turn_arm, "
        "arm_turn.ShoulderCircle); 0: not the shoulder alone")
    shoulder_rate: PositiveFloat = Field(
        0.6, description="rad/s: the peak joint-1 rate the shoulder turn asks for (blended in "
        "along the path's raised cosine; the default robot's limit is 0.63 rad/s, the NMPC "
        "needs the rest for the tray's own motion; another arm's is scaled by its joint-1 rate "
        "limit, NmpcConfig.for_robot)")
    arm_turn: float = Field(
        1.4, ge=0.0, le=1.6, description="rad: the whole arm may turn the tray by up to this "
        "much, level at its nominal height, every joint moving (arm_turn.ArmTurn: joints 1 and "
        "5 share the turn, about 1.4 times as fast as joint 1 alone), where that makes the base "
        "path quicker; fewer where its postures leave the workspace or lose manipulability "
        "(from the home posture: -1.3 to 1.4 rad); 0 to 1.6 rad, 0: not the whole arm")
    arm_turn_rate: float = Field(
        1.0, gt=0.0, le=1.0, description="fraction of the joints' rate limits the whole arm's "
        "turn asks for at the blend's peak (in (0, 1])")
    direct_radius: PositiveFloat = Field(
        0.25, description="placement within this distance (m) of the base: no base path"
    )
    direct_yaw: PositiveFloat = Field(
        radians(30), description="and within this heading change (rad): no base path"
    )
    lag_start: PositiveFloat = Field(
        0.15, description="tray tracking error (m) above which the reference slows down"
    )
    lag_stop: PositiveFloat = Field(
        0.45, description="tray tracking error (m) at which the reference waits"
    )
    settle_time: PositiveFloat = Field(
        1.5, description="s before the end of the path at which the goal weights take over"
    )
    arrive_time: PositiveFloat = Field(
        0.15, description="s before the end of the path over which the reference counts as "
        "arrived (Guidance.arrival: 0 before, rising to 1 at the end; the arrival weights, "
        "WeightsConfig.arrival_velocity_time, act there)")
    lateral_reach: float = Field(
        0.15, ge=0.0, description="lateral goal offset (m) the arm takes up instead of turning"
    )
    near_goal: PositiveFloat = Field(
        0.05, description="a direct goal (no base path): tray this close (m), goal weights")
    far_goal: PositiveFloat = Field(
        0.30, description="a direct goal: tray this far (m), transport weights; between "
        "near_goal and far_goal they blend (a goal with a base path phases its weights by the "
        "reference clock instead, settle_time)")

    def for_liquid(self, bound_ratio: float) -> GuidanceConfig:
        """The settings for a payload whose fullest liquid's slosh bound is ``bound_ratio``
        (in (0, 1]) of the default cup's: scaled by ``bound_ratio ** liquid_scaling_power``
        with ``liquid_scaling``, else these."""
        return self.scaled(bound_ratio ** self.liquid_scaling_power) if self.liquid_scaling \
            else self

    def scaled(self, factor: float) -> GuidanceConfig:
        """This configuration with its accelerations (linear, lateral, turn) times ``factor``
        (in (0, 1]; 1: itself)."""
        if not 0.0 < factor <= 1.0:
            raise ValueError(f"factor must be in (0, 1], got {factor}")
        if factor == 1.0:
            return self
        return self.model_copy(update={
            "acceleration": self.acceleration * factor,
            "lateral_acceleration": self.lateral_acceleration * factor,
            "turn_acceleration": self.turn_acceleration * factor,
        })

    @model_validator(mode="after")
    def _order(self) -> GuidanceConfig:
        if self.lag_start >= self.lag_stop:
            raise ValueError("lag_start must be below lag_stop")
        if self.near_goal >= self.far_goal:
            raise ValueError("near_goal must be below far_goal")
        return self
