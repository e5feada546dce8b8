"""The ``rl-wholebody`` controller: a network distilled from the NMPC driving base and arm.

The policy (:class:`controller.rl.water_policy.MlpPolicy`, distilled by DAgger on the twin:
:mod:`sims.wholebody_distill`) decides every control period: it maps
:class:`controller.rl.wholebody.WholeBodyObservation` to an acceleration per velocity input,
which :class:`controller.rl.wholebody.AccelerationChain` reaches within the jerk limits and
integrates into the velocity command, as the NMPC's own chain does. Inference is numpy: no
torch, no solver at run time.

It serves what it was trained for, and says so when asked for anything else (it never drives
blind); each refusal is a :class:`controller.rl.errors.GoalOutOfReachError` (a ``ValueError``)
and changes nothing:

- a goal farther from the base than the training goals were, or at a height outside theirs
  (the policy's ``meta["envelope"]``);
- any obstacle in the scene (it was trained without);
- a payload other than the one it was trained with (one cup of water with at least its
  freeboard and friction).

Obstacles that appear during a goal stop the robot: status ``fallback``, the chain brakes to
rest within its limits, and the goal is left to the loop's supervisor.

Units: m, rad, s; the world frame z up.
"""

from __future__ import annotations

import time
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Command, ControllerInfo, Goal, RobotState
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.payload import Payload, as_payload
from sloshless.controller.rl.errors import GoalOutOfReachError
from sloshless.controller.rl.trained_robot import check_trained_robot
from sloshless.controller.rl.water_policy import MlpPolicy
from sloshless.controller.rl.wholebody import AccelerationChain, WholeBodyObservation

#: The shipped whole-body policy, in ``controller/data/policies/``.
SHIPPED_WHOLEBODY_POLICY = "wholebody_dagger.npz"


def shipped_wholebody_policy_path() -> Path:
    """Path of the shipped whole-body policy."""
    data = resources.files("sloshless.controller.data")
    return Path(str(data.joinpath("policies", SHIPPED_WHOLEBODY_POLICY)))


def unavailable_reason() -> str | None:
    """Why ``rl-wholebody`` cannot serve with its defaults here (None: it can): no shipped
    policy yet. A policy of one's own still runs (``policy_path``)."""
    if shipped_wholebody_policy_path().is_file():
        return None
    return ("no whole-body policy is shipped yet (the distilled ones still spill: "
            "docs/rl/wholebody.md); train one with `sloshless rl distill --env wholebody` and "
            "give it as the controller's policy_path")


class Envelope(BaseModel):
    """What a whole-body policy was trained on (stored in its ``meta["envelope"]``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    max_distance_m: float = Field(gt=0.0, description="farthest goal from the base origin, m "
                                  "(horizontal)")
    z_range: tuple[float, float] = Field(description="the goals' tray heights, m")
    cup: CupConfig = Field(description="the one liquid carried")


class WholeBodyRlConfig(BaseModel):
    """Settings of the ``rl-wholebody`` controller."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    policy_path: str | None = Field(None, description="policy .npz; None: the shipped one")
    distance_margin_m: float = Field(
        0.0, ge=0.0, description="how much farther than the training goals a goal may be, m")


def payload_refusal(payload: Payload, cup: CupConfig) -> str | None:
    """Why ``payload`` is not what a policy trained with ``cup`` carries (None: it is)."""
    objects = payload.objects
    if len(objects) != 1 or not objects[0].liquid:
        return (f"trained with one cup of water, not {len(objects)} object(s) "
                f"({', '.join(payload.names)})")
    got = objects[0].as_cup()
    if got.height - got.fill_height < cup.height - cup.fill_height - 1e-9:
        return (f"trained with {1e3 * (cup.height - cup.fill_height):.0f} mm of freeboard, "
                f"this cup has {1e3 * (got.height - got.fill_height):.0f} mm")
    if got.friction < cup.friction - 1e-9:
        return f"trained with cup friction {cup.friction:g}, this cup has {got.friction:g}"
    if abs(got.radius - cup.radius) > 0.005:
        return f"trained with a cup of radius {cup.radius:g} m, this one is {got.radius:g} m"
    return None


class WholeBodyRlController:
    """The whole-body policy as a controller (see the module).

    Args:
        robot: the robot's kinematics (the policy's robot: checked).
        payload: the objects on the tray (checked against the policy's training payload at
            each goal).
        config: :class:`WholeBodyRlConfig` or its dict.
    """

    name = "rl-wholebody"

    def __init__(self, robot: RobotModel, payload: Payload | CupConfig,
                 config: Any | None = None) -> None:
        self.config = (config if isinstance(config, WholeBodyRlConfig)
                       else WholeBodyRlConfig.model_validate(config or {}))
        if self.config.policy_path is None and unavailable_reason() is not None:
            raise FileNotFoundError(f"rl-wholebody: {unavailable_reason()}")
        path = self.config.policy_path or str(shipped_wholebody_policy_path())
        self.policy = MlpPolicy.load(Path(path).resolve())
        meta = self.policy.meta
        check_trained_robot(meta.get("robot"), robot,
                            self.policy.n_outputs - robot.n_base_inputs,
                            f"whole-body policy {path}",
                            "sloshless rl distill --env wholebody --robot FILE")
        self.robot = robot
        self.payload = as_payload(payload)
        self.envelope = Envelope.model_validate(meta["envelope"])
        self.chain = AccelerationChain(robot, *(np.asarray(meta["limits"][k], float)
                                                for k in ("velocity", "acceleration", "jerk")))
        liquids = self.payload.liquids()
        place = tuple(liquids[0].base[:2]) if liquids else (0.0, 0.0)
        self.features = WholeBodyObservation(robot, self.chain, self.envelope.cup, place)
        if self.features.size != self.policy.n_inputs:
            raise ValueError(f"whole-body policy {path}: {self.policy.n_inputs} inputs, the "
                             f"observation has {self.features.size}")
        self.obstacles: tuple = ()
        self._goal: Goal | None = None
        self._t_last: float | None = None
        self._braking = ""
        self._info = ControllerInfo(status="idle", message="no goal")

    # ------------------------------------------------------------------ what it serves
    def refusal(self, goal: Goal, state: RobotState) -> str | None:
        """Why this policy does not serve ``goal`` from ``state`` (None: it does)."""
        env = self.envelope
        why = payload_refusal(self.payload, env.cup)
        if why is not None:
            return why
        if self.obstacles:
            return (f"trained without obstacles; the scene has {len(self.obstacles)} "
                    "(use nmpc)")
        x, y = (float(v) for v in np.asarray(state.base_pose)[:2])
        d = float(np.hypot(goal.position[0] - x, goal.position[1] - y))
        far = env.max_distance_m + self.config.distance_margin_m
        if d > far:
            return f"{d:.2f} m from the base; trained on goals within {far:.2f} m (use nmpc)"
        lo, hi = env.z_range
        z = float(goal.position[2])
        if not lo - 1e-9 <= z <= hi + 1e-9:
            return f"tray height {z:.2f} m; trained on {lo:.2f} to {hi:.2f} m (use nmpc)"
        return None

    # ------------------------------------------------------------------ protocol
    def set_goal(self, goal: Goal | None, state: RobotState) -> None:
        """Carry the tray to ``goal`` from ``state``; ``None`` brakes to rest and holds.

        Raises:
            GoalOutOfReachError: a goal it was not trained for (the reason; nothing changes).
        """
        if goal is None:
            self._goal = None
            self._info = ControllerInfo(status="idle", message="no goal")
            return
        why = self.refusal(goal, state)
        if why is not None:
            raise GoalOutOfReachError(why, tuple(float(v) for v in goal.position), self.name)
        self._goal = goal
        self._braking = ""
        self.chain.reset(np.concatenate([np.asarray(state.base_twist, float),
                                         np.asarray(state.dq, float)]))
        self.features.reset(state)
        self._t_last = None
        self._info = ControllerInfo(status="ok", message="goal set")

    def set_obstacles(self, obstacles: tuple) -> None:
        """The obstacles as observed: any stops a goal under way (it was trained without)."""
        self.obstacles = tuple(obstacles)
        if self.obstacles and self._goal is not None:
            self._braking = (f"{len(self.obstacles)} obstacle(s) appeared; the {self.name} "
                             "policy was trained without: braking to rest (use nmpc)")

    def step(self, state: RobotState) -> Command:
        """The command for the next control period; never raises (a failure brakes)."""
        t0 = time.perf_counter()
        h = 0.01 if self._t_last is None else float(np.clip(state.t - self._t_last, 1e-3, 0.05))
        self._t_last = float(state.t)
        try:
            self.features.update_water(state)
            if self._goal is None or self._braking:
                return self._brake(h, t0, self._braking or "no goal: braking to rest",
                                   "fallback" if self._braking else "idle")
            obs = self.features(state, self._goal)
            acc = self.policy(obs) * self.chain.acc_max
            self.chain.advance(self.chain.jerk_towards(acc, h), h)
            self._info = ControllerInfo(
                status="ok", solve_ms=1e3 * (time.perf_counter() - t0),
                message=f"carrying: tray {self.features.distance_m:.3f} m from the goal, water "
                f"{self.features.water.sim.angle_deg:.1f} deg")
            return self.chain.command()
        except Exception as exc:  # never raise from the loop: brake and say why
            self._braking = f"{type(exc).__name__}: {exc}"
            return self._brake(h, t0, self._braking, "failed")

    def _brake(self, h: float, t0: float, message: str, status: str) -> Command:
        ch = self.chain
        ch.advance(ch.jerk_towards(-ch.nu / max(h, 1e-3), h), h)
        self._info = ControllerInfo(status=status, message=message,
                                    solve_ms=1e3 * (time.perf_counter() - t0))
        return ch.command()

    @property
    def info(self) -> ControllerInfo:
        """Status of the last step."""
        return self._info
