"""Settings of the arm-reaching RL task, shared by the environments, the trainer and the controller.

Frames: goals and the achieved goal are positions of the ``tray`` frame origin in the arm base
frame ``j2n6s300_link_base`` (m; z up, since the arm is mounted level on the base). Angles in rad
except fields named ``*_deg``. Times in s.
"""

from __future__ import annotations

from math import radians
from typing import Literal

import numpy as np
from pydantic import Field, PositiveFloat, PositiveInt, model_validator

from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.validation import FrozenModel

Vec6 = tuple[float, float, float, float, float, float]

#: Hardware position limits of joints 2 and 3, rad (the others are continuous).
_REVOLUTE_LIMITS: dict[int, tuple[float, float]] = {
    1: (radians(47.0), radians(313.0)),
    2: (radians(19.0), radians(341.0)),
}


class WorkspaceConfig(FrozenModel):
    """The carrying-posture region: where the arm may be and where goals come from.

    The joint box is ``HOME_Q ± span_deg`` clipped to the hardware limits; the arm is kept inside
    it, position-mode actions span it, and goals and random starts are configurations inside it
    whose tray is roughly level and above the base.
    """

    span_deg: Vec6 = Field(
        (90.0, 40.0, 60.0, 60.0, 60.0, 60.0),
        description="half-width of the joint box around HOME_Q per joint, deg",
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
        if any(s <= 0.0 or s > 180.0 for s in self.span_deg):
            raise ValueError("span_deg: every half-width must be in (0, 180] deg")
        return self

    def joint_box(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` joint bounds, rad (Kinova physical angles, not wrapped)."""
        home = np.asarray(kin.HOME_Q, dtype=float)
        span = np.radians(np.asarray(self.span_deg, dtype=float))
        lower, upper = home - span, home + span
        for i, (lo, hi) in _REVOLUTE_LIMITS.items():
            lower[i], upper[i] = max(lower[i], lo), min(upper[i], hi)
        return lower, upper


class ServoConfig(FrozenModel):
    """How joint commands turn into joint motion (the Jaco2's velocity-controlled joints)."""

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

    def velocity_limits(self) -> np.ndarray:
        """Per-joint rate limits, rad/s."""
        return self.velocity_scale * np.asarray(kin.VELOCITY_LIMITS, dtype=float)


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
        "random", description="initial posture: HOME_Q or a random workspace posture"
    )
    workspace: WorkspaceConfig = WorkspaceConfig()
    servo: ServoConfig = ServoConfig()

    @property
    def episode_seconds(self) -> float:
        """Simulated length of a full episode, s."""
        return self.max_steps * self.dt
