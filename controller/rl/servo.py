"""The joint servo: RL actions to joint-rate commands, as the environments and the controller
run it.

Both the training environments (``sims.rl_env``) and :class:`controller.rl.policy.RlController` go
through this one class, so a policy sees the same closed loop in training and in service.

Joint values are the robot's joint angles in rad, kept inside the workspace joint box (not wrapped);
rates in rad/s, accelerations in rad/s^2, times in s.
"""

from __future__ import annotations

import numpy as np

from sloshless.controller.angles import wrap_angles
from sloshless.controller.kinematics import RobotModel, default_model
from sloshless.controller.rl.config import ReachTaskConfig


class _BoxServo:
    """What both servos share: the workspace joint box (``lower``, ``upper``, rad) and the mask
    of continuous joints (``continuous``), set by the subclass."""

    lower: np.ndarray
    upper: np.ndarray
    continuous: np.ndarray

    def centre(self) -> np.ndarray:
        """Middle of the joint box, rad."""
        return 0.5 * (self.lower + self.upper)

    def unwrap(self, q: np.ndarray) -> np.ndarray:
        """Shift continuous joints by whole turns to the copy nearest the box centre, rad."""
        q = np.asarray(q, dtype=float).copy()
        c, m = self.centre(), self.continuous
        q[m] = c[m] + wrap_angles(q[m] - c[m])
        return q


class JointServo(_BoxServo):
    """Velocity-, acceleration- and box-limited joint servo.

    Position mode: an action ``a`` in [-1, 1]^n (one per joint) is the target ``lower + (a + 1)
    / 2 (upper - lower)``; the desired rate is ``sign(e) min(v_max, kp |e|, sqrt(2 a_max |e|))``
    for the error ``e`` (the last term brakes in time under the acceleration limit). Velocity
    mode: the desired rate is ``a v_max``. Either way the commanded rate moves towards the desired
    one by at most ``a_max dt`` per update and the joints stop at the box faces.
    """

    def __init__(self, task: ReachTaskConfig, robot: RobotModel | None = None) -> None:
        robot = robot or default_model()
        self.mode = task.action_mode
        self.lower, self.upper = task.workspace.joint_box(robot)
        self.v_max = task.servo.velocity_limits(robot)
        self.a_max = float(task.servo.acceleration_limit)
        self.kp = float(task.servo.kp)
        #: the joints without position limits (``robot``'s, default the shipped robot's)
        self.continuous = robot.continuous_mask

    def target(self, action: np.ndarray) -> np.ndarray:
        """Joint target of a position-mode action, rad."""
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        return self.lower + 0.5 * (a + 1.0) * (self.upper - self.lower)

    def action_of_target(self, q_target: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`target` (clipped to [-1, 1])."""
        a = 2.0 * (np.asarray(q_target, dtype=float) - self.lower) / (self.upper - self.lower) - 1
        return np.clip(a, -1.0, 1.0)

    def desired_rate(self, action: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Joint rate the action asks for at posture ``q``, rad/s."""
        if self.mode == "velocity":
            return np.clip(np.asarray(action, dtype=float), -1.0, 1.0) * self.v_max
        e = self.target(action) - q
        brake = np.sqrt(2 * self.a_max * np.abs(e))
        mag = np.minimum(self.v_max, np.minimum(self.kp * np.abs(e), brake))
        return np.sign(e) * mag

    def update(
        self, action: np.ndarray, q: np.ndarray, dq: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """One servo update of length ``dt``: the new ``(q, dq)``; ``dq`` is the rate command."""
        v_des = self.desired_rate(action, q)
        step = self.a_max * dt
        dq_new = dq + np.clip(v_des - dq, -step, step)
        dq_new = np.clip(dq_new, -self.v_max, self.v_max)
        q_new = q + dq_new * dt
        low, high = q_new < self.lower, q_new > self.upper
        q_new = np.clip(q_new, self.lower, self.upper)
        dq_new = np.where(low | high, 0.0, dq_new)
        return q_new, dq_new


class AccelerationServo(_BoxServo):
    """Jerk-limited joint acceleration integrator: the water task's action space.

    An action ``a`` in [-1, 1]^n asks for the joint acceleration ``a * a_max``; the commanded
    acceleration moves towards it by at most ``j_max * dt`` per update (the robot's jerk limits
    or the task's lower ``servo.jerk_limit``), the rate integrates it within the velocity limits,
    and the joints stop at the faces of the workspace joint box. This is how the NMPC moves the
    arm too (accelerations as inputs, jerk bounded), so a policy's motion is smooth by
    construction instead of jumping to full speed.

    Args:
        task: the task (its joint box and servo limits).
        robot: the robot whose velocity, acceleration and jerk limits bound the motion.

    Joint values in rad (the robot's joint angles, inside the box), rates rad/s, accelerations
    rad/s^2, jerks rad/s^3, times s.
    """

    def __init__(self, task: ReachTaskConfig, robot: RobotModel) -> None:
        self.lower, self.upper = task.workspace.joint_box(robot)
        self.v_max = task.servo.velocity_limits(robot)
        self.a_max = np.minimum(task.servo.acceleration_limit, robot.acceleration_limits)
        self.j_max = np.asarray(robot.jerk_limits, dtype=float)
        if task.servo.jerk_limit is not None:
            self.j_max = np.minimum(self.j_max, task.servo.jerk_limit)
        self.continuous = robot.continuous_mask

    def update(
        self, action: np.ndarray, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One update of length ``dt``: the new ``(q, dq, ddq)``; ``dq`` is the rate command."""
        a_des = np.clip(np.asarray(action, dtype=float), -1.0, 1.0) * self.a_max
        step = self.j_max * dt
        ddq_new = ddq + np.clip(a_des - ddq, -step, step)
        dq_new = dq + ddq_new * dt
        over = np.abs(dq_new) > self.v_max
        dq_new = np.clip(dq_new, -self.v_max, self.v_max)
        ddq_new = np.where(over, (dq_new - dq) / dt, ddq_new)
        q_new = q + 0.5 * (dq + dq_new) * dt
        low, high = q_new < self.lower, q_new > self.upper
        q_new = np.clip(q_new, self.lower, self.upper)
        stop = low | high
        dq_new = np.where(stop, 0.0, dq_new)
        ddq_new = np.where(stop, 0.0, ddq_new)
        return q_new, dq_new, ddq_new
