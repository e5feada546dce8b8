"""Training on the waiter task (``env="water"``): both methods run on a tiny budget and their
evaluations report the spills; the study's table has them and the command; bad input fails in
one line."""

from __future__ import annotations

import json

import pytest

from sloshless.app.cli import main
from sloshless.controller.rl.config import ReachTaskConfig
from sloshless.controller.rl.train import TrainConfig, train
from sloshless.controller.rl.water_task import WaterTaskConfig

pytest.importorskip("stable_baselines3")

# A few hundred steps, short episodes, a small network: it runs, it does not learn.
TINY = TrainConfig(
    env="water", task=WaterTaskConfig(max_steps=40), total_steps=200, seed=5, learning_starts=100,
    batch_size=32, net_arch=(32, 32), eval_every=100, eval_episodes=3, eval_seed=99,
)


def test_water_task_config_follows_the_env() -> None:
    assert isinstance(TrainConfig(env="water").task, WaterTaskConfig)
    cfg = TrainConfig.model_validate({"env": "water", "task": {"max_steps": 50}})
    assert isinstance(cfg.task, WaterTaskConfig) and cfg.task.max_steps == 50
    assert cfg.task.action_mode == "acceleration"
    # the water task's own fields survive the JSON round trip (the study's workers, run files)
    again = TrainConfig.model_validate(cfg.model_dump(mode="json"))
    assert again == cfg and again.model_dump(mode="json")["task"]["spill_penalty"] == 10.0
    assert type(TrainConfig().task) is ReachTaskConfig
    with pytest.raises(ValueError, match="env water"):
        TrainConfig(env="reach", task=WaterTaskConfig())
    with pytest.raises(ValueError, match="action_mode"):
        TrainConfig.model_validate({"env": "water", "task": {"action_mode": "velocity"}})


@pytest.mark.parametrize("method", ["her", "sac"])
def test_tiny_water_run_evaluates_spills(method) -> None:
    import torch

    torch.set_num_threads(1)
    cfg = TINY.model_copy(update={"method": method})
    result = train(cfg, progress=False)
    assert [h["steps"] for h in result.history] == [0, 100, 200]
    for row in result.history:
        assert 0 <= row["spills"] <= 3 and row["spilled_rate"] == row["spills"] / 3
        for key in ("0.05", "0.02"):
            assert 0.0 <= row[f"clean_success_{key}"] <= row[f"success_{key}"]
        assert row["mean_final_distance_m"] > 0.0
    assert result.final["episodes"] == 3 and "spills" in result.final
    assert result.config["env"] == "water" and result.config["task"]["max_steps"] == 40
    # seeded: the same run gives the same numbers
    again = train(cfg.model_copy(update={"total_steps": 100}), progress=False)
    assert again.history == [{**h, "wall_s": a["wall_s"]}
                             for h, a in zip(result.history[:2], again.history, strict=True)]


def test_water_benchmark_table_has_spills_and_steps_to_09(tmp_path, capsys) -> None:
    import torch

    torch.set_num_threads(1)
    out = tmp_path / "study"
    argv = ["rl", "benchmark", "--env", "water", "--max-steps", "30", "--steps", "120",
            "--eval-every", "60", "--eval-episodes", "2", "--batch-size", "32", "--seeds", "0",
            "--out", str(out), "--models", str(tmp_path / "models")]
    assert main(argv) == 0
    capsys.readouterr()
    table = (out / "table.md").read_text()
    for row in ("Episodes that spilled", "Spills (per seed, of 2 episodes)",
                "without a spill", "Mean final distance, m", "Steps until 0.9 at 0.02 m",
                "Steps until 0.98 at 0.02 m", "Total environment steps, all 2 runs: 240"):
        assert row in table
    study = json.loads((out / "study.json").read_text())
    assert study["env"] == "water" and study["total_env_steps"] == 240
    for m in study["methods"].values():
        assert m["env_steps"] == 120 and len(m["spills"]) == 1
        assert m["curves"]["spilled_rate"]["steps"] == [0, 60, 120]
    assert (out / "learning_curve.png").stat().st_size > 0
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["her_seed0.json",
                                                                 "sac_seed0.json"]
    command = "sloshless " + " ".join(argv)
    assert study["command"] == command and f"Made by `{command}`." in table
    # rebuilt from the runs, the table keeps the command that trained them
    assert main(["rl", "benchmark", "--summarise-only", "--seeds", "0", "--out", str(out)]) == 0
    capsys.readouterr()
    assert json.loads((out / "study.json").read_text()) == study
    assert (out / "table.md").read_text() == table


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["rl", "train", "--env", "water", "--action-mode", "velocity", "--steps", "10"],
         "action_mode"),
        (["rl", "train", "--env", "water", "--tilt-source", "tray", "--steps", "10"],
         "tilt_source"),
        (["rl", "train", "--env", "water", "--max-steps", "0", "--steps", "10"], "max_steps"),
        (["rl", "benchmark", "--env", "water", "--steps", "0"], "total_steps"),
        (["rl", "benchmark", "--env", "water", "--jobs", "0"], "--jobs"),
    ],
)
def test_bad_water_input_fails_in_one_line(argv, message, capsys) -> None:
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert message in err and "Traceback" not in err and len(err.splitlines()) == 1
    assert captured.out == ""


def test_unknown_env_is_refused(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["rl", "train", "--env", "waiter"])
    assert exc.value.code == 2 and "invalid choice: 'waiter'" in capsys.readouterr().err
