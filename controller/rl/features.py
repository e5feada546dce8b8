"""The policy's input layer: the dict observation flattened, plus the scaled goal error.

SB3's default ``CombinedExtractor`` concatenates ``observation``, ``achieved_goal`` and
``desired_goal``. :class:`GoalErrorExtractor` appends ``error_scale * (desired - achieved)``
(position part, m, and tilt part, rad), so that the few centimetres that decide success are
numbers of order one instead of small differences of two inputs of order one. It adds no
parameters; both methods of the study use it, so the comparison stays like for like.

Torch is imported when available only (the ``rl`` extra); without it this module still imports,
and the class cannot be instantiated.
"""

from __future__ import annotations

try:
    import torch as th
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
except ImportError:  # pragma: no cover - exercised only without the rl extra
    th = None
    BaseFeaturesExtractor = object  # type: ignore[assignment,misc]


class GoalErrorExtractor(BaseFeaturesExtractor):  # type: ignore[misc]
    """Features ``[observation, achieved_goal, desired_goal, error_scale * (desired - achieved)]``.

    Args:
        observation_space: the goal-env dict space.
        error_scale: factor on the goal error (1/m for the position, 1/rad for the tilt).
    """

    def __init__(self, observation_space, error_scale: float = 10.0) -> None:
        if th is None:
            raise ImportError("GoalErrorExtractor needs torch (the 'rl' extra)")
        goal_dim = observation_space["desired_goal"].shape[0]
        obs_dim = observation_space["observation"].shape[0]
        super().__init__(observation_space, features_dim=obs_dim + 3 * goal_dim)
        self.error_scale = float(error_scale)

    def forward(self, observations):
        achieved = observations["achieved_goal"]
        desired = observations["desired_goal"]
        error = self.error_scale * (desired - achieved)
        return th.cat([observations["observation"], achieved, desired, error], dim=1)

