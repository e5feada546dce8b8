"""The ``rl`` controller: the shipped goal-conditioned SAC policy driving the arm, base still.

The policy decides every ``task.dt`` (0.15625 s) of state time, exactly as in training; between
decisions the controller runs the same joint servo (:class:`controller.rl.servo.JointServo`) at
the control rate, so the arm's joint-rate commands track the policy's joint targets (position
mode: P-control with the velocity and acceleration limits) and the base gets ``(0, 0)``.

Goals are tray positions in the world; the controller converts them to the arm base frame with
the base where it stands and rejects goals the arm cannot reach with the tray level and the base
still (:class:`controller.rl.errors.GoalOutOfReachError`, a ``ValueError`` with the reason).
The goal's yaw is not controlled (the policy places the tray origin only).

Torch and Stable-Baselines3 are the ``rl`` extra: ``controller.rl.policy`` imports without them,
but asking it for :class:`RlController` then raises
:class:`controller.rl.errors.RlExtraMissingError` (an ``ImportError``), which is what the
service's availability check sees.
"""

from __future__ import annotations

import importlib.util
import json
import time
import zipfile
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PositiveFloat

from sloshless.controller.angles import tilt_of
from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Command, ControllerInfo, RobotState
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.controller.payload import Payload
from sloshless.controller.rl.arm_controller import ArmPolicyController
from sloshless.controller.rl.config import ReachTaskConfig
from sloshless.controller.rl.errors import RlExtraMissingError
from sloshless.controller.rl.servo import JointServo
from sloshless.controller.rl.spaces import goal_vector, observation_vector
from sloshless.controller.rl.trained_robot import check_trained_robot
from sloshless.controller.rl.workspace import Workspace

#: The shipped policy, in ``controller/data/policies/``.
SHIPPED_POLICY = "kinova_reach_her.zip"
#: Name of the task/provenance record stored inside a policy zip.
META_NAME = "sloshless.json"


def shipped_policy_path() -> Path:
    """Path of the shipped policy zip."""
    data = resources.files("sloshless.controller.data")
    return Path(str(data.joinpath("policies", SHIPPED_POLICY)))


def missing_extra() -> str | None:
    """Name of the first missing package of the ``rl`` extra, or None when all are present."""
    for name in ("torch", "gymnasium", "stable_baselines3"):
        if importlib.util.find_spec(name) is None:
            return name
    return None


def write_policy_meta(path: str | Path, meta: dict[str, Any]) -> None:
    """Store ``meta`` (the task settings under ``"task"``, plus provenance) in a policy zip."""
    with zipfile.ZipFile(path, "a") as zf:
        if META_NAME in zf.namelist():
            raise ValueError(f"{path} already holds {META_NAME}")
        zf.writestr(META_NAME, json.dumps(meta, indent=1))


def read_policy_meta(path: str | Path) -> dict[str, Any]:
    """The record stored by :func:`write_policy_meta` (empty when absent)."""
    with zipfile.ZipFile(path) as zf:
        if META_NAME not in zf.namelist():
            return {}
        return json.loads(zf.read(META_NAME))


def load_policy(path: str | Path) -> tuple[Any, ReachTaskConfig, dict[str, Any] | None]:
    """Load an SB3 SAC zip for inference (CPU, no replay buffer), the task it was trained on
    and the record of the robot it was trained on (``None``: none recorded,
    :mod:`controller.rl.trained_robot`).

    Raises:
        RlExtraMissingError: torch / SB3 are not installed.
        FileNotFoundError: no such file.
    """
    missing = missing_extra()
    if missing is not None:
        raise RlExtraMissingError(missing)
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"policy: no such file {path}")
    import torch
    from stable_baselines3 import SAC

    torch.set_num_threads(1)
    custom = {"replay_buffer_class": None, "replay_buffer_kwargs": {}, "buffer_size": 1,
              "learning_rate": 0.0, "lr_schedule": lambda _: 0.0}
    meta = read_policy_meta(path)
    train = meta.get("train")
    if train:  # the policy's layers from its record, not unpickled by a module path
        from sloshless.controller.rl.train import TrainConfig

        custom["policy_kwargs"] = TrainConfig.model_validate(train).policy_kwargs()
    model = SAC.load(str(path), device="cpu", custom_objects=custom)
    task = ReachTaskConfig.model_validate(meta.get("task", {}))
    return model, task, meta.get("robot")


@lru_cache(maxsize=4)
def _cached_policy(path: str) -> tuple[Any, ReachTaskConfig, dict[str, Any] | None]:
    return load_policy(path)


class RlControllerConfig(BaseModel):
    """Settings of the ``rl`` controller."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    policy_path: str | None = Field(None, description="SB3 zip; None: the shipped policy")
    reach_tolerance: PositiveFloat = Field(
        0.005, description="largest gap between a goal and the reachable set accepted, m"
    )
    arrived_distance: PositiveFloat | None = Field(
        None, description="distance reported as arrived, m (None: the policy's task threshold)"
    )
    hold_distance: PositiveFloat | None = Field(
        0.005,
        description="goal tolerance, m: once the tray is this close the arm brakes to a stop "
        "(within the acceleration limit) and holds until it is more than the arrived distance "
        "away; None: always follow the policy",
    )


class _RlController(ArmPolicyController):
    """Goal-conditioned SAC policy for the arm; the base stays still.

    Args:
        robot: the robot's kinematics.
        payload: the objects on the tray (a :class:`CupConfig` is a one-cup payload); the
            policy does not use it (kept for the controller protocol).
        config: :class:`RlControllerConfig` or its dict.
    """

    name = "rl"
    config_class = RlControllerConfig

    def __init__(self, robot: RobotModel, payload: Payload | CupConfig,
                 config: Any | None = None) -> None:
        super().__init__(robot, payload, config)
        path = self.config.policy_path or str(shipped_policy_path())
        self.model, self.task, trained_on = _cached_policy(str(Path(path).resolve()))
        check_trained_robot(trained_on, robot, int(np.prod(self.model.action_space.shape)),
                            f"policy {path}", "sloshless rl train --robot FILE")
        self.servo = JointServo(self.task, robot)
        self.workspace = Workspace(self.task.workspace, robot)
        self._arrived = self.config.arrived_distance or self.task.distance_threshold
        self._action = np.zeros(robot.n_arm)
        self._holding = False

    def _start(self, state: RobotState) -> None:
        self._holding = False

    def observation(self, q: np.ndarray, dq: np.ndarray) -> dict[str, np.ndarray]:
        """The policy's observation at arm state ``q`` (rad), ``dq`` (rad/s) for the goal."""
        p, R = self.robot.arm_fk(q, TRAY_FRAME)
        return {
            "observation": observation_vector(q, dq, self.servo.v_max),
            "achieved_goal": goal_vector(p, tilt_of(R)),
            "desired_goal": goal_vector(self._p_goal, 0.0),
        }

    def _step(self, state: RobotState, t0: float) -> Command:
        q = self.servo.unwrap(np.asarray(state.q, dtype=float))
        refused = self._base_moved(state)
        if refused is not None:
            return refused
        h = self._period(state)
        obs = self.observation(q, self._dq)
        dist = float(np.linalg.norm(obs["achieved_goal"][:3] - obs["desired_goal"][:3]))
        hold = self.config.hold_distance
        if hold is not None:
            if dist <= hold:
                self._holding = True
            elif dist > self._arrived:
                self._holding = False
        if self._holding:
            step = self.servo.a_max * h  # brake to a stop within the acceleration limit
            self._dq = self._dq - np.clip(self._dq, -step, step)
            self._t_next = -np.inf  # decide afresh when the hold ends
        else:
            if state.t >= self._t_next - 1e-9:
                action = self.model.predict(obs, deterministic=True)[0]
                self._action = np.asarray(action, dtype=float)
                self._t_next = (state.t if np.isinf(self._t_next) else self._t_next) + self.task.dt
            _, self._dq = self.servo.update(self._action, q, self._dq, h)
        arrived = dist <= self._arrived
        self._info = ControllerInfo(
            status="ok", solve_ms=1e3 * (time.perf_counter() - t0),
            message=f"{'holding' if self._holding else 'arrived' if arrived else 'reaching'}: "
            f"tray {dist:.3f} m from the goal (yaw not controlled by rl)",
        )
        return self._command(self._dq)


def __getattr__(name: str) -> Any:
    """``RlController`` only when the ``rl`` extra is installed (else RlExtraMissingError)."""
    if name == "RlController":
        missing = missing_extra()
        if missing is not None:
            raise RlExtraMissingError(missing)
        return _RlController
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
