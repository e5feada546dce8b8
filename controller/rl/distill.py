"""DAgger: distil the waiter teacher into the water policy on the water environment.

Round 0 rolls the teacher (:class:`controller.rl.waiter_teacher.WaiterTeacher`) out on seeded
episodes of the kinematic water environment and records ``(observation, teacher action)``.
Every later round rolls the *student* out (the teacher takes over each step with probability
``beta ** round``), labels every state the student visited with the teacher's action, adds them
to the data and refits the network on all of it (Ross et al., "A Reduction of Imitation Learning
and Structured Prediction to No-Regret Online Learning", AISTATS 2011). The student is judged by
its own rollouts: the teacher is never inside the shipped policy.

Torch (the ``rl`` extra) fits the network, one thread; the result is an
:class:`controller.rl.water_policy.MlpPolicy`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from pydantic import Field, PositiveFloat, PositiveInt

from sloshless.controller.kinematics import RobotModel
from sloshless.controller.rl.trained_robot import robot_record
from sloshless.controller.rl.waiter_teacher import WaiterGains, WaiterTeacher
from sloshless.controller.rl.water_policy import MlpPolicy
from sloshless.controller.rl.water_task import WaterTaskConfig
from sloshless.controller.validation import FrozenModel


class DaggerConfig(FrozenModel):
    """What every DAgger run sets: its rounds, the teacher's share and how the network is fitted
    (:func:`fit_network`). The water's and the whole body's runs extend it."""

    rounds: PositiveInt = Field(8, le=100, description="DAgger rounds after the teacher's")
    episodes: PositiveInt = Field(40, description="episodes rolled out per round")
    beta: float = Field(0.7, ge=0.0, le=1.0,
                        description="teacher's share in round k is beta ** k")
    hidden: tuple[PositiveInt, ...] = Field((256, 256), description="hidden layer widths")
    epochs: PositiveInt = Field(30, description="passes over the data per round")
    batch_size: PositiveInt = Field(512, description="minibatch size")
    learning_rate: PositiveFloat = Field(1e-3, description="Adam step size")
    seed: int = Field(0, description="seeds the episodes, the network and the batches")


class DistillConfig(DaggerConfig):
    """Settings of the water policy's DAgger run."""

    episode_steps: PositiveInt = Field(
        300, description="steps per training episode (6 s at 0.02 s: the move and the hold)")
    task: WaterTaskConfig = Field(WaterTaskConfig(), description="the water task")
    teacher: WaiterGains = Field(WaiterGains(), description="the teacher's gains")


def fit_network(net: Any, X: np.ndarray, Y: np.ndarray, config: DaggerConfig,
                rng: np.random.Generator) -> float:
    """Fit ``net`` to ``(X, Y)`` by MSE with Adam: ``config.epochs`` passes of minibatches of
    ``config.batch_size`` at ``config.learning_rate``; the last minibatch's loss."""
    import torch

    opt = torch.optim.Adam(net.parameters(), lr=config.learning_rate)
    Xt, Yt = torch.as_tensor(X), torch.as_tensor(Y)
    loss = torch.tensor(0.0)
    for _ in range(config.epochs):
        order = rng.permutation(len(X))
        for i in range(0, len(X), config.batch_size):
            idx = torch.as_tensor(order[i:i + config.batch_size])
            loss = torch.mean((net(Xt[idx]) - Yt[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
    return float(loss.item())


def network(n_in: int, n_out: int, hidden: tuple[int, ...]) -> Any:
    """A torch MLP: ReLU hidden layers of the widths ``hidden``, a tanh output (float64)."""
    import torch

    layers: list[Any] = []
    width = n_in
    for h in hidden:
        layers += [torch.nn.Linear(width, h), torch.nn.ReLU()]
        width = h
    layers += [torch.nn.Linear(width, n_out), torch.nn.Tanh()]
    return torch.nn.Sequential(*layers).double()


def as_policy(net: Any, meta: dict[str, Any]) -> MlpPolicy:
    """The numpy policy of a :func:`network`, with its record ``meta``."""
    linear = [m for m in net if hasattr(m, "weight")]
    return MlpPolicy([(m.weight.detach().numpy().copy(), m.bias.detach().numpy().copy())
                      for m in linear], meta)


def close_round(net: Any, X: list[np.ndarray], Y: list[np.ndarray], config: DaggerConfig,
                rng: np.random.Generator, record: dict[str, Any], row: dict[str, Any],
                history: list[dict[str, Any]], t0: float,
                checkpoint: Callable[[MlpPolicy], None] | None) -> MlpPolicy:
    """End a DAgger round: refit ``net`` on all the data ``(X, Y)``; ``row`` (the round's own
    figures) gains the last minibatch's ``loss`` and the ``wall_s`` since ``t0``
    (``time.perf_counter``) and joins ``history``; the student, with ``record`` and the
    history as its meta, is given to ``checkpoint`` and returned."""
    row["loss"] = fit_network(net, np.array(X), np.array(Y), config, rng)
    row["wall_s"] = round(time.perf_counter() - t0, 1)
    history.append(row)
    student = as_policy(net, record)
    student.meta["history"] = list(history)
    if checkpoint is not None:
        checkpoint(student)
    return student


def rollout(env: Any, teacher: WaiterTeacher, student: MlpPolicy | None, share: float,
            seed: int, rng: np.random.Generator) -> tuple[list[np.ndarray], list[np.ndarray],
                                                          dict[str, Any]]:
    """One episode driven by the student (the teacher with probability ``share`` per step);
    every state visited labelled with the teacher's action. Returns the observations, the
    labels and the last ``info``."""
    obs, info = env.reset(seed=seed)
    X, Y = [], []
    done = False
    while not done:
        q, dq = env.joint_state
        label = teacher.action(q, dq, env.joint_acceleration, env.goal)
        X.append(obs["observation"].astype(np.float64))
        Y.append(label)
        use_teacher = student is None or rng.random() < share
        action = label if use_teacher else student(obs["observation"])
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    return X, Y, info


def distill(config: DistillConfig, log: Callable[[str], None] = print,
            meta: dict[str, Any] | None = None,
            checkpoint: Callable[[MlpPolicy], None] | None = None,
            robot: RobotModel | None = None) -> tuple[MlpPolicy, list[dict[str, Any]]]:
    """Run DAgger on ``robot`` (default: the default robot); the student after the last round
    and one record per round (the student's record names the robot,
    :mod:`controller.rl.trained_robot`). ``checkpoint`` is given the student after every
    round."""
    import torch

    from sloshless.sims.rl_water_env import WaterCarryEnv

    torch.set_num_threads(1)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    task = config.task.model_copy(update={"max_steps": config.episode_steps,
                                          "terminate_on_success": False, "physics": "kinematic"})
    env = WaterCarryEnv(task, robot)
    teacher = WaiterTeacher(env.robot, env.servo, env.workspace, config.teacher, task.dt)
    n_in = env.observation_space["observation"].shape[0]
    n_out = env.action_space.shape[0]
    net = network(n_in, n_out, config.hidden)
    record = {"task": config.task.model_dump(mode="json"),
              "distill": config.model_dump(mode="json"), "robot": robot_record(env.robot),
              **(meta or {})}
    X: list[np.ndarray] = []
    Y: list[np.ndarray] = []
    student: MlpPolicy | None = None
    history = []
    seed = config.seed * 1_000_000
    t0 = time.perf_counter()
    try:
        for k in range(config.rounds + 1):
            share = config.beta ** k  # 1 in round 0: the teacher's own rollouts
            arrived = spilled = 0
            final = []
            for _ in range(config.episodes):
                xs, ys, info = rollout(env, teacher, student, share, seed, rng)
                seed += 1
                X += xs
                Y += ys
                arrived += bool(info["arrived"])
                spilled += bool(info["spilled"])
                final.append(info["distance"])
            row = {"round": k, "teacher_share": share, "samples": len(X),
                   "rollout_arrived": arrived / config.episodes,
                   "rollout_spilled": spilled / config.episodes,
                   "rollout_final_distance_p50_m": float(np.median(final))}
            student = close_round(net, X, Y, config, rng, record, row, history, t0, checkpoint)
            log(f"round {k}: teacher {share:.2f}, {len(X)} samples, arrived {arrived}/"
                f"{config.episodes}, spilled {spilled}, final distance p50 "
                f"{row['rollout_final_distance_p50_m']:.3f} m, loss {row['loss']:.2e}, "
                f"{row['wall_s']} s")
    finally:
        env.close()
    assert student is not None
    return student, history
