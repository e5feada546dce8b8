"""The waiter teacher: the controller the water policy is distilled from (DAgger).

A function of what the policy sees (joints, rates, accelerations, the goal), so every state the
student visits can be labelled. Each decision:

1. **Where to go.** The joint posture nearest the current one that puts the tray at the goal
   with the tray level (:class:`controller.rl.level_ik.LevelIk`, the same IK whose step the
   policy observes).
2. **How to get there.** A straight line in joint space, every joint arriving together: the
   speed along it is the least of ``k_p`` times the distance, the joint rate limits and a
   braking profile ``sqrt(2 a_brake |e|)``; a rate loop gives the accelerations, capped at
   ``a_max``. The task's servo changes them by at most its jerk limit (10 rad/s^3), so the
   water never sees a step.

The joint-space line keeps every posture on the way inside the (convex) joint box, so the arm
never meets a limit mid-move; the tray stays near level because both ends are level and the
accelerations are gentle. Joint angles rad, rates rad/s, accelerations rad/s^2, jerks rad/s^3.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field, PositiveFloat

from sloshless.controller.kinematics import RobotModel
from sloshless.controller.rl.level_ik import LevelIk, LevelIkConfig
from sloshless.controller.rl.servo import AccelerationServo
from sloshless.controller.rl.workspace import Workspace
from sloshless.controller.validation import FrozenModel


class WaiterGains(FrozenModel):
    """Gains and limits of the waiter teacher."""

    k_p: PositiveFloat = Field(3.0, description="joint-space position gain, 1/s")
    k_v: PositiveFloat = Field(8.0, description="rate loop gain, 1/s")
    a_brake: PositiveFloat = Field(1.0, description="braking deceleration along the line, rad/s^2")
    a_max: PositiveFloat = Field(3.0, description="largest joint acceleration asked, rad/s^2")
    ik: LevelIkConfig = Field(LevelIkConfig(), description="the target posture's IK")


class WaiterTeacher:
    """``(q, dq, ddq, goal) -> action`` of the water task (see the module).

    Args:
        robot: the robot's kinematics (the arm; the base is still).
        servo: the task's acceleration servo (its limits scale the action).
        workspace: the task's workspace (its reach solution is the IK's fallback start).
        gains: gains and limits.
        period: time between decisions, s (the task's ``dt``).
    """

    def __init__(self, robot: RobotModel, servo: AccelerationServo, workspace: Workspace,
                 gains: WaiterGains | None = None, period: float = 0.02) -> None:
        self.robot = robot
        self.servo = servo
        self.workspace = workspace
        self.gains = gains or WaiterGains()
        self.period = float(period)
        self.ik = LevelIk(robot, servo.lower, servo.upper, workspace, self.gains.ik)

    def acceleration(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray,
                     goal: np.ndarray) -> np.ndarray:
        """Joint accelerations the teacher asks for, rad/s^2 (``ddq``, the servo's state, does
        not enter: the servo applies the jerk limit)."""
        g = self.gains
        e = self.ik.solve(q, goal) - q
        ae = np.abs(e) + 1e-9
        speed = min(g.k_p, float(np.min(self.servo.v_max / ae)),
                    float(np.min(np.sqrt(2.0 * g.a_brake * ae) / ae)))
        v_des = e * speed
        # The servo limits the jerk (the task's 10 rad/s^3): the teacher's answer stays a smooth
        # function of the state, which the student can fit (a jerk-limited answer is a sign
        # function of the current acceleration).
        return np.clip(g.k_v * (v_des - dq), -g.a_max, g.a_max)

    def action(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray,
               goal: np.ndarray) -> np.ndarray:
        """The action: joint accelerations over the servo's limits, in [-1, 1]."""
        return np.clip(self.acceleration(q, dq, ddq, goal) / self.servo.a_max, -1.0, 1.0)
