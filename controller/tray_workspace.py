"""The box the tray may occupy on a robot: its arm's level-tray reach, above its base, derived
from the robot description alone (the NMPC's ``limits.workspace_lower``/``upper`` default).

Frame: ``base_link`` (x forward, z up, on the ground under the base's centre; a fixed base's
is its table top under the arm). Units: m.

The derivation, the same for every arm:

1. :data:`SAMPLES` postures drawn uniformly in the joint limits (a continuous joint over one
   turn), from a fixed seed: the same box on every run.
2. Each levelled by :data:`LEVEL_STEPS` damped Gauss-Newton steps on the tray normal's tilt
   (within the joint limits); those left within :data:`LEVEL_TOLERANCE_DEG` of level are the
   postures that can carry a cup.
3. Of those, the tray origins ahead of the arm's root along the side the home posture holds
   the tray on (reaching back over the root would pass the tray over the arm's own shoulder,
   which no constraint models) and clear of the base's top by the tray's thickness plus the drop
   of its corner at a waiter's tilt of :data:`CARRY_TILT_DEG`.
4. The box holds :data:`COVERAGE` of them on each axis (the quantiles either side), and the
   tray at home.

On the default robot (Jackal + Jaco2) this gives about x 0.105-1.09, y -0.94-0.95,
z 0.355-1.25 m, containing every posture its arm turns the tray through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from sloshless.controller.robot_description import TRAY_FRAME, RobotDescription

#: postures sampled
SAMPLES = 8192
#: Gauss-Newton steps levelling each posture
LEVEL_STEPS = 5
#: a levelled posture counts within this tilt of the tray normal from vertical, deg
LEVEL_TOLERANCE_DEG = 1.0
#: the tray's tilt when it is carried hard (its corner's drop sets the clearance above the
#: base), deg
CARRY_TILT_DEG = 15.0
#: damping of the levelling steps (on J J^T, dimensionless: the normal's tilt per rad)
DAMPING = 1e-4
#: the share of the level tray origins the box holds on each axis
COVERAGE = 0.98
#: the sampling's seed
SEED = 0


@dataclass(frozen=True)
class TrayWorkspace:
    """An axis-aligned box of the tray origin in ``base_link``, m.

    Attributes:
        lower: the lower corner (x, y, z).
        upper: the upper corner (x, y, z).
        samples: how many level-tray postures it was drawn from.
    """

    lower: tuple[float, float, float]
    upper: tuple[float, float, float]
    samples: int

    def contains(self, p: np.ndarray | tuple[float, ...]) -> bool:
        """Whether the point ``p`` (m, ``base_link``) lies in the box."""
        a = np.asarray(p, float)
        return bool(np.all(a >= self.lower) and np.all(a <= self.upper))


def _joint_box(description: RobotDescription) -> tuple[np.ndarray, np.ndarray]:
    """The joint ranges sampled (rad): each joint's limits, one turn for a continuous one."""
    lo, hi = np.array(description.lower, float), np.array(description.upper, float)
    free = ~(np.isfinite(lo) & np.isfinite(hi))
    lo[free], hi[free] = -math.pi, math.pi
    return lo, hi


def _levelled(description: RobotDescription, Q: np.ndarray, lo: np.ndarray, hi: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """``(p, tilt)``: the tray origins (m, ``base_link``, one row per posture) and tilts (rad)
    of the postures ``Q`` (one per row) after :data:`LEVEL_STEPS` damped Gauss-Newton steps
    that turn the tray normal towards vertical, each kept within ``lo``, ``hi``."""
    n = description.n_arm
    q = ca.SX.sym("q", n)
    T = description.casadi_fk(TRAY_FRAME)(q)
    normal = T[:3, 2]
    fn = ca.Function("level", [q], [normal, ca.jacobian(normal, q), T[:3, 3]]).map(Q.shape[0])
    up = np.array([0.0, 0.0, 1.0])
    for _ in range(LEVEL_STEPS):
        normal_, J_, _p = fn(Q.T)
        e = up - np.asarray(normal_).T  # samples x 3
        J = np.asarray(J_).reshape(3, Q.shape[0], n).transpose(1, 0, 2)  # samples x 3 x n
        JJt = J @ J.transpose(0, 2, 1) + DAMPING * np.eye(3)
        Q = np.clip(Q + (J.transpose(0, 2, 1) @ np.linalg.solve(JJt, e[:, :, None]))[:, :, 0],
                    lo, hi)
    normal_, _J, p_ = fn(Q.T)
    tilt = np.arccos(np.clip(np.asarray(normal_)[2], -1.0, 1.0))
    return np.asarray(p_).T, tilt


@lru_cache(maxsize=16)
def tray_workspace(description: RobotDescription) -> TrayWorkspace:
    """The robot's tray box (module docstring), computed once per description.

    Raises:
        ValueError: no sampled posture holds the tray level above the base (the arm cannot
            carry a tray: names the robot).
    """
    lo, hi = _joint_box(description)
    rng = np.random.default_rng(SEED)
    p, tilt = _levelled(description, rng.uniform(lo, hi, (SAMPLES, description.n_arm)), lo, hi)
    home = description.home_tray_pose()[:3, 3]
    root = description.T_base_root[:3, 3]
    forward = 1.0 if home[0] >= root[0] else -1.0
    length, width, thickness = description.spec.tray.size
    # the base body's top (a fixed base: its table, base_link's plane, unless the file gives a
    # height), cleared by the tray's thickness and its corner's drop at the carrying tilt
    floor = (float(description.spec.base.height) + thickness
             + 0.5 * math.hypot(length, width) * math.sin(math.radians(CARRY_TILT_DEG)))
    keep = ((tilt <= math.radians(LEVEL_TOLERANCE_DEG)) & (forward * (p[:, 0] - root[0]) >= 0.0)
            & (p[:, 2] >= floor))
    level = p[keep]
    if level.shape[0] < 10:
        raise ValueError(f"robot {description.name!r}: its arm holds the tray level above the "
                         f"base in {level.shape[0]} of {SAMPLES} sampled postures; it cannot "
                         "carry a tray")
    tail = 0.5 * (1.0 - COVERAGE)
    lower = np.minimum(np.quantile(level, tail, axis=0), home)
    upper = np.maximum(np.quantile(level, 1.0 - tail, axis=0), home)
    return TrayWorkspace(tuple(float(v) for v in lower), tuple(float(v) for v in upper),
                         int(level.shape[0]))
