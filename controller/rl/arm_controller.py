"""What the arm-only policy controllers (``rl``, ``rl-water``) share: the base stands still, goals
are tray positions in the world taken to the arm base frame with the base where it stands, and
the controller never raises from the loop or drives blind.

A subclass loads its policy and sets ``self.workspace`` (:class:`controller.rl.workspace.
Workspace`) in its ``__init__`` after calling this one's, and writes :meth:`_start` (a goal's
start) and :meth:`_step` (one control period). This class gives the protocol around them:

- :meth:`set_goal`: ``None`` holds still; a goal the arm cannot reach with the tray level and
  the base still is refused (:class:`controller.rl.errors.GoalOutOfReachError`, nothing
  changes);
- :meth:`step`: no goal, stand still; an exception in :meth:`_step`, stop with status
  ``failed`` and its message;
- :meth:`_base_moved`: a base that moved under the arm since the goal was set (status
  ``fallback``, the arm stops).

Units: m, rad, s; world frame (z up).
"""

from __future__ import annotations

import time
from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel

from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Command, ControllerInfo, Goal, RobotState
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.payload import Payload, as_payload

#: How far the base may drift from where it stood when the goal was set, m.
BASE_MOVED_M = 0.02


class ArmPolicyController:
    """The protocol of an arm-only policy controller (module docstring).

    Args:
        robot: the robot's kinematics.
        payload: the objects on the tray (a :class:`CupConfig` is a one-cup payload).
        config: the subclass's :attr:`config_class` or its dict (``reach_tolerance``, m: the
            largest gap between a goal and the reachable set accepted).
    """

    name: ClassVar[str]
    #: The policy places the tray origin; the goal's yaw is not controlled.
    controls_yaw: ClassVar[bool] = False
    #: The settings model (it has ``reach_tolerance``).
    config_class: ClassVar[type[BaseModel]]

    def __init__(self, robot: RobotModel, payload: Payload | CupConfig,
                 config: Any | None = None) -> None:
        if isinstance(config, self.config_class):
            self.config = config
        else:
            self.config = self.config_class.model_validate(config or {})
        self.robot = robot
        self.payload = as_payload(payload)
        self._info = ControllerInfo(status="idle", message="no goal")
        self._goal: Goal | None = None
        self._dq = np.zeros(robot.n_arm)
        self._t_next = -np.inf
        self._t_last: float | None = None

    # ------------------------------------------------------------------ frames
    def goal_in_arm_base(self, goal: Goal, base_pose: np.ndarray) -> np.ndarray:
        """The goal's tray position in the arm base frame with the base at ``base_pose``, m."""
        return self.workspace.goal_in_arm_base(goal.position, base_pose)

    # ------------------------------------------------------------------ protocol
    def set_goal(self, goal: Goal | None, state: RobotState) -> None:
        """Carry the tray to ``goal`` (tray origin, world) from ``state``; ``None`` holds still.

        Raises:
            GoalOutOfReachError: the arm alone cannot put the tray there level (nothing changes).
        """
        if goal is None:
            self._goal = None
            self._info = ControllerInfo(status="idle", message="no goal")
            return
        p_ab = self.workspace.arm_goal(goal.position, state.base_pose,
                                       self.config.reach_tolerance, self.name)
        self._goal = goal
        self._p_goal = p_ab
        self._base_pose = np.asarray(state.base_pose, dtype=float).copy()
        self._dq = np.asarray(state.dq, dtype=float).copy()
        self._t_next = -np.inf
        self._t_last = None
        self._start(state)
        self._info = ControllerInfo(status="ok", message="goal set")

    def step(self, state: RobotState) -> Command:
        """Joint-rate command for the next control period; the base is commanded still."""
        if self._goal is None:
            self._info = ControllerInfo(status="idle", message="no goal")
            return self._command()
        t0 = time.perf_counter()
        try:
            return self._step(state, t0)
        except Exception as exc:  # never raise from the loop: stop and say why
            self._halt()
            self._info = ControllerInfo(status="failed", message=f"{type(exc).__name__}: {exc}",
                                        solve_ms=1e3 * (time.perf_counter() - t0))
            return self._command()

    @property
    def info(self) -> ControllerInfo:
        """Status of the last step."""
        return self._info

    # ------------------------------------------------------------------ for subclasses
    def _start(self, state: RobotState) -> None:
        """A goal starts from ``state`` (after the shared state is set)."""

    def _step(self, state: RobotState, t0: float) -> Command:
        """One control period with a goal (``t0``: its start, ``time.perf_counter``)."""
        raise NotImplementedError

    def _halt(self) -> None:
        """The arm's motion state zeroed (it stops)."""
        self._dq = np.zeros(self.robot.n_arm)

    def _command(self, dq: np.ndarray | None = None) -> Command:
        """The base still, the joints at ``dq`` (rad/s; None: still)."""
        return Command.zero(self.robot.n_arm) if dq is None else \
            Command(0.0, 0.0, np.asarray(dq, dtype=float).copy())

    def _refuse(self, message: str) -> Command:
        """Stop with status ``fallback`` and ``message``."""
        self._halt()
        self._info = ControllerInfo(status="fallback", message=message)
        return self._command()

    def _base_moved(self, state: RobotState) -> Command | None:
        """The refusal when the base has moved more than :data:`BASE_MOVED_M` since the goal
        was set, else None."""
        moved = float(np.linalg.norm(np.asarray(state.base_pose)[:2] - self._base_pose[:2]))
        if moved <= BASE_MOVED_M:
            return None
        return self._refuse(f"base moved {moved:.3f} m since the goal was set; the {self.name} "
                            "controller needs the base still (set the goal again)")

    def _period(self, state: RobotState) -> float:
        """The time since the last step (s; 0.01 at the first, clipped to 1 to 50 ms)."""
        h = 0.01 if self._t_last is None else float(np.clip(state.t - self._t_last, 1e-3, 0.05))
        self._t_last = float(state.t)
        return h
