"""Settings of the arm-reaching RL task, shared by the environments, the trainer and the controller.

Frames: goals and the achieved goal are positions of the ``tray`` frame origin in the arm base
frame (the robot file's ``arm.root_link``; m, z up, since the arm is mounted level on the base).
Angles in rad except fields named ``*_deg``. Times in s. Every joint count, limit and posture
comes from the robot (:class:`controller.kinematics.RobotModel`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np
from pydantic import Field, PositiveFloat, PositiveInt, model_validator

from sloshless.controller.validation import FrozenModel

if TYPE_CHECKING:
    from sloshless.controller.kinematics import RobotModel

#: The joint box's default half-widths, deg: the arm's turn about its root (the first joint),
#: the shoulder that lifts it (the second, narrower: it moves the tray most), every other joint.
DEFAULT_SPANS_DEG = (90.0, 40.0, 60.0)


def default_spans_deg(n_arm: int) -> tuple[float, ...]:
    """:data:`DEFAULT_SPANS_DEG` for an arm of ``n_arm`` joints, root to tip."""
    first, second, rest = DEFAULT_SPANS_DEG
    return ((first, second) + (rest,) * max(n_arm - 2, 0))[:n_arm]


class WorkspaceConfig(FrozenModel):
    """The carrying-posture region: where the arm may be and where goals come from.

    The joint box is the robot's home ``± span_deg`` clipped to the joints' position limits (its
    URDF's; continuous joints have none); the arm is kept inside it, position-mode actions span
    it, and goals and random starts are configurations inside it whose tray is roughly level and
    above the base.
    """

    span_deg: tuple[float, ...] | None = Field(
        None,
        description="half-width of the joint box around the robot's home per joint, root to tip, "
        "deg; None: 90 for the first joint, 40 for the second, 60 for every other",
    )
    max_tilt_deg: float = Field(
        15.0, gt=0.0, le=90.0, description="largest tray tilt from level of a goal posture, deg"
    )
    min_height: float = Field(
        0.10, description="lowest tray height above the arm base frame origin, m"
    )
    min_radius: float = Field(
        0.30, ge=0.0, description="smallest horizontal distance of the tray from the arm's axis, m"
    )

    @model_validator(mode="after")
    def _spans_positive(self) -> WorkspaceConfig:
        if self.span_deg is not None and (
                not self.span_deg or any(s <= 0.0 or s > 180.0 for s in self.span_deg)):
            raise ValueError("span_deg: every half-width must be in (0, 180] deg")
        return self

    def spans_deg(self, n_arm: int) -> tuple[float, ...]:
        """The half-widths of an arm of ``n_arm`` joints, deg.

        Raises:
            ValueError: ``span_deg`` given with another number of joints.
        """
        if self.span_deg is None:
            return default_spans_deg(n_arm)
        if len(self.span_deg) != n_arm:
            raise ValueError(f"workspace.span_deg: {len(self.span_deg)} half-widths for an arm "
                             f"of {n_arm} joints")
        return self.span_deg

    def joint_box(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` joint bounds of ``robot``, rad (its joint angles, not wrapped).

        Raises:
            ValueError: ``span_deg`` of another number of joints than the robot's arm.
        """
        home = np.asarray(robot.home, dtype=float)
        span = np.radians(np.asarray(self.spans_deg(robot.n_arm), dtype=float))
        return np.maximum(home - span, robot.lower), np.minimum(home + span, robot.upper)


class ServoConfig(FrozenModel):
    """How joint commands turn into joint motion (velocity-controlled joints)."""

    kp: PositiveFloat = Field(10.0, description="position-mode gain from angle error to rate, 1/s")
    acceleration_limit: PositiveFloat = Field(
        3.0, description="joint acceleration limit applied to every command, rad/s^2"
    )
    velocity_scale: float = Field(
        1.0, gt=0.0, le=1.0, description="fraction of the URDF velocity limits used"
    )
    jerk_limit: PositiveFloat | None = Field(
        None, description="joint jerk limit of the acceleration servo (water task), rad/s^3; "
        "None: the robot's")

    def velocity_limits(self, robot: RobotModel) -> np.ndarray:
        """Per-joint rate limits of ``robot``, rad/s (its URDF's, scaled)."""
        return self.velocity_scale * np.asarray(robot.velocity_limits, dtype=float)


class ReachTaskConfig(FrozenModel):
    """The reaching task: step length, actions, rewards, goals, episode end.

    One step lasts ``dt`` s (default 0.15625 s, so the seed's 128-step episode is 20 s); within it
    the joint servo runs ``substeps`` times (default 16, about the service's 100 Hz control rate).
    """

    action_mode: Literal["position", "velocity"] = Field(
        "velocity",
        description="velocity: actions scale the joint velocity limits (default); position (the "
        "seed's): actions in [-1, 1] map linearly to joint targets across the joint box",
    )
    reward_type: Literal["sparse", "continuous"] = Field(
        "sparse", description="sparse: -1 unless within distance_threshold, else 0; "
        "continuous: minus the distance in m"
    )
    distance_threshold: PositiveFloat = Field(0.02, description="success radius, m")
    tilt_weight: float = Field(
        0.0, ge=0.0, description="reward penalty per rad of tilt error (cup variant), 1/rad"
    )
    tilt_source: Literal["tray", "water"] = Field(
        "tray",
        description="what the goals' tilt slot holds: tray: the tray's tilt (reach env) or the "
        "cup's (cup env) from vertical; water: the water's slosh angle relative to the cup axis "
        "(reach env: the slosh model driven by the tray's motion; cup env: the twin's water)",
    )
    dt: PositiveFloat = Field(0.15625, le=1.0, description="length of one step, s")
    substeps: PositiveInt = Field(16, le=1000, description="servo updates per step")
    max_steps: PositiveInt = Field(128, description="steps per episode (truncation)")
    terminate_on_success: bool = Field(
        False, description="end the episode at the first step within the threshold"
    )
    start: Literal["home", "random"] = Field(
        "random", description="initial posture: the robot's home or a random workspace posture"
    )
    workspace: WorkspaceConfig = WorkspaceConfig()
    servo: ServoConfig = ServoConfig()

    @property
    def episode_seconds(self) -> float:
        """Simulated length of a full episode, s."""
        return self.max_steps * self.dt
