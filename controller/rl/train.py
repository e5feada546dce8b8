"""Training SAC on the reaching or the water task, with hindsight experience replay (GC-RL) or
without.

``method="her"``: SB3 SAC with ``HerReplayBuffer`` (goal relabelling, strategy ``future``).
``method="sac"``: the same SAC on the same environment and the same dict observation (the goal is
part of the input through ``MultiInputPolicy``), with a plain replay buffer. Everything else is
equal, so the two differ only in relabelling.

Defaults follow rl-baselines3-zoo's SAC+HER settings for FetchReach (gamma 0.95, learning rate
1e-3, batch 256, 1000 random warm-up steps, one gradient step per environment step) with the
larger [256, 256] networks. Torch runs on one thread: on these 2-core machines SB3 is ~15x slower
with two. Torch and SB3 are imported inside the functions (the ``rl`` extra).

``env="water"`` trains on ``WaterCarry-v0`` (the waiter task, its kinematic plant): the task is
then a :class:`~controller.rl.water_task.WaterTaskConfig` (a ``task`` mapping is read as one;
none given: its defaults), and each evaluation also reports the spills.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    NonNegativeInt,
    PositiveInt,
    SerializeAsAny,
    ValidationError,
    model_validator,
)

from sloshless.controller.rl import CUP_ENV_ID, REACH_ENV_ID, WATER_ENV_ID
from sloshless.controller.rl.config import ReachTaskConfig
from sloshless.controller.rl.evaluate import THRESHOLDS, EvalEpisode, evaluate, fixed_episodes
from sloshless.controller.rl.water_task import WaterTaskConfig

if TYPE_CHECKING:
    from sloshless.controller.kinematics import RobotModel

#: The gymnasium id of each task (registered by importing :mod:`controller.rl`).
ENV_IDS = {"reach": REACH_ENV_ID, "cup": CUP_ENV_ID, "water": WATER_ENV_ID}


class TrainConfig(BaseModel):
    """One training run."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    method: Literal["her", "sac"] = Field("her", description="her: SAC + HER; sac: plain SAC")
    env: Literal["reach", "cup", "water"] = Field(
        "reach", description="KinovaReach-v0, KinovaCupReach-v0 or WaterCarry-v0 (the waiter task)")
    robot: str | None = Field(
        None, description="robot description file the arm is trained on; None: the default robot")
    task: SerializeAsAny[ReachTaskConfig] = Field(
        ReachTaskConfig(), description="the task's settings (env water: a WaterTaskConfig)")
    total_steps: PositiveInt = Field(40_000, description="environment steps")
    seed: NonNegativeInt = 0
    learning_starts: NonNegativeInt = Field(1000, description="random-action warm-up steps")
    batch_size: PositiveInt = 256
    buffer_size: PositiveInt = 1_000_000
    learning_rate: float = Field(1e-3, gt=0.0)
    gamma: float = Field(0.95, gt=0.0, lt=1.0)
    tau: float = Field(0.005, gt=0.0, le=1.0)
    train_freq: PositiveInt = Field(1, description="environment steps between updates")
    gradient_steps: PositiveInt = Field(1, description="gradient steps per update")
    net_arch: tuple[PositiveInt, ...] = (256, 256)
    goal_error_features: bool = Field(
        True, description="append the scaled goal error to the network input (GoalErrorExtractor)"
    )
    goal_error_scale: float = Field(10.0, gt=0.0, description="its scale, 1/m")
    n_sampled_goal: PositiveInt = Field(4, description="HER: relabelled goals per real one")
    goal_selection_strategy: Literal["future", "final", "episode"] = "future"
    eval_every: PositiveInt = Field(2500, description="steps between evaluations")
    eval_episodes: PositiveInt = Field(50, description="size of the fixed evaluation set")
    eval_seed: NonNegativeInt = Field(10_000, description="seed of the fixed evaluation set")

    @model_validator(mode="before")
    @classmethod
    def _task_of_env(cls, data: Any) -> Any:
        """The water env's task is a :class:`WaterTaskConfig`: a mapping is read as one and no
        task (or the reach task's defaults) means its defaults."""
        if not isinstance(data, dict):
            return data
        task = data.get("task")
        if data.get("env") == "water":
            if task is None or (type(task) is ReachTaskConfig and task == ReachTaskConfig()):
                data = {**data, "task": WaterTaskConfig()}
            elif isinstance(task, dict):
                try:
                    data = {**data, "task": WaterTaskConfig.model_validate(task)}
                except ValidationError as exc:  # one line that names the fields
                    raise ValueError("; ".join(
                        "task." + ".".join(str(x) for x in e["loc"]) + f": {e['msg']}"
                        for e in exc.errors())) from None
            elif not isinstance(task, WaterTaskConfig):
                raise ValueError("task: env water needs a WaterTaskConfig")
        elif isinstance(task, WaterTaskConfig):
            raise ValueError(f"task: a WaterTaskConfig is for env water, not {data.get('env')}")
        return data

    def policy_kwargs(self) -> dict[str, Any]:
        """SB3's ``policy_kwargs``: the hidden layers and, with ``goal_error_features``,
        :class:`~controller.rl.features.GoalErrorExtractor` at ``goal_error_scale``. Training
        builds its policy with them and loading passes them again (SB3 would otherwise unpickle
        the extractor class by the module path the policy was saved under)."""
        kwargs: dict[str, Any] = {"net_arch": list(self.net_arch)}
        if self.goal_error_features:
            from sloshless.controller.rl.features import GoalErrorExtractor

            kwargs["features_extractor_class"] = GoalErrorExtractor
            kwargs["features_extractor_kwargs"] = {"error_scale": self.goal_error_scale}
        return kwargs


@dataclass
class TrainResult:
    """What a run produced.

    Attributes:
        config: the run's settings (JSON-able).
        history: evaluations, one dict per evaluation (``steps``, ``success_<thr>``,
            ``final_success_<thr>``, ``mean_return``, ``mean_final_distance_m``, ``wall_s``;
            cup and water envs also ``clean_success_<thr>``, ``spilled_rate``, ``spills``).
        final: the last evaluation's summary.
        wall_s: training wall time, s.
        steps_per_s: environment steps per second of wall time (evaluations included).
    """

    config: dict[str, Any]
    history: list[dict[str, Any]] = field(default_factory=list)
    final: dict[str, Any] = field(default_factory=dict)
    wall_s: float = 0.0
    steps_per_s: float = 0.0

    def to_json(self) -> str:
        return json.dumps(self.__dict__, indent=1)


def robot_of(config: TrainConfig) -> RobotModel:
    """The robot a run trains on (``config.robot``; the default robot's cached model).

    Raises:
        ValueError: no such robot file, or a bad one (the message names the field).
    """
    from sloshless.controller.kinematics import RobotModel, default_model
    from sloshless.controller.robot_description import load_robot_description

    if config.robot is None:
        return default_model()
    return RobotModel(load_robot_description(config.robot))


def make_env(env: str, task: ReachTaskConfig, robot: RobotModel | None = None) -> Any:
    """``gymnasium.make`` of the named task with these settings, on ``robot`` (default: the
    default robot)."""
    import gymnasium

    return gymnasium.make(ENV_IDS[env], config=task, robot=robot)


def policy_fn(model: Any):
    """Deterministic policy of an SB3 model as ``obs -> action``."""
    return lambda obs: model.predict(obs, deterministic=True)[0]


def _history_row(steps: int, summary: Any, wall: float, spills: bool = False) -> dict[str, Any]:
    """One evaluation's row; ``spills`` (cup and water envs) adds the spill rate and count and,
    per threshold, the success without a spill (``clean_success_<thr>``)."""
    row: dict[str, Any] = {"steps": steps, "wall_s": round(wall, 1)}
    for t in THRESHOLDS:
        key = f"{t:g}"
        row[f"success_{key}"] = summary.success[key]
        row[f"final_success_{key}"] = summary.final_success[key]
        if spills:
            row[f"clean_success_{key}"] = summary.clean_success[key]
    row["mean_return"] = summary.mean_return
    row["mean_final_distance_m"] = summary.mean_final_distance_m
    if spills:
        row["spilled_rate"] = summary.spilled_rate
        row["spills"] = summary.spills
    return row


def build_model(config: TrainConfig, env: Any) -> Any:
    """The SB3 SAC model of a run (HER buffer for ``method="her"``)."""
    from stable_baselines3 import SAC, HerReplayBuffer

    kwargs: dict[str, Any] = {}
    if config.method == "her":
        kwargs["replay_buffer_class"] = HerReplayBuffer
        kwargs["replay_buffer_kwargs"] = {
            "n_sampled_goal": config.n_sampled_goal,
            "goal_selection_strategy": config.goal_selection_strategy,
        }
    return SAC(
        "MultiInputPolicy",
        env,
        learning_rate=config.learning_rate,
        buffer_size=min(config.buffer_size, config.total_steps + 1),
        learning_starts=config.learning_starts,
        batch_size=config.batch_size,
        tau=config.tau,
        gamma=config.gamma,
        train_freq=config.train_freq,
        gradient_steps=config.gradient_steps,
        policy_kwargs=config.policy_kwargs(),
        seed=config.seed,
        device="cpu",
        verbose=0,
        **kwargs,
    )


def train(
    config: TrainConfig,
    model_path: str | Path | None = None,
    progress: bool = True,
    position: int = 0,
    robot: RobotModel | None = None,
) -> TrainResult:
    """Train one run, evaluating on the fixed goal set every ``eval_every`` steps.

    Args:
        config: the run.
        robot: the model of ``config.robot`` where the caller has it (default: loaded,
            :func:`robot_of`).
        model_path: where to save the SB3 zip for inference (no replay buffer, no optimiser
            state); None: not saved.
        progress: show a tqdm progress bar.
        position: the bar's line (for runs in parallel).
    """
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger
    from tqdm.auto import tqdm

    torch.set_num_threads(1)
    robot = robot or robot_of(config)
    env = make_env(config.env, config.task, robot)
    eval_env = make_env(config.env, config.task, robot)
    episodes: list[EvalEpisode] = fixed_episodes(eval_env, config.eval_episodes, config.eval_seed)
    model = build_model(config, env)
    result = TrainResult(config=config.model_dump(mode="json"))
    start = time.perf_counter()
    label = f"{config.method} seed {config.seed}"
    bar = tqdm(total=config.total_steps, desc=label, position=position, disable=not progress,
               mininterval=5.0, dynamic_ncols=True, leave=True)

    def do_eval(steps: int) -> None:
        summary = evaluate(policy_fn(model), eval_env, episodes)
        result.history.append(_history_row(steps, summary, time.perf_counter() - start,
                                           spills=config.env != "reach"))
        postfix = {"succ@0.02": f"{summary.success['0.02']:.2f}",
                   "succ@0.05": f"{summary.success['0.05']:.2f}"}
        if config.env != "reach":
            postfix["spills"] = f"{summary.spills}/{summary.episodes}"
        bar.set_postfix(postfix)
        result.final = summary.to_dict()

    class _Loop(BaseCallback):
        def _on_step(self) -> bool:
            bar.update(1)
            if self.num_timesteps % config.eval_every == 0:
                do_eval(self.num_timesteps)
            return True

    # no log outputs: SB3's default logger makes a directory in the system's temp dir per run
    model.set_logger(Logger(folder=None, output_formats=[]))
    try:
        do_eval(0)
        model.learn(total_timesteps=config.total_steps, callback=_Loop())
        if config.total_steps % config.eval_every:
            do_eval(config.total_steps)
    finally:
        bar.close()
        env.close()
        eval_env.close()
    result.wall_s = time.perf_counter() - start
    result.steps_per_s = config.total_steps / result.wall_s
    if model_path is not None:
        Path(model_path).parent.mkdir(parents=True, exist_ok=True)
        # Inference only: drop the optimisers' moment estimates (half the file).
        for opt in (model.actor.optimizer, model.critic.optimizer,
                    getattr(model, "ent_coef_optimizer", None)):
            if opt is not None:
                opt.state.clear()
        model.save(str(model_path), exclude=["replay_buffer", "env", "_last_obs",
                                              "_last_original_obs", "ep_info_buffer",
                                              "ep_success_buffer"])
    return result
