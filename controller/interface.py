"""What every controller takes and returns, and what every robot bridge reports.

All controllers map (state, goal) to commands at the control rate: the base's velocity (``v``,
``omega``, and ``vy`` for an omni base) and one velocity per arm joint (root to tip), what a
velocity-controlled base and arm accept (the default robot: a Jackal and a Jaco2). The base's
velocity inputs are its kind's (:mod:`controller.base_motion`). Units: m, rad, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from sloshless.controller.angles import wrap_angle
from sloshless.controller.base_motion import BaseMotion


@dataclass(frozen=True)
class GoalTolerance:
    """When the tray counts as at a goal (the loop's :class:`sims.loop.ReachCriteria`, as the
    controllers see it: :meth:`NmpcController.set_reach_tolerance`, the time-optimal reference).

    Attributes:
        position_m: tray origin to the goal, m.
        yaw_deg: tray heading error, deg.
        level_deg: tray tilt from level, deg.
    """

    position_m: float = 0.01
    yaw_deg: float = 2.0
    level_deg: float = 2.0

    def scaled(self, factor: float) -> GoalTolerance:
        """Every tolerance times ``factor``."""
        return GoalTolerance(self.position_m * factor, self.yaw_deg * factor,
                             self.level_deg * factor)


@dataclass
class RobotState:
    """The robot's measured state.

    Attributes:
        t: time, s.
        base_pose: ``(x, y, yaw)`` of ``base_link`` in the world, m, m, rad.
        base_twist: the base's velocity inputs (:class:`~controller.base_motion.BaseMotion`):
            ``(v, omega)`` of a diff-drive base, forward speed (m/s) and yaw rate (rad/s);
            ``(vx, vy, omega)`` of an omni one (m/s in ``base_link`` axes, rad/s); none of a
            fixed one.
        q: the arm's joint angles, rad, root to tip (the URDF's joint coordinates).
        dq: the arm's joint rates, rad/s, root to tip.
    """

    t: float
    base_pose: np.ndarray
    base_twist: np.ndarray
    q: np.ndarray
    dq: np.ndarray


@dataclass
class Command:
    """A velocity command, held until the next one.

    Attributes:
        v: base forward speed, m/s (``base_link`` x).
        omega: base yaw rate, rad/s.
        dq: the arm's joint rates, rad/s, root to tip.
        vy: base sideways speed, m/s (``base_link`` y; an omni base's, else 0).
    """

    v: float
    omega: float
    dq: np.ndarray
    vy: float = 0.0

    @classmethod
    def of_inputs(cls, base: BaseMotion, nu_base, dq) -> Command:
        """The command of a ``base``'s velocity inputs ``nu_base`` and joint rates ``dq``."""
        v, vy, omega = base.to_command(nu_base)
        return cls(v, omega, np.asarray(dq, float), vy)

    def base_inputs(self, base: BaseMotion) -> list[float]:
        """This command's velocity inputs of a ``base`` (what its ``base_twist`` reads)."""
        return base.of_command(self.v, self.vy, self.omega)

    @classmethod
    def zero(cls, n_arm: int | None = None) -> Command:
        """Standing still: no base motion, ``n_arm`` joint rates of zero (default: the default
        robot's arm)."""
        if n_arm is None:
            from sloshless.controller.robot_description import default_robot_description

            n_arm = default_robot_description().n_arm
        return cls(0.0, 0.0, np.zeros(n_arm))

    def is_finite(self) -> bool:
        return bool(np.all(np.isfinite([self.v, self.omega, self.vy,
                                        *np.asarray(self.dq).ravel()])))


@dataclass(frozen=True)
class Goal:
    """A goal for the tray frame: its origin in the world (m), tray level, heading ``yaw`` (rad).

    Attributes:
        position: ``(x, y, z)`` of the tray frame origin in the world, m.
        yaw: rotation of the tray frame about world z, rad.
    """

    position: tuple[float, float, float]
    yaw: float = 0.0

    def errors(self, p_world_tray: np.ndarray, tray_yaw: float) -> tuple[float, float]:
        """``(position error m, heading error deg)`` of a tray at ``p_world_tray`` (world, m)
        heading ``tray_yaw`` (rad) against this goal: the loop's reach check
        (:class:`sims.loop.GoalSupervisor`) and the NMPC's hold at the goal use this one."""
        pos_err = float(np.linalg.norm(np.asarray(p_world_tray, float)
                                       - np.asarray(self.position, float)))
        return pos_err, abs(math.degrees(wrap_angle(float(tray_yaw) - float(self.yaw))))


@dataclass
class ControllerInfo:
    """What a controller reports after a step.

    Attributes:
        status: ``ok``, ``fallback`` (safe stop engaged), ``idle`` (no goal) or ``failed``.
        solve_ms: time spent computing the last command, ms.
        message: human-readable detail (e.g. why it fell back).
        predicted_tray_path: (N, 3) predicted tray positions in the world, m, or empty.
    """

    status: str = "idle"
    solve_ms: float = 0.0
    message: str = ""
    predicted_tray_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


class Controller(Protocol):
    """A controller of the whole robot. Constructed as ``Cls(robot, cup, config=None)``.

    A controller that places the tray but does not control its yaw sets a class attribute
    ``controls_yaw = False`` (absent: True); the runner then judges its goals on position. One
    with something to add to a finished goal's message has ``goal_note() -> str`` (a
    trajectory's tracker: how closely it followed the plan).
    """

    name: str

    def set_goal(self, goal: Goal | None, state: RobotState) -> None:
        """Start tracking ``goal`` from ``state`` (``None``: hold still)."""

    def step(self, state: RobotState) -> Command:
        """The command for the next control period. Never raises for a bad solve: falls back."""

    @property
    def info(self) -> ControllerInfo:
        """Status of the last step."""
