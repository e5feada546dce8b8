"""A short, seeded SAC + HER run must learn: a few thousand steps on an easy variant of the task."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller.rl.config import ReachTaskConfig
from sloshless.controller.rl.evaluate import evaluate, fixed_episodes
from sloshless.controller.rl.train import TrainConfig, build_model, make_env, policy_fn, train

pytestmark = pytest.mark.slow

# Goals near home, short episodes, 5 cm success: learnable in ~2k steps on one thread.
EASY_TASK = ReachTaskConfig(
    start="home", max_steps=32, distance_threshold=0.05,
    workspace={"span_deg": (25.0, 20.0, 20.0, 25.0, 25.0, 25.0), "min_radius": 0.2},
)
EASY = TrainConfig(
    method="her", task=EASY_TASK, total_steps=2000, seed=3, learning_starts=300,
    batch_size=128, net_arch=(64, 64), gamma=0.9, eval_every=1000, eval_episodes=12,
    eval_seed=77,
)


def test_short_her_run_learns_to_reach(tmp_path, monkeypatch) -> None:
    import tempfile

    import torch

    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))

    torch.set_num_threads(1)
    env = make_env("reach", EASY.task)
    try:
        episodes = fixed_episodes(env, EASY.eval_episodes, EASY.eval_seed)
        untrained = evaluate(policy_fn(build_model(EASY, env)), env, episodes)
    finally:
        env.close()
    result = train(EASY, model_path=tmp_path / "her.zip", progress=False)
    trained = result.final
    assert [h["steps"] for h in result.history] == [0, 1000, 2000]
    assert result.history[0]["mean_final_distance_m"] == untrained.mean_final_distance_m
    assert trained["mean_final_distance_m"] < 0.5 * untrained.mean_final_distance_m
    assert trained["success"]["0.05"] >= untrained.success["0.05"] + 0.4
    assert (tmp_path / "her.zip").stat().st_size > 0
    # no SB3 log directory left in the system's temp dir
    assert [p.name for p in scratch.iterdir() if p.name.startswith("SB3-")] == []
    # Same seed, same numbers: the run is deterministic.
    again = train(EASY.model_copy(update={"total_steps": 1000}), progress=False)
    np.testing.assert_allclose(again.history[-1]["mean_final_distance_m"],
                               result.history[1]["mean_final_distance_m"], rtol=0, atol=1e-9)
