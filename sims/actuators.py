"""The robot's actuators in the twin: velocity commands in, exact kinematic motion out.

The Jackal takes ``(v, omega)``: forward speed of ``base_link`` along its heading (m/s) and yaw
rate (rad/s); it cannot move sideways. The Jaco2 takes six joint rates (rad/s). Both are
clamped to their limits, follow a new command either at once or along a linear ramp over one
control period, and are integrated exactly: the unicycle along its arc, the joints linearly.
Pure NumPy; pybullet only sees the result.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from controller.interface import Command


@dataclass
class ActuatorLimits:
    """Limits of the velocity-controlled robot.

    Attributes:
        max_v: |v| limit, m/s.
        max_omega: |omega| limit, rad/s.
        max_base_acc: |dv/dt| limit, m/s^2.
        max_base_alpha: |domega/dt| limit, rad/s^2.
        max_dq: per-joint |dq| limits (6,), rad/s.
        max_ddq: per-joint |ddq| limit, rad/s^2, or ``None``.
        q_lower: lower joint position limits (6,), rad (``-inf`` for continuous joints).
        q_upper: upper joint position limits (6,), rad (``+inf`` for continuous joints).
    """

    max_v: float
    max_omega: float
    max_base_acc: float
    max_base_alpha: float
    max_dq: np.ndarray
    max_ddq: float | None = None
    q_lower: np.ndarray = field(default_factory=lambda: np.full(6, -np.inf))
    q_upper: np.ndarray = field(default_factory=lambda: np.full(6, np.inf))


class Actuators:
    """Velocity state of the base and arm, following the held command.

    Args:
        limits: the robot's limits.
        ramp_steps: physics steps a new command is ramped over (1: jump at once).
        base_lag_s: first-order time constant the base's (v, omega) follow the (ramped)
            command with, s (0: none).
        arm_lag_s: the same for the joint rates, s.
        dt: the physics step the lag is discretised for, s (needed with a lag).
    """

    def __init__(self, limits: ActuatorLimits, ramp_steps: int, base_lag_s: float = 0.0,
                 arm_lag_s: float = 0.0, dt: float | None = None) -> None:
        self.limits = limits
        self.ramp_steps = max(1, int(ramp_steps))
        lags = np.array([base_lag_s, base_lag_s] + [arm_lag_s] * 6, dtype=float)
        if np.any(lags > 0) and not dt:
            raise ValueError("Actuators: a lag needs the physics step dt")
        # exact discretisation of dy/dt = (ref - y) / tau over one step (1: no lag)
        self._alpha = np.where(lags > 0, -np.expm1(-(dt or 1.0) / np.maximum(lags, 1e-12)), 1.0)
        self.twist = np.zeros(2)  # (v, omega) now
        self.dq = np.zeros(6)
        self.target = np.zeros(8)  # clamped command (v, omega, dq1..6)
        self._start = np.zeros(8)
        self._ref = np.zeros(8)  # the lag's input (the ramped command) at the last step
        self._k = self.ramp_steps

    def reset(self) -> None:
        """Standing still, no command."""
        self.twist = np.zeros(2)
        self.dq = np.zeros(6)
        self.target = np.zeros(8)
        self._start = np.zeros(8)
        self._ref = np.zeros(8)
        self._k = self.ramp_steps

    def clamp(self, cmd: Command) -> np.ndarray:
        """``(v, omega, dq1..6)`` of ``cmd`` within the velocity limits (joint rates scaled
        jointly, so the direction of the arm's motion is kept).

        Raises:
            ValueError: the command is not finite or ``dq`` does not have 6 entries.
        """
        dq = np.asarray(cmd.dq, dtype=float).reshape(-1)
        if dq.shape != (6,):
            raise ValueError(f"Command.dq: expected 6 joint rates, got {dq.size}")
        if not cmd.is_finite():
            raise ValueError("Command: v, omega and dq must be finite")
        lim = self.limits
        v = float(np.clip(cmd.v, -lim.max_v, lim.max_v))
        omega = float(np.clip(cmd.omega, -lim.max_omega, lim.max_omega))
        scale = np.max(np.abs(dq) / lim.max_dq)
        if scale > 1.0:
            dq = dq / scale
        return np.concatenate([[v, omega], dq])

    def command(self, cmd: Command) -> None:
        """Hold ``cmd`` (clamped) from now on; the ramp restarts from the current velocities
        (from the lag's current input for a lagged channel)."""
        self.target = self.clamp(cmd)
        self._start = np.where(self._alpha < 1.0, self._ref,
                               np.concatenate([self.twist, self.dq]))
        self._k = 0

    def advance(self, dt: float, q: np.ndarray) -> np.ndarray:
        """Velocities over the next physics step of ``dt`` s, from arm angles ``q`` (rad).

        Returns:
            ``(v, omega, dq1..6)`` held over the step (the mean of the step's start and end
            velocities, so integrating it is exact for a linear ramp). Joints moving into a
            position limit are stopped at it.
        """
        lim = self.limits
        prev = np.concatenate([self.twist, self.dq])
        if self._k < self.ramp_steps:
            self._k += 1
        goal = self._start + (self.target - self._start) * (self._k / self.ramp_steps)
        self._ref = goal
        goal = prev + self._alpha * (goal - prev)  # first-order lag (alpha 1: none)
        step_max = np.concatenate([
            [lim.max_base_acc * dt, lim.max_base_alpha * dt],
            np.full(6, np.inf if lim.max_ddq is None else lim.max_ddq * dt),
        ])
        new = prev + np.clip(goal - prev, -step_max, step_max)
        mean = 0.5 * (prev + new)
        # joint position limits: never integrate past them
        q_next = q + mean[2:] * dt
        over = (q_next > lim.q_upper) | (q_next < lim.q_lower)
        if np.any(over):
            clipped = np.clip(q_next, lim.q_lower, lim.q_upper)
            mean[2:] = np.where(over, (clipped - q) / dt, mean[2:])
            new[2:] = np.where(over, 0.0, new[2:])
        self.twist = new[:2]
        self.dq = new[2:]
        return mean
