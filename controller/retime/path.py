"""The geometric path of a trajectory file, as check-trajectory interpolates it.

The curve is ``q(tau)``, ``tau`` the file's own ``time_from_start`` (s): exactly the spline
:mod:`controller.trajectory_check` replays (cubic, Hermite or quintic through the points), so a
new timing moves the robot along the same joint-space curve through the same waypoints (at
``tau = `` their original times). TOPP-RA runs on its arc length ``l`` in joint space (rad and m
alike): with ``tau`` itself as the parameter the path stands still wherever the file is at rest
(``dq/dtau = 0`` at a clamped end), where TOPP-RA's profile chatters. ``q_l = q_tau / |q_tau|``,
``q_ll = (q_tautau - q_l (q_l . q_tautau)) / |q_tau|^2``; ``tau(l)`` from a fine table of the arc
length, each point evaluated on the spline itself (so every point is on the curve; the table's
error only moves where along it a grid point sits).
"""

from __future__ import annotations

import math

import numpy as np
from toppra.interpolator import AbstractGeometricPath

from sloshless.controller.kinematics import RobotModel, default_model
from sloshless.controller.trajectory_check import _interpolant
from sloshless.controller.trajectory_schema import JointTrajectory


class RetimeError(ValueError):
    """A path that no timing can make pass (outside the joint limits, a tray tilted beyond what
    the payload stands at rest, a solver failure); the message names what and where."""


#: Table points per file interval for the arc length (at least ``_TABLE_MIN`` in all).
_TABLE_PER_INTERVAL, _TABLE_MIN = 16, 1000


class TrajectoryPath(AbstractGeometricPath):
    """``q(l)`` of a :class:`JointTrajectory` by its arc length ``l`` (joints in file order,
    rad and m; toppra's geometric path interface), with ``tau(l)``, the file's time."""

    def __init__(self, traj: JointTrajectory) -> None:
        self.traj = traj
        self.knots = np.array([p.t for p in traj.points])
        self._evaluate = _interpolant(traj)
        n = max(_TABLE_MIN, _TABLE_PER_INTERVAL * (self.knots.size - 1))
        tau = np.union1d(np.linspace(self.knots[0], self.knots[-1], n), self.knots)
        speed = np.linalg.norm(self._evaluate(tau)[1], axis=1)
        mid = np.linalg.norm(self._evaluate(0.5 * (tau[1:] + tau[:-1]))[1], axis=1)
        # Simpson on each table interval
        seg = np.diff(tau) * (speed[1:] + 4 * mid + speed[:-1]) / 6.0
        self._tau, self._l = tau, np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self._l[-1])
        if not self.length > 1e-9:
            raise RetimeError("path: the trajectory does not move (every point at the same "
                              "positions)")
        self._eps = 1e-6 * (self.knots[-1] - self.knots[0])

    def tau(self, l: np.ndarray) -> np.ndarray:  # noqa: E741
        """The file's time (s) at arc length ``l``."""
        return np.interp(np.asarray(l, float), self._l, self._tau)

    def length_at(self, tau: np.ndarray) -> np.ndarray:
        """The arc length at the file's time ``tau`` (s)."""
        return np.interp(np.asarray(tau, float), self._tau, self._l)

    def evaluate(self, l: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # noqa: E741
        """``(q, q_l, q_ll)`` at arc length ``l``, each (len(l), joints); where the file stands
        still (``|q_tau| = 0``) the derivatives are taken just beside it."""
        tau = self.tau(l)
        q = self._evaluate(tau)[0]
        tau_d = np.clip(tau, self.knots[0] + self._eps, self.knots[-1] - self._eps)
        _, qt, qtt = self._evaluate(tau_d)
        speed = np.linalg.norm(qt, axis=1)
        still = speed < 1e-12
        if np.any(still):  # a rest inside the file: step beside it
            _, qt2, qtt2 = self._evaluate(tau_d[still] + self._eps)
            qt[still], qtt[still] = qt2, qtt2
            speed[still] = np.linalg.norm(qt2, axis=1)
        speed = np.maximum(speed, 1e-300)
        q_l = qt / speed[:, None]
        along = np.einsum("ij,ij->i", q_l, qtt)
        q_ll = (qtt - q_l * along[:, None]) / (speed * speed)[:, None]
        return q, q_l, q_ll

    def __call__(self, path_positions, order: int = 0) -> np.ndarray:
        if order not in (0, 1, 2):
            raise ValueError(f"order must be 0, 1 or 2, got {order}")
        out = self.evaluate(np.atleast_1d(np.asarray(path_positions, dtype=float)))[order]
        return out[0] if np.ndim(path_positions) == 0 else out

    @property
    def dof(self) -> int:
        return len(self.traj.joint_names)

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([0.0, self.length])

    @property
    def waypoints(self):
        return self.length_at(self.knots), np.array([p.positions for p in self.traj.points])


def grid(path: TrajectoryPath, n: int) -> np.ndarray:
    """Every waypoint, each file interval split evenly in arc length into as many pieces as
    make the nearest to ``n`` intervals in all (a file of about ``n`` points or more: its own
    points alone), in arc length."""
    knots = path.length_at(path.knots)
    pieces = max(1, round(n / (knots.size - 1)))
    frac = np.arange(pieces) / pieces
    s = np.concatenate([(knots[:-1, None] + np.diff(knots)[:, None] * frac[None, :]).ravel(),
                        knots[-1:]])
    keep = np.concatenate([[True], np.diff(s) > 1e-9 * path.length])
    s = s[keep]
    s[0], s[-1] = 0.0, path.length
    return s


def check_joint_limits(path: TrajectoryPath, tolerance: float, samples: int = 2000,
                       robot: RobotModel | None = None) -> None:
    """Refuse a path that leaves the robot's position limits (no timing can fix it).

    Args:
        tolerance: relative slack of the limit range (check-trajectory's ``limit_tolerance``).
        robot: whose limits (default: the default robot's).

    Raises:
        RetimeError: naming the joint, the value and where on the path (``s``, s).
    """
    s = np.union1d(np.linspace(path.knots[0], path.knots[-1], samples), path.knots)
    q = path._evaluate(s)[0]
    robot = robot or default_model()
    for name, lower, upper in zip(robot.joint_names, robot.lower, robot.upper, strict=True):
        if not (math.isfinite(lower) and math.isfinite(upper)):
            continue
        col = q[:, path.traj.joint_names.index(name)]
        slack = tolerance * (upper - lower)
        for bad, bound, word in ((col < lower - slack, lower, "below its lower"),
                                 (col > upper + slack, upper, "above its upper")):
            if np.any(bad):
                k = int(np.argmax(bad))
                raise RetimeError(
                    f"path: {name} reaches {col[k]:.4g} rad at time_from_start {s[k]:.4g} s, "
                    f"{word} limit {bound:.4g} rad: no timing keeps it within its limits")
