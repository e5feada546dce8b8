"""The geometric path of a trajectory file, as check-trajectory interpolates it.

The path parameter ``s`` is the file's own ``time_from_start`` (s): ``q(s)`` is exactly the
spline :mod:`controller.trajectory_check` replays (cubic, Hermite or quintic through the points),
so a new timing ``s(t)`` moves the robot along the same joint-space curve through the same
waypoints (the waypoints sit at ``s = `` their original times). ``q_s = dq/ds`` and
``q_ss = d^2q/ds^2`` are the spline's analytic derivatives.
"""

from __future__ import annotations

import numpy as np
from toppra.interpolator import AbstractGeometricPath

from controller import kinova_j2n6s300 as kin
from controller.trajectory_check import _interpolant
from controller.trajectory_schema import JointTrajectory


class RetimeError(ValueError):
    """A path that no timing can make pass (outside the joint limits, a tray tilted beyond what
    the payload stands at rest, a solver failure); the message names what and where."""


class TrajectoryPath(AbstractGeometricPath):
    """``q(s)`` of a :class:`JointTrajectory`, joints in file order (rad, m); ``s`` in the file's
    seconds (toppra's geometric path interface)."""

    def __init__(self, traj: JointTrajectory) -> None:
        self.traj = traj
        self.knots = np.array([p.t for p in traj.points])
        self._evaluate = _interpolant(traj)

    def __call__(self, path_positions, order: int = 0) -> np.ndarray:
        s = np.atleast_1d(np.asarray(path_positions, dtype=float))
        if order not in (0, 1, 2):
            raise ValueError(f"order must be 0, 1 or 2, got {order}")
        out = self._evaluate(s)[order]
        return out[0] if np.ndim(path_positions) == 0 else out

    def evaluate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, q_s, q_ss)`` at ``s``, each (len(s), joints)."""
        return self._evaluate(np.asarray(s, dtype=float))

    @property
    def dof(self) -> int:
        return len(self.traj.joint_names)

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([self.knots[0], self.knots[-1]])

    @property
    def waypoints(self):
        return self.knots, np.array([p.positions for p in self.traj.points])


def grid(knots: np.ndarray, n: int) -> np.ndarray:
    """``n`` intervals evenly over ``[knots[0], knots[-1]]`` with every knot added (so every
    waypoint is a grid point), s."""
    s = np.union1d(np.linspace(knots[0], knots[-1], n + 1), knots)
    keep = np.concatenate([[True], np.diff(s) > 1e-9 * max(1.0, abs(s[-1]))])
    s = s[keep]
    s[-1] = knots[-1]
    return s


def check_joint_limits(path: TrajectoryPath, tolerance: float, samples: int = 2000) -> None:
    """Refuse a path that leaves the j2n6s300's position limits (no timing can fix it).

    Args:
        tolerance: relative slack of the limit range (check-trajectory's ``limit_tolerance``).

    Raises:
        RetimeError: naming the joint, the value and where on the path (``s``, s).
    """
    s = np.union1d(np.linspace(path.knots[0], path.knots[-1], samples), path.knots)
    q = path.evaluate(s)[0]
    chain = {j.name: j for j in kin.ARM_CHAIN}
    for name in kin.ARM_JOINTS:
        joint = chain[name]
        if joint.lower is None or joint.upper is None:
            continue
        col = q[:, path.traj.joint_names.index(name)]
        slack = tolerance * (joint.upper - joint.lower)
        for bad, bound, word in ((col < joint.lower - slack, joint.lower, "below its lower"),
                                 (col > joint.upper + slack, joint.upper, "above its upper")):
            if np.any(bad):
                k = int(np.argmax(bad))
                raise RetimeError(
                    f"path: {name} reaches {col[k]:.4g} rad at time_from_start {s[k]:.4g} s, "
                    f"{word} limit {bound:.4g} rad: no timing keeps it within its limits")
