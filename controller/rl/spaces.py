"""What the policy sees and how it is rewarded: the goal-env vectors of the reaching task.

The dict observation follows gymnasium's goal-env convention (SB3's ``HerReplayBuffer`` needs it):

- ``observation`` (``3 n``, float32, :func:`observation_dim`, for an arm of ``n`` joints):
  ``sin q`` (n), ``cos q`` (n), ``dq / v_max`` (n). sin/cos makes the continuous joints seamless
  and is unique for the revolute ones too. ``v_max`` are the servo's velocity limits, so rates lie
  in [-1, 1].
- ``achieved_goal`` (4, float32): tray frame origin in the arm base frame (m, 3) and the tilt
  (rad, 1): the tray's in the reach task, the cup's in the cup task (its axis from vertical).
- ``desired_goal`` (4, float32): target tray position (m, 3) and target tilt (rad), 0 at run time.

For the Jaco2 these are the seed's 16 numbers (six angles, six rates, target position, cup
tilt), with the angles as sin/cos and the achieved tray position added so that hindsight
relabelling can work.
The tilt lives in the goals, not in ``observation``, because the reward depends on it: SB3's HER
recomputes rewards from (achieved_goal, desired_goal) only.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sloshless.controller.rl.config import ReachTaskConfig

#: Entries per arm joint in ``observation``: its angle's sine and cosine, and its rate.
OBS_PER_JOINT = 3
GOAL_DIM = 4


def observation_dim(n_arm: int) -> int:
    """Size of ``observation`` for an arm of ``n_arm`` joints."""
    return OBS_PER_JOINT * n_arm


def observation_vector(q: np.ndarray, dq: np.ndarray, v_max: np.ndarray) -> np.ndarray:
    """``observation`` of joint angles ``q`` (rad) and rates ``dq`` (rad/s)."""
    q = np.asarray(q, dtype=float)
    rates = np.clip(np.asarray(dq, dtype=float) / v_max, -1.0, 1.0)
    return np.concatenate([np.sin(q), np.cos(q), rates]).astype(np.float32)


def goal_vector(p: np.ndarray, tilt: float) -> np.ndarray:
    """Goal-space vector of a tray position (m, arm base frame) and a tilt (rad)."""
    return np.concatenate([np.asarray(p, dtype=float).reshape(3), [float(tilt)]]).astype(np.float32)


def goal_distance(achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
    """Euclidean distance of the position parts, m; works on single goals and batches."""
    a = np.asarray(achieved_goal, dtype=np.float64)
    d = np.asarray(desired_goal, dtype=np.float64)
    return np.linalg.norm(a[..., :3] - d[..., :3], axis=-1)


def compute_reward(
    achieved_goal: np.ndarray,
    desired_goal: np.ndarray,
    info: Any,
    task: ReachTaskConfig,
) -> np.ndarray | float:
    """Reward of achieved vs desired goals, vectorised over leading batch dimensions.

    ``sparse``: ``-1`` when the distance exceeds ``distance_threshold``, else ``0``;
    ``continuous``: ``-distance`` (m). Both minus ``tilt_weight * |tilt - target tilt|`` (rad).
    ``info`` is unused (accepted for the goal-env signature). Returns a float for one goal and a
    float64 array for a batch.
    """
    del info
    d = goal_distance(achieved_goal, desired_goal)
    if task.reward_type == "sparse":
        r = -(d > task.distance_threshold).astype(np.float64)
    else:
        r = -d
    if task.tilt_weight > 0.0:
        a = np.asarray(achieved_goal, dtype=np.float64)
        g = np.asarray(desired_goal, dtype=np.float64)
        r = r - task.tilt_weight * np.abs(a[..., 3] - g[..., 3])
    if np.ndim(r) == 0:
        return float(r)
    return r
