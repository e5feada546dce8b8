"""The robot's actuators in the twin: velocity commands in, exact kinematic motion out.

The base takes its kind's velocity inputs (:mod:`controller.base_motion`): a diff-drive base
such as the Jackal ``(v, omega)``, forward speed of ``base_link`` along its heading (m/s) and yaw
rate (rad/s), never sideways; an omni base ``(vx, vy, omega)``; a fixed base none. The arm takes
one rate per joint (rad/s). All are clamped to their limits (linear inputs to the speed limit,
the yaw rate to its own), follow a new command either at once or along a linear ramp over one
control period, and are integrated exactly: the base along its arc, the joints linearly. Pure
NumPy; pybullet only sees the result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sloshless.controller.base_motion import BaseMotion
from sloshless.controller.interface import Command


@dataclass
class ActuatorLimits:
    """Limits of the velocity-controlled robot.

    Attributes:
        max_v: |v| limit (and |vy| of an omni base), m/s.
        max_omega: |omega| limit, rad/s.
        max_base_acc: |dv/dt| limit, m/s^2.
        max_base_alpha: |domega/dt| limit, rad/s^2.
        max_dq: per-joint |dq| limits (one per arm joint), rad/s.
        max_ddq: per-joint |ddq| limit, rad/s^2, or ``None``.
        q_lower: lower joint position limits (one per arm joint), rad (``-inf`` for continuous
            joints; default: none).
        q_upper: upper joint position limits, rad (``+inf`` for continuous joints; default: none).
    """

    max_v: float
    max_omega: float
    max_base_acc: float
    max_base_alpha: float
    max_dq: np.ndarray
    max_ddq: float | None = None
    q_lower: np.ndarray | None = None
    q_upper: np.ndarray | None = None

    def __post_init__(self) -> None:
        n_arm = len(self.max_dq)
        if self.q_lower is None:
            self.q_lower = np.full(n_arm, -np.inf)
        if self.q_upper is None:
            self.q_upper = np.full(n_arm, np.inf)


class Actuators:
    """Velocity state of the base and arm, following the held command.

    The per-step state is kept in plain floats (:meth:`advance` runs every physics step; on
    a handful of numbers Python's float arithmetic is several times cheaper than NumPy's, and
    the same IEEE operations give the same bits).

    Args:
        limits: the robot's limits.
        ramp_steps: physics steps a new command is ramped over (1: jump at once).
        base_lag_s: first-order time constant the base's (v, omega) follow the (ramped)
            command with, s (0: none).
        arm_lag_s: the same for the joint rates, s.
        dt: the physics step the lag is discretised for, s (needed with a lag).
        base: the base's kind of motion (its inputs): the robot description's.
    """

    def __init__(self, limits: ActuatorLimits, ramp_steps: int, *, base: BaseMotion,
                 base_lag_s: float = 0.0, arm_lag_s: float = 0.0,
                 dt: float | None = None) -> None:
        self.limits = limits
        self.base = base
        self.ramp_steps = max(1, int(ramp_steps))
        self.n_arm = n_arm = len(limits.max_dq)
        #: the base's inputs (the first entries of every velocity vector)
        self.n_base = nb = self.base.n
        lags = np.array([base_lag_s] * nb + [arm_lag_s] * n_arm, dtype=float)
        if np.any(lags > 0) and not dt:
            raise ValueError("Actuators: a lag needs the physics step dt")
        # exact discretisation of dy/dt = (ref - y) / tau over one step (1: no lag)
        alpha = np.where(lags > 0, -np.expm1(-(dt or 1.0) / np.maximum(lags, 1e-12)), 1.0)
        self._alpha: list[float] = alpha.tolist()
        self._lagged = bool(np.any(alpha < 1.0))
        # the joints with a position limit: (index in dq, lower, upper), rad
        self._bounded = [
            (i, lo, hi) for i, (lo, hi) in enumerate(zip(np.asarray(limits.q_lower).tolist(),
                                                         np.asarray(limits.q_upper).tolist(),
                                                         strict=True))
            if math.isfinite(lo) or math.isfinite(hi)
        ]
        self._caps_dt: float | None = None  # the dt the cached acceleration caps are for
        self._caps_l: list[float] = []
        self.reset()

    def reset(self) -> None:
        """Standing still, no command."""
        n = self.n_base + self.n_arm
        self._vel = [0.0] * n  # (base inputs..., dq...) now
        self.target = np.zeros(n)  # clamped command (base inputs..., dq...)
        self._target = [0.0] * n
        self._start = [0.0] * n
        self._ref = [0.0] * n  # the lag's input (the ramped command) at the last step
        self._goal = [0.0] * n  # the ramp's value at step _k (held once the ramp is done)
        self._k = self.ramp_steps

    @property
    def twist(self) -> np.ndarray:
        """The base's inputs now (``(v, omega)`` of a diff-drive base), m/s and rad/s (a new
        array)."""
        return np.array(self._vel[:self.n_base])

    @property
    def dq(self) -> np.ndarray:
        """The arm's joint rates now, rad/s (a new array)."""
        return np.array(self._vel[self.n_base:])

    @property
    def velocity(self) -> list[float]:
        """``(base inputs..., dq...)`` now as floats (a new list)."""
        return list(self._vel)

    def clamp(self, cmd: Command) -> np.ndarray:
        """``(base inputs..., dq...)`` of ``cmd`` within the velocity limits (joint rates
        scaled jointly, so the direction of the arm's motion is kept).

        Raises:
            ValueError: the command is not finite, ``dq`` does not have one rate per joint, or
                it moves a base sideways (or at all) that cannot.
        """
        dq = np.asarray(cmd.dq, dtype=float).reshape(-1)
        if dq.shape != (self.n_arm,):
            raise ValueError(f"Command.dq: expected {self.n_arm} joint rates, got {dq.size}")
        if not cmd.is_finite():
            raise ValueError("Command: v, vy, omega and dq must be finite")
        if cmd.vy != 0.0 and not self.base.holonomic:
            raise ValueError(f"Command.vy: a {self.base.kind} base cannot move sideways")
        if not self.base.moves and (cmd.v != 0.0 or cmd.omega != 0.0):
            raise ValueError("Command: a fixed base does not move (v and omega must be 0)")
        lim = self.limits
        caps = {"linear": lim.max_v, "angular": lim.max_omega}
        base = [float(np.clip(u, -caps[a], caps[a]))
                for u, a in zip(cmd.base_inputs(self.base), self.base.axes, strict=True)]
        scale = np.max(np.abs(dq) / lim.max_dq) if dq.size else 0.0
        if scale > 1.0:
            dq = dq / scale
        return np.concatenate([base, dq])

    def command(self, cmd: Command) -> None:
        """Hold ``cmd`` (clamped) from now on; the ramp restarts from the current velocities
        (from the lag's current input for a lagged channel)."""
        self.target = self.clamp(cmd)
        self._target = self.target.tolist()
        self._start = [r if al < 1.0 else v
                       for r, al, v in zip(self._ref, self._alpha, self._vel, strict=True)]
        self._k = 0

    def advance(self, dt: float, q) -> list[float]:
        """Velocities over the next physics step of ``dt`` s, from arm angles ``q`` (rad, one
        per joint).

        Returns:
            ``(base inputs..., dq...)`` held over the step, floats (the mean of the step's start and
            end velocities, so integrating it is exact for a linear ramp). Joints moving into a
            position limit are stopped at it.
        """
        prev = self._vel
        if self._k < self.ramp_steps:  # the ramp's value is held once it is done
            self._k += 1
            frac = self._k / self.ramp_steps
            self._goal = [s + (t - s) * frac
                          for s, t in zip(self._start, self._target, strict=True)]
        goal = self._ref = self._goal
        if self._lagged:  # first-order lag (alpha 1: none, and 1 * x is x)
            goal = [p + al * (g - p) for p, al, g in zip(prev, self._alpha, goal, strict=True)]
        else:
            goal = [p + (g - p) for p, g in zip(prev, goal, strict=True)]
        caps = self._caps(dt)
        new = [p + min(max(g - p, -c), c) for p, g, c in zip(prev, goal, caps, strict=True)]
        mean = [0.5 * (p + n) for p, n in zip(prev, new, strict=True)]
        nb = self.n_base
        for i, lo, hi in self._bounded:  # joint position limits: never integrate past them
            qi = q[i]
            q_next = qi + mean[nb + i] * dt
            if q_next > hi or q_next < lo:
                mean[nb + i] = (min(max(q_next, lo), hi) - qi) / dt
                new[nb + i] = 0.0
        self._vel = new
        return mean

    def _caps(self, dt: float) -> list[float]:
        """Largest change of each velocity over a step of ``dt`` s (computed once per dt)."""
        if dt != self._caps_dt:
            lim = self.limits
            arm = math.inf if lim.max_ddq is None else lim.max_ddq * dt
            caps = {"linear": lim.max_base_acc * dt, "angular": lim.max_base_alpha * dt}
            self._caps_l = [caps[a] for a in self.base.axes] + [arm] * self.n_arm
            self._caps_dt = dt
        return self._caps_l
