"""The level-tray posture at a goal nearest the arm's current one (the water task's IK).

Bounded inverse kinematics in the workspace joint box: the tray frame origin at the goal, the
tray normal vertical, and a faint pull to a reference posture (the current one), so that the
answer is the solution near the arm and moves continuously with it. Projected
Levenberg-Marquardt from the last answer for the same goal (warm: a few iterations), else from
the current posture; if that falls short of the goal, from the workspace's own reach solution
(:meth:`controller.rl.workspace.Workspace.reachability`).

The teacher steers to it and the policy observes the step to it: a kinematic quantity, like the
reach check every goal passes, not a command. Positions in the arm base frame (m), angles rad.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field, PositiveFloat

from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.controller.rl.workspace import Workspace
from sloshless.controller.validation import FrozenModel


class LevelIkConfig(FrozenModel):
    """Weights and tolerances of the level-tray IK."""

    level_weight: PositiveFloat = Field(
        1.0, description="weight of the tray's tilt (per unit of the tray normal's horizontal "
        "part, against metres of position)")
    pull: PositiveFloat = Field(
        0.003, description="weight of the pull to the current posture, per rad")
    tolerance: PositiveFloat = Field(
        0.003, description="position error (m) above which the workspace's reach solution is "
        "tried as a start")


class LevelIk:
    """The level-tray IK of a robot in a joint box (see the module).

    Args:
        robot: the robot's kinematics (arm joints).
        lower, upper: the joint box, rad.
        workspace: its reach solution is the fallback start.
        config: weights and tolerances.
    """

    def __init__(self, robot: RobotModel, lower: np.ndarray, upper: np.ndarray,
                 workspace: Workspace, config: LevelIkConfig | None = None) -> None:
        self.robot = robot
        self.workspace = workspace
        self.config = config or LevelIkConfig()
        eps = 1e-3
        self._lo, self._hi = np.asarray(lower) + eps, np.asarray(upper) - eps
        self._reach: dict[tuple[float, ...], np.ndarray] = {}  # the last goal's reach solution
        self._last: dict[tuple[float, ...], np.ndarray] = {}  # the last answer for that goal

    def _residual(self, x: np.ndarray, goal: np.ndarray,
                  ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The residual (position m, level, pull) and its Jacobian at posture ``x``."""
        c = self.config
        p, R = self.robot.arm_fk(x, TRAY_FRAME)
        J = self.robot.arm_jacobian(x, TRAY_FRAME)
        dz = np.cross(J[3:].T, R[:, 2]).T  # the tray normal's rate per joint rate
        r = np.concatenate([p - goal, c.level_weight * R[:2, 2], c.pull * (x - ref)])
        return r, np.vstack([J[:3], c.level_weight * dz[:2], c.pull * np.eye(len(x))])

    def _solve(self, start: np.ndarray, goal: np.ndarray,
               ref: np.ndarray) -> tuple[np.ndarray, float]:
        """Projected Levenberg-Marquardt from ``start``: the posture and its position error (m)."""
        x = np.clip(start, self._lo, self._hi)
        r, J = self._residual(x, goal, ref)
        cost = 0.5 * float(r @ r)
        mu = 1e-3
        for _ in range(60):
            H = J.T @ J
            step = np.linalg.solve(H + mu * np.diag(np.diag(H) + 1e-9), -J.T @ r)
            x_new = np.clip(x + step, self._lo, self._hi)
            r_new, J_new = self._residual(x_new, goal, ref)
            cost_new = 0.5 * float(r_new @ r_new)
            if cost_new < cost:
                done = cost - cost_new < 1e-14 or float(np.max(np.abs(x_new - x))) < 1e-9
                x, r, J, cost, mu = x_new, r_new, J_new, cost_new, max(mu / 3.0, 1e-7)
                if done:
                    break
            else:
                mu *= 4.0
                if mu > 1e6:
                    break
        return x, float(np.linalg.norm(r[:3]))

    def solve(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """The level-tray posture at ``goal`` (m) nearest ``q`` (rad)."""
        q0 = np.clip(np.asarray(q, dtype=float), self._lo, self._hi)
        goal = np.asarray(goal, dtype=float)
        tol = self.config.tolerance
        key = tuple(np.round(goal, 6))
        last = self._last.get(key)
        x, err = self._solve(q0 if last is None else last, goal, q0)
        if err > tol and last is not None:
            x, err = self._solve(q0, goal, q0)
        if err > tol:
            if key not in self._reach:
                self._reach = {key: self.workspace.reachability(goal).q}
            q_reach = self._reach[key]
            if np.all(np.isfinite(q_reach)):
                x2, err2 = self._solve(q_reach, goal, q0)
                if err2 < err:
                    x = x2
        self._last = {key: x}
        return x
