"""The ``rl-water`` controller: the water policy carrying the cup with the arm, base still.

The policy (:class:`controller.rl.water_policy.MlpPolicy`, a network distilled by DAgger) decides
every ``task.dt`` (0.02 s) of state time, as in training; between decisions the controller runs
the same jerk-limited acceleration servo (:class:`controller.rl.servo.AccelerationServo`) at the
control rate, and sends its joint rates. The base is commanded still.

The policy sees the water as the service does: a :class:`controller.water_drive.WaterDrive` of
the first liquid on the tray, driven by the measured arm motion through the kinematics (the
estimate the service shows for a real robot).

It refuses what it was not trained for, and says so (it never drives blind):

- goals the arm cannot reach with the tray level and the base still
  (:class:`controller.rl.errors.GoalOutOfReachError`, nothing changes);
- a base that moves under it (status ``fallback``, the arm stops);
- an arm posture outside the task's joint box (status ``fallback``, the arm stops).

Goals are tray positions in the world (converted to the arm base frame with the base where it
stands); the goal's yaw is not controlled. Inference is numpy (no torch at run time).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PositiveFloat

from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Command, ControllerInfo, RobotState
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.controller.payload import Payload
from sloshless.controller.rl.arm_controller import ArmPolicyController
from sloshless.controller.rl.level_ik import LevelIk
from sloshless.controller.rl.servo import AccelerationServo
from sloshless.controller.rl.trained_robot import check_trained_robot
from sloshless.controller.rl.water_policy import MlpPolicy, shipped_water_policy_path
from sloshless.controller.rl.water_task import water_observation
from sloshless.controller.rl.workspace import Workspace
from sloshless.controller.slosh import SloshParams
from sloshless.controller.water_drive import WaterDrive


class WaterRlConfig(BaseModel):
    """Settings of the ``rl-water`` controller."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    policy_path: str | None = Field(None, description="water policy .npz; None: the shipped one")
    reach_tolerance: PositiveFloat = Field(
        0.005, description="largest gap between a goal and the reachable set accepted, m")
    box_tolerance: PositiveFloat = Field(
        0.05, description="how far outside the task's joint box the arm may be, rad")


class WaterRlController(ArmPolicyController):
    """The water policy as a controller (see the module).

    Args:
        robot: the robot's kinematics.
        payload: the objects on the tray; the first liquid's water is estimated for the policy
            (a payload without one: the default cup's).
        config: :class:`WaterRlConfig` or its dict.
    """

    name = "rl-water"
    config_class = WaterRlConfig

    def __init__(self, robot: RobotModel, payload: Payload | CupConfig,
                 config: Any | None = None) -> None:
        super().__init__(robot, payload, config)
        path = self.config.policy_path or str(shipped_water_policy_path())
        self.policy = MlpPolicy.load(Path(path).resolve())
        check_trained_robot(self.policy.meta.get("robot"), robot, self.policy.n_outputs,
                            f"water policy {path}", "sloshless rl distill --robot FILE")
        self.task = self.policy.task
        self.servo = AccelerationServo(self.task, robot)
        self.workspace = Workspace(self.task.workspace, robot)
        self.ik = LevelIk(robot, self.servo.lower, self.servo.upper, self.workspace)
        liquids = self.payload.liquids()
        cup = liquids[0].cup if liquids else CupConfig()
        self._cup_xy = (np.asarray(liquids[0].base[:2], dtype=float) / cup.radius
                        if liquids else np.zeros(2))
        self.params = SloshParams.from_cup(cup)
        self.water = WaterDrive(self.params)
        self._ddq = np.zeros(robot.n_arm)
        self._action = np.zeros(robot.n_arm)

    def _tray_motion(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, ...]:
        p, R = self.robot.arm_fk(q, TRAY_FRAME)
        J = self.robot.arm_jacobian(q, TRAY_FRAME)
        return p, R, J[:3] @ dq, J[3:] @ dq

    def _start(self, state: RobotState) -> None:
        q = self.servo.unwrap(np.asarray(state.q, dtype=float))
        self._ddq = np.zeros(self.robot.n_arm)
        _, R, v, w = self._tray_motion(q, self._dq)
        self.water.reset(R, v, w)

    def _halt(self) -> None:
        super()._halt()
        self._ddq = np.zeros(self.robot.n_arm)

    def _step(self, state: RobotState, t0: float) -> Command:
        q = self.servo.unwrap(np.asarray(state.q, dtype=float))
        refused = self._base_moved(state)
        if refused is not None:
            return refused
        tol = self.config.box_tolerance
        outside = (q < self.servo.lower - tol) | (q > self.servo.upper + tol)
        if outside.any():
            joints = ", ".join(str(i + 1) for i in np.flatnonzero(outside))
            return self._refuse(f"joint(s) {joints} outside the posture box the policy was "
                                f"trained in; the {self.name} controller stops (use nmpc)")
        h = self._period(state)
        p, R, v, w = self._tray_motion(q, np.asarray(state.dq, dtype=float))
        self.water.update(float(state.t), h, R, v, w)
        dist = float(np.linalg.norm(p - self._p_goal))
        if state.t >= self._t_next - 1e-9:
            obs = water_observation(q, self._dq, self._ddq, self.servo.v_max, self.servo.a_max,
                                    self.water.sim.x, self.params.omega_n, self._cup_xy, p,
                                    self._p_goal, self.ik.solve(q, self._p_goal) - q)
            self._action = self.policy(obs)
            self._t_next = (state.t if np.isinf(self._t_next) else self._t_next) + self.task.dt
        _, self._dq, self._ddq = self.servo.update(self._action, q, self._dq, self._ddq, h)
        arrived = dist <= self.task.arrive_distance
        self._info = ControllerInfo(
            status="ok", solve_ms=1e3 * (time.perf_counter() - t0),
            message=f"{'arrived' if arrived else 'carrying'}: tray {dist:.3f} m from the goal, "
            f"water {self.water.sim.angle_deg:.1f} deg (yaw not controlled by rl-water)")
        return self._command(self._dq)
