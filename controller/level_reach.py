"""Whether the arm can carry the tray level from its posture to a goal, and the posture there.

An arm on a fixed base reaches a goal only within the branch of inverse kinematics it is in: a
six-joint arm has up to eight postures holding the tray at one pose (shoulder, elbow and wrist
each one way or the other), and going from one to another with the tray level means passing
through a singular posture, which the NMPC, a local method, does not plan. So a goal inside the
arm's reach sphere may still be out of its reach: the table UR5e's high goals need its wrist the
other way round.

:func:`level_reach` follows the straight line from the tray's pose now to the goal's (position,
and heading about world z, the tray level all along) with the arm's inverse kinematics, each
step from the last (damped least squares, within the joint limits), as the NMPC's own motion
would. It reports whether the line reaches the goal, where it stops if not and why, and the
posture at the goal: the NMPC's posture reference for the goal. Any serial arm, from the robot
description: a redundant arm's steps are the least joint motion.

Units: m, rad; world frame (z up), the base where it stands.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from sloshless.controller.angles import wrap_angle, yaw_of
from sloshless.controller.interface import GoalTolerance
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel, damped_least_squares

#: Longest step along the line: of the tray's position (m) and of its heading (rad).
STEP_M = 0.02
STEP_RAD = 0.05
#: Damped least-squares iterations per step along the line, and at its end.
ITERATIONS = 12
FINAL_ITERATIONS = 40
#: A step has converged within this pose error (m; rad).
CONVERGED = 1e-6
#: Damping of the least-squares steps (m, rad): it carries the arm through a singularity on the
#: line (a wrist passing straight) at the cost of a pose error there, as the NMPC's own soft
#: tracking does.
DAMPING = 1e-2


@dataclass(frozen=True)
class LevelReach:
    """What :func:`level_reach` found.

    Attributes:
        reached: the line reaches the goal within ``tolerance``, the tray within it of level
            all along, the joints within their limits, the posture at the goal clear of a
            singularity.
        q: the posture at the goal (reached), else where the line stopped, rad.
        fraction: how far along the line it got, 0 to 1.
        short_m: how far the tray is from the goal there, m.
        reason: why it stopped ("" if reached), for a refusal's message.
    """

    reached: bool
    q: np.ndarray
    fraction: float
    short_m: float
    reason: str


def _level(yaw: float) -> np.ndarray:
    """The level tray's orientation with heading ``yaw`` (rad) in the world."""
    return Rotation.from_euler("z", yaw).as_matrix()


def level_reach(robot: RobotModel, base_pose: Sequence[float], q: Sequence[float],
                goal_position: Sequence[float], goal_yaw: float, manipulability_min: float,
                tolerance: GoalTolerance | None = None) -> LevelReach:
    """Follow the straight line from the tray's pose in posture ``q`` (rad) to the goal
    (``goal_position`` m, ``goal_yaw`` rad, world), the tray level and its heading turning
    evenly, with the base at ``base_pose`` ``(x, y, yaw)``; see the module.

    Args:
        manipulability_min: the NMPC's bound on det J J^T of the tip
            (``limits.manipulability_min``), which the posture at the goal must keep.
        tolerance: how near the goal counts as there, and how far from level and from the
            line's heading the tray may be on the way (default: :class:`GoalTolerance`'s).
    """
    tol = tolerance or GoalTolerance()
    tol_p, tol_r = tol.position_m, math.radians(min(tol.yaw_deg, tol.level_deg))
    base = [float(v) for v in base_pose]
    q = np.asarray(q, dtype=float).copy()
    lo, hi = robot.lower, robot.upper
    goal = np.asarray(goal_position, dtype=float)
    p0, R0 = robot.frame_pose(base, q, TRAY_FRAME)
    yaw0 = yaw_of(R0)
    turn = wrap_angle(float(goal_yaw) - yaw0)
    n = max(1, math.ceil(max(np.linalg.norm(goal - p0) / STEP_M, abs(turn) / STEP_RAD)))
    nb = robot.n_base_inputs

    def error(q: np.ndarray, p_t: np.ndarray, R_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The tray's pose error at ``q`` (position m, rotation vector rad) and its position."""
        p, R = robot.frame_pose(base, q, TRAY_FRAME)
        return np.concatenate([p_t - p, Rotation.from_matrix(R_t @ R.T).as_rotvec()]), p

    for k in range(1, n + 1):
        f = k / n
        p_t, R_t = p0 + f * (goal - p0), _level(yaw0 + f * turn)
        for _ in range(ITERATIONS if k < n else FINAL_ITERATIONS):
            err, p = error(q, p_t, R_t)
            if np.max(np.abs(err)) < CONVERGED:
                break
            J = robot.whole_body_jacobian(base, q, TRAY_FRAME)[:, nb:]
            q = np.clip(q + damped_least_squares(J, err, DAMPING), lo, hi)
        else:  # the last step's posture, not yet measured
            err, p = error(q, p_t, R_t)
        e_p, e_r = float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))
        if e_p > tol_p or e_r > tol_r:
            at_limit = [robot.joint_names[i] for i in np.flatnonzero((q <= lo) | (q >= hi))]
            if at_limit:
                why = (f"{', '.join(at_limit)} at {'its' if len(at_limit) == 1 else 'their'} "
                       "limit")
            else:
                why = (f"the arm cannot hold the tray there ({1000 * e_p:.0f} mm, "
                       f"{math.degrees(e_r):.1f} deg off)")
            return LevelReach(False, q, (k - 1) / n, float(np.linalg.norm(goal - p)), why)
    manip = robot.manipulability(q, robot.ee_frame)
    short = float(np.linalg.norm(goal - p))
    if manip < manipulability_min:
        return LevelReach(False, q, 1.0, short,
                          f"the arm at a singularity there (manipulability {manip:.2g}, below "
                          f"{manipulability_min:.2g})")
    return LevelReach(True, q, 1.0, short, "")
