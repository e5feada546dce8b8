"""The joint servo: RL actions to joint-rate commands, as the environments and the controller
run it.

Both the training environments (``sims.rl_env``) and :class:`controller.rl.policy.RlController` go
through this one class, so a policy sees the same closed loop in training and in service.

Joint values are Kinova physical angles in rad, kept inside the workspace joint box (not wrapped);
rates in rad/s, accelerations in rad/s^2, times in s.
"""

from __future__ import annotations

import numpy as np

from sloshless.controller.angles import wrap_angles
from sloshless.controller.rl.config import ReachTaskConfig

#: Joints 1, 4, 5, 6 are continuous (indices into the six arm joints).
CONTINUOUS = np.array([True, False, False, True, True, True])


class JointServo:
    """Velocity-, acceleration- and box-limited joint servo.

    Position mode: an action ``a`` in [-1, 1]^6 is the target ``lower + (a + 1) / 2 (upper -
    lower)``; the desired rate is ``sign(e) min(v_max, kp |e|, sqrt(2 a_max |e|))`` for the error
    ``e`` (the last term brakes in time under the acceleration limit). Velocity mode: the desired
    rate is ``a v_max``. Either way the commanded rate moves towards the desired one by at most
    ``a_max dt`` per update and the joints stop at the box faces.
    """

    def __init__(self, task: ReachTaskConfig) -> None:
        self.mode = task.action_mode
        self.lower, self.upper = task.workspace.joint_box()
        self.v_max = task.servo.velocity_limits()
        self.a_max = float(task.servo.acceleration_limit)
        self.kp = float(task.servo.kp)

    def centre(self) -> np.ndarray:
        """Middle of the joint box, rad."""
        return 0.5 * (self.lower + self.upper)

    def unwrap(self, q: np.ndarray) -> np.ndarray:
        """Shift continuous joints by whole turns to the copy nearest the box centre, rad."""
        q = np.asarray(q, dtype=float).copy()
        c = self.centre()
        q[CONTINUOUS] = c[CONTINUOUS] + wrap_angles(q[CONTINUOUS] - c[CONTINUOUS])
        return q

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
