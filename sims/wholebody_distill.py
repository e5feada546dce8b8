"""DAgger on the twin: the NMPC distilled into the whole-body policy (``rl-wholebody``).

Every round rolls seeded random goals out on the twin through the one loop
(:func:`sims.runner.run_scenario`), as ``sloshless bench goals`` does: starts and goals anywhere
in the 6 x 6 m arena (:func:`sims.goals_bench.random_scenarios`), the default cup. The
controller in the loop is a :class:`DaggerMix`: each tick the NMPC (the teacher, planning
with a margin for the student's errors: :attr:`WholeBodyDistillConfig.teacher`) decides from
the state as it is; what is sent is its command in round 0 and, in round ``k``, with
probability ``beta ** k``, else the student's; the teacher's command chain then follows what
was sent (:meth:`NmpcController.follow_jerk`), so its next decision is again from the robot's
state. Every tick the teacher served is recorded as ``(observation, teacher action)``; the
teacher's action is the acceleration its chain reaches by the next tick, the student's action
space (:class:`controller.rl.wholebody.AccelerationChain`). After each round the network is
refitted on all the data (Ross et al., AISTATS 2011). The student is judged by its own
rollouts (:func:`evaluate_wholebody`): the teacher is never inside the shipped policy.

Torch (the ``rl`` extra) fits the network, one thread; the result is an
:class:`controller.rl.water_policy.MlpPolicy` whose ``meta`` holds the envelope it serves
(:class:`controller.rl.wholebody_controller.Envelope`), the chain's limits, the robot and
every round's numbers.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from pydantic import Field, PositiveFloat, PositiveInt, field_validator

from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Command, ControllerInfo, Goal, RobotState
from sloshless.controller.kinematics import RobotModel, default_model
from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.rl.distill import DaggerConfig, close_round, network
from sloshless.controller.rl.trained_robot import robot_record
from sloshless.controller.rl.water_policy import MlpPolicy
from sloshless.controller.rl.wholebody import AccelerationChain, WholeBodyObservation
from sloshless.sims.goals_bench import HALF_SIDE, Z_RANGE, random_scenarios
from sloshless.sims.loop import Scene, build_controller
from sloshless.sims.runner import RunResult, run_scenario


class WholeBodyDistillConfig(DaggerConfig):
    """Settings of a whole-body DAgger run."""

    rounds: PositiveInt = Field(6, le=100, description="DAgger rounds after the teacher's")
    episodes: PositiveInt = Field(30, description="random goals rolled out per round")
    beta: float = Field(0.6, ge=0.0, le=1.0,
                        description="teacher's share in round k is beta ** k")
    epochs: PositiveInt = Field(20, description="passes over the data per round")
    timeout_s: PositiveFloat = Field(
        8.0, description="time per training goal, s (the NMPC's longest is under 5 s)")
    teacher: dict[str, Any] = Field(
        {"robust": {"fill_m": 0.01}},
        description="the NMPC teacher's settings (NmpcConfig fields): by default it plans "
        "every cup 1 cm fuller than it is, so that the student's errors have room before the "
        "water reaches the rim")


    @field_validator("teacher")
    @classmethod
    def _teacher_is_an_nmpc_config(cls, v: dict[str, Any]) -> dict[str, Any]:
        NmpcConfig.model_validate(v)  # its error names the field
        return v


class DaggerMix:
    """The teacher and the student in one controller (module docstring).

    Anything the loop asks of a controller besides :meth:`set_goal` and :meth:`step` (the
    reach tolerance, obstacles, the prepared tick) goes to the teacher.

    Args:
        teacher: the NMPC.
        student: the current policy (None: the teacher alone).
        share: the teacher's probability of being sent, per tick.
        chain, features: the student's chain and observation (sized for the robot).
        rng: draws who is sent.
    """

    name = "nmpc"

    def __init__(self, teacher: Any, student: MlpPolicy | None, share: float,
                 chain: AccelerationChain, features: WholeBodyObservation,
                 rng: np.random.Generator) -> None:
        self.teacher, self.student, self.share = teacher, student, share
        self.chain, self.features, self.rng = chain, features, rng
        self.X: list[np.ndarray] = []
        self.Y: list[np.ndarray] = []
        self.student_ticks = 0
        self._goal: Goal | None = None
        teacher.reset()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.teacher, name)

    @property
    def info(self) -> ControllerInfo:
        return self.teacher.info

    def set_goal(self, goal: Goal | None, state: RobotState) -> None:
        self.teacher.set_goal(goal, state)
        self._goal = goal
        if goal is not None:
            self.features.reset(state)

    def step(self, state: RobotState) -> Command:
        self.features.update_water(state)
        cmd = self.teacher.step(state)
        period = self.teacher.last_period()
        if self._goal is None or period is None or self.teacher.info.status != "ok":
            return cmd
        nu0, acc0, _, acc1, tau = period
        ch = self.chain
        ch.nu, ch.acc = nu0, acc0
        obs = self.features(state, self._goal)
        self.X.append(obs)
        self.Y.append(ch.action_of(acc1))
        if self.student is None or self.rng.random() < self.share:
            return cmd
        self.student_ticks += 1
        jerk = ch.jerk_towards(self.student(obs) * ch.acc_max, tau)
        self.teacher.follow_jerk(jerk)
        _, _, ch.nu, ch.acc, _ = self.teacher.last_period()
        return ch.command()


def envelope_of(robot: RobotModel) -> dict[str, Any]:
    """The goals the training draws (:func:`sims.goals_bench.random_scenarios`): within the
    arena's diagonal of the base, at the shelves' heights, with the default cup."""
    shoulder, reach = robot.arm_reach()
    far = math.hypot(2 * HALF_SIDE, 2 * HALF_SIDE) if robot.base_motion.moves else \
        float(math.hypot(shoulder[0], shoulder[1]) + reach)
    return {"max_distance_m": far, "z_range": list(Z_RANGE),
            "cup": CupConfig().model_dump(mode="json")}


def distill_wholebody(config: WholeBodyDistillConfig, robot: RobotModel | None = None,
                      log: Callable[[str], None] = print, meta: dict[str, Any] | None = None,
                      checkpoint: Callable[[MlpPolicy], None] | None = None
                      ) -> tuple[MlpPolicy, list[dict[str, Any]]]:
    """Run DAgger on the twin (module docstring); the student after the last round and one
    record per round. ``checkpoint`` is given the student after every round."""
    import torch

    torch.set_num_threads(1)
    torch.manual_seed(config.seed)
    robot = robot or default_model()
    rng = np.random.default_rng(config.seed)
    chain = AccelerationChain(robot)
    cup = CupConfig()
    features = WholeBodyObservation(robot, chain, cup)
    net = network(features.size, chain.n, config.hidden)
    record = {
        "distill": config.model_dump(mode="json"), "robot": robot_record(robot),
        "envelope": envelope_of(robot),
        "limits": {"velocity": chain.nu_max.tolist(), "acceleration": chain.acc_max.tolist(),
                   "jerk": chain.jerk_max.tolist()},
        **(meta or {})}
    X: list[np.ndarray] = []
    Y: list[np.ndarray] = []
    student: MlpPolicy | None = None
    history: list[dict[str, Any]] = []
    teacher = None
    t0 = time.perf_counter()
    for k in range(config.rounds + 1):
        share = config.beta ** k
        reached = spilled = ticks = student_ticks = 0
        for sc in random_scenarios(config.episodes, 1_000 * (config.seed + 1) + k, robot,
                                   config.timeout_s):
            if teacher is None:
                teacher = build_controller("nmpc", robot, Scene.from_scenario(sc),
                                           config.teacher)
            mix = DaggerMix(teacher, student, share, chain, features, rng)
            r = run_scenario(sc, robot=robot, controller=mix)
            X += mix.X
            Y += mix.Y
            ticks += len(mix.X)
            student_ticks += mix.student_ticks
            reached += bool(r.goals[0].reached)
            spilled += bool(r.spilled)
        row = {"round": k, "teacher_share": share, "samples": len(X),
               "student_ticks": student_ticks / max(ticks, 1),
               "rollout_reached": reached / config.episodes,
               "rollout_spilled": spilled / config.episodes}
        student = close_round(net, X, Y, config, rng, record, row, history, t0, checkpoint)
        log(f"round {k}: teacher {share:.2f}, {len(X)} samples, reached {reached}/"
            f"{config.episodes}, spilled {spilled}, loss {row['loss']:.2e}, {row['wall_s']} s")
    assert student is not None
    return student, history


def evaluate_wholebody(policy_path: str, n: int, seed: int, robot: RobotModel | None = None,
                       nmpc: bool = True,
                       progress: Callable[[int, RunResult], None] | None = None
                       ) -> dict[str, Any]:
    """The whole-body policy on ``n`` seeded random goals (:func:`sims.goals_bench.
    random_scenarios`, ``bench goals``' own) through the one loop, and the NMPC on the same
    goals: reached (the loop's criterion), spills, slip, the reach times and their ratio, the
    policy's inference time (:func:`inference_ms`). The policy is one controller for every goal
    (all carry the default cup; each goal resets its chain and water)."""
    robot = robot or default_model()
    rows = []
    student = None
    for i, sc in enumerate(random_scenarios(n, seed, robot)):
        if student is None:
            student = build_controller("rl-wholebody", robot, Scene.from_scenario(sc),
                                       {"policy_path": policy_path})
        r = run_scenario(sc, "rl-wholebody", robot=robot, controller=student)
        row = {"scenario": sc.name, "reached": r.goals[0].reached, "time_s": r.goals[0].time_s,
               "spilled": r.spilled, "slip_m": r.max_cup_slip_m, "fell": r.cup_fell,
               "stop_reason": r.stop_reason, "pos_err_m": r.goals[0].pos_err_m,
               "message": r.goals[0].message}
        if nmpc:
            m = run_scenario(sc, "nmpc", robot=robot)
            row.update(nmpc_reached=m.goals[0].reached, nmpc_time_s=m.goals[0].time_s,
                       nmpc_spilled=m.spilled)
        rows.append(row)
        if progress is not None:
            progress(i, r)
    both = [r for r in rows if r["reached"] and r.get("nmpc_reached")]
    times = [r["time_s"] for r in rows if r["reached"]]
    out: dict[str, Any] = {
        "n": n, "seed": seed, "reached": sum(r["reached"] for r in rows),
        "spilled": sum(r["spilled"] for r in rows), "fell": sum(r["fell"] for r in rows),
        "max_slip_m": max(r["slip_m"] for r in rows),
        "time_s_p50": float(np.median(times)) if times else None,
        "inference_ms_p50": inference_ms(student.policy),
    }
    if nmpc:
        out["nmpc_reached"] = sum(bool(r["nmpc_reached"]) for r in rows)
        out["nmpc_spilled"] = sum(r["nmpc_spilled"] for r in rows)
        out["nmpc_time_s_p50_same_goals"] = (float(np.median([r["nmpc_time_s"] for r in both]))
                                             if both else None)
        out["time_s_p50_same_goals"] = (float(np.median([r["time_s"] for r in both]))
                                        if both else None)
        out["time_ratio_p50"] = (out["time_s_p50_same_goals"] / out["nmpc_time_s_p50_same_goals"]
                                 if both else None)
    out["per_goal"] = rows
    return out


def inference_ms(policy: MlpPolicy, calls: int = 2000) -> float:
    """The policy's forward pass on one observation (seeded normal numbers), p50 over
    ``calls`` (ms, this CPU)."""
    rng = np.random.default_rng(0)
    x = rng.standard_normal(policy.n_inputs)
    times = []
    for _ in range(calls):
        t = time.perf_counter()
        policy(x)
        times.append(time.perf_counter() - t)
    return 1e3 * float(np.median(times))
