"""Goal-conditioned RL for the arm: environments, training, the study and the ``rl`` controller.

Importing this package registers the pybullet environments with gymnasium (string entry points,
so nothing here imports pybullet)::

    import sloshless.controller.rl
    gymnasium.make("sloshless/KinovaReach-v0")
    gymnasium.make("sloshless/KinovaCupReach-v0")
    gymnasium.make("sloshless/WaterCarry-v0")  # the waiter task

(``gymnasium.make("controller.rl:sloshless/KinovaReach-v0")`` imports a top-level
``controller`` first, which only a checkout's root has, not the installed package.)

Torch and Stable-Baselines3 (the ``rl`` extra) are imported only where a policy is trained or
run; without them this package still imports, and :class:`RlController` says the extra is missing.
"""

from __future__ import annotations

from sloshless.controller.rl.config import ReachTaskConfig, ServoConfig, WorkspaceConfig
from sloshless.controller.rl.errors import GoalOutOfReachError, RlExtraMissingError

REACH_ENV_ID = "sloshless/KinovaReach-v0"
CUP_ENV_ID = "sloshless/KinovaCupReach-v0"
WATER_ENV_ID = "sloshless/WaterCarry-v0"


def _register() -> None:
    try:
        import gymnasium
    except ImportError:  # the rl extra is absent: nothing to register
        return
    registered = gymnasium.envs.registry
    if REACH_ENV_ID not in registered:
        gymnasium.register(id=REACH_ENV_ID, entry_point="sloshless.sims.rl_env:KinovaReachEnv")
    if CUP_ENV_ID not in registered:
        gymnasium.register(id=CUP_ENV_ID, entry_point="sloshless.sims.rl_env:KinovaCupReachEnv")
    if WATER_ENV_ID not in registered:
        gymnasium.register(id=WATER_ENV_ID,
                           entry_point="sloshless.sims.rl_water_env:WaterCarryEnv")


_register()

__all__ = [
    "CUP_ENV_ID",
    "REACH_ENV_ID",
    "WATER_ENV_ID",
    "GoalOutOfReachError",
    "ReachTaskConfig",
    "RlExtraMissingError",
    "ServoConfig",
    "WorkspaceConfig",
]
