"""How the study's policies end their episodes, against a policy that does not move.

Runs every model of the study (``out/rl/water-study/models/<method>_seed<k>.zip``, written by the
benchmark) and the zero action (the arm stays where it starts) on the study's own 20 fixed
evaluation episodes, and writes each one's episode lengths, spills, mean final distance and mean
return to ``docs/rl/water-study/probe.json``. Run from the repository root::

    .venv/bin/python docs/rl/water-study/probe.py

The saved models are one gradient step past the runs' last evaluation (SB3 evaluates in the
step callback, before that step's update), so their figures can differ slightly from the table's.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import SAC

from sloshless.controller.rl.evaluate import fixed_episodes, run_episode
from sloshless.controller.rl.train import TrainConfig, make_env, policy_fn

STUDY = Path("docs/rl/water-study")
MODELS = Path("out/rl/water-study/models")


def main() -> None:
    torch.set_num_threads(1)
    runs = sorted((STUDY / "runs").glob("*.json"))
    cfg = TrainConfig.model_validate(json.loads(runs[0].read_text())["config"])
    env = make_env(cfg.env, cfg.task)
    episodes = fixed_episodes(env, cfg.eval_episodes, cfg.eval_seed)
    policies = {"zero action": lambda obs: np.zeros(env.action_space.shape, dtype=np.float32)}
    for run in runs:
        model = SAC.load(MODELS / f"{run.stem}.zip", device="cpu", custom_objects={
            "policy_kwargs": cfg.policy_kwargs(), "replay_buffer_class": None,
            "replay_buffer_kwargs": {}})
        policies[run.stem] = policy_fn(model)
    out = {}
    for name, policy in policies.items():
        results = [run_episode(policy, env, ep) for ep in episodes]
        out[name] = {
            "episode_steps": [r.steps for r in results],
            "spills": int(sum(r.spilled for r in results)),
            "mean_final_distance_m": float(np.mean([r.final_distance for r in results])),
            "mean_return": float(np.mean([r.episode_return for r in results])),
        }
        print(name, out[name], flush=True)
    env.close()
    (STUDY / "probe.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
