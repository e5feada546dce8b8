"""The carrying-posture workspace of the arm: sampling goals and postures, and reach checks.

A *workspace posture* is a joint configuration inside the joint box of :class:`WorkspaceConfig`
whose tray is tilted at most ``max_tilt_deg`` from level, at least ``min_height`` above the arm
base frame origin and at least ``min_radius`` from the arm's vertical axis. Goals are the tray
positions of such postures, so every goal is reachable with the tray level.

Positions are tray frame origins in the arm base frame (the robot file's ``arm.root_link``, m);
joint angles in rad.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial import cKDTree

from sloshless.controller.angles import tilts_of
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel, default_model
from sloshless.controller.rl.config import WorkspaceConfig
from sloshless.controller.rl.errors import GoalOutOfReachError

_BATCH = 512


@dataclass(frozen=True)
class Reachability:
    """Whether a tray goal can be served by the arm alone.

    Attributes:
        reachable: True when a workspace posture puts the tray within ``tolerance`` of the goal.
        distance: distance from the goal to the nearest tray position found, m.
        q: that posture, rad (six joints).
        reason: why the goal is not reachable (empty when it is).
    """

    reachable: bool
    distance: float
    q: np.ndarray
    reason: str = ""


class Workspace:
    """Sampler and membership test of the carrying-posture workspace."""

    def __init__(self, config: WorkspaceConfig | None = None, robot: RobotModel | None = None):
        self.config = config or WorkspaceConfig()
        self.robot = robot or default_model()
        self.lower, self.upper = self.config.joint_box(self.robot)
        self._fk = self.robot.casadi_arm_fk(TRAY_FRAME)
        self._fk_batch = self._fk.map(_BATCH)

    def goal_in_arm_base(self, position: np.ndarray, base_pose: np.ndarray) -> np.ndarray:
        """A world tray position (m) in the arm base frame with the base at ``base_pose``
        (``x, y, yaw``), m."""
        p, R = self.robot.frame_pose(np.asarray(base_pose, dtype=float),
                                     np.zeros(self.robot.n_arm), self.robot.arm_base_frame)
        return R.T @ (np.asarray(position, dtype=float) - p)

    def arm_goal(self, position: np.ndarray, base_pose: np.ndarray, tolerance: float,
                 controller: str) -> np.ndarray:
        """:meth:`goal_in_arm_base` of a goal an arm-only ``controller`` (its name, for the
        message) is given, checked by :meth:`reachability` within ``tolerance`` (m).

        Raises:
            GoalOutOfReachError: the arm alone cannot put the tray there level, base still.
        """
        p_ab = self.goal_in_arm_base(position, base_pose)
        reach = self.reachability(p_ab, tolerance)
        if not reach.reachable:
            raise GoalOutOfReachError(
                f"{reach.reason} (it moves the arm only; the goal is "
                f"({p_ab[0]:.3f}, {p_ab[1]:.3f}, {p_ab[2]:.3f}) m in {self.robot.arm_base_frame})",
                tuple(float(v) for v in position), controller,
            )
        return p_ab

    def tray_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tray positions (n, 3), m, and rotations (n, 3, 3) in the arm base frame for q (n,
        n_arm)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n = q.shape[0]
        pad = (-n) % _BATCH
        Q = np.vstack([q, np.repeat(q[:1], pad, axis=0)]) if pad else q
        ps, Rs = [], []
        for k in range(0, Q.shape[0], _BATCH):
            p, R = self._fk_batch(Q[k : k + _BATCH].T)
            ps.append(np.asarray(p).T)
            # R comes as 3 x (3 * batch): block i is columns 3i..3i+2.
            Rs.append(np.asarray(R).reshape(3, _BATCH, 3).transpose(1, 0, 2))
        return np.vstack(ps)[:n], np.concatenate(Rs)[:n]

    def valid(self, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Boolean mask of tray poses satisfying the tilt, height and radius bounds."""
        p = np.atleast_2d(p)
        ok = tilts_of(R) <= np.radians(self.config.max_tilt_deg)
        ok &= p[:, 2] >= self.config.min_height
        ok &= np.hypot(p[:, 0], p[:, 1]) >= self.config.min_radius
        return ok

    def sample_postures(
        self,
        rng: np.random.Generator,
        n: int = 1,
        accept: Callable[[np.ndarray], bool] | None = None,
        max_batches: int = 1000,
    ) -> np.ndarray:
        """``n`` workspace postures (n, n_arm), rad, drawn uniformly from the box and filtered.

        Args:
            rng: random generator (the environment's, for reproducible episodes).
            n: how many postures.
            accept: extra test of one posture (e.g. the simulator's collision check).
            max_batches: give up after this many batches of 512 candidates.
        """
        out: list[np.ndarray] = []
        for _ in range(max_batches):
            Q = rng.uniform(self.lower, self.upper, size=(_BATCH, self.robot.n_arm))
            p, R = self.tray_poses(Q)
            for q in Q[self.valid(p, R)]:
                if accept is None or accept(q):
                    out.append(q)
                    if len(out) == n:
                        return np.array(out)
        raise RuntimeError("no workspace posture found: the workspace bounds admit (almost) none")

    @cached_property
    def _cloud(self) -> tuple[cKDTree, np.ndarray]:
        rng = np.random.default_rng(12345)
        Q = rng.uniform(self.lower, self.upper, size=(_BATCH * 400, self.robot.n_arm))
        p, R = self.tray_poses(Q)
        keep = self.valid(p, R)
        return cKDTree(p[keep]), Q[keep]

    def reachability(self, p_goal: np.ndarray, tolerance: float = 0.005) -> Reachability:
        """Whether a workspace posture puts the tray at ``p_goal`` (arm base frame, m).

        Starts from the nearest of ~10^4 sampled workspace postures and refines with bounded least
        squares on position plus the tilt bound; height and radius bounds are checked on the goal.
        """
        p_goal = np.asarray(p_goal, dtype=float).reshape(3)
        cfg = self.config
        radius = float(np.hypot(p_goal[0], p_goal[1]))
        if p_goal[2] < cfg.min_height:
            return Reachability(False, np.inf, np.full(self.robot.n_arm, np.nan),
                                f"goal is {p_goal[2]:.3f} m above the arm base; the rl workspace "
                                f"starts at {cfg.min_height:.3f} m")
        if radius < cfg.min_radius:
            return Reachability(False, np.inf, np.full(self.robot.n_arm, np.nan),
                                f"goal is {radius:.3f} m from the arm's axis; the rl workspace "
                                f"starts at {cfg.min_radius:.3f} m")
        tree, Q = self._cloud
        _, idx = tree.query(p_goal, k=min(5, len(Q)))
        max_tilt = np.radians(cfg.max_tilt_deg)
        best = (np.inf, np.full(self.robot.n_arm, np.nan))

        def residual(q: np.ndarray) -> np.ndarray:
            p, R = self._fk(q)
            tilt = float(tilts_of(np.asarray(R)))
            return np.concatenate([np.asarray(p).ravel() - p_goal, [max(0.0, tilt - max_tilt)]])

        for i in np.atleast_1d(idx):
            sol = least_squares(residual, Q[i], bounds=(self.lower, self.upper), xtol=1e-10)
            r = residual(sol.x)
            dist = float(np.linalg.norm(r[:3])) if r[3] < 1e-3 else np.inf
            if dist < best[0]:
                best = (dist, sol.x)
            if dist <= tolerance:
                return Reachability(True, dist, sol.x)
        dist, q = best
        nearest = float(tree.query(p_goal)[0])
        return Reachability(
            False, min(dist, nearest), q,
            f"no arm posture with the tray level (tilt <= {cfg.max_tilt_deg:g} deg) reaches the "
            f"goal with the base still: the nearest reachable tray position is "
            f"{min(dist, nearest):.3f} m away",
        )
