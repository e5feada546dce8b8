"""``sloshless rl``: eval prints the documented numbers; bad input names the field."""

from __future__ import annotations

import json

import pytest

from sloshless.app.cli import main


@pytest.mark.slow
def test_rl_eval_json_on_the_reach_env(capsys) -> None:
    assert main(["rl", "eval", "--episodes", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["env"] == "sloshless/KinovaReach-v0"
    assert out["threshold_m"] == 0.02
    for key in ("success_rate", "mean_final_distance_m", "mean_time_s", "episodes"):
        assert key in out
    assert 0.0 <= out["success_rate"] <= 1.0
    assert "spilled_rate" not in out


@pytest.mark.slow
def test_rl_eval_cup_variant_reports_spills(capsys) -> None:
    assert main(["rl", "eval", "--episodes", "1", "--env", "cup", "--json",
                 "--threshold", "0.05"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["env"] == "sloshless/KinovaCupReach-v0"
    assert out["threshold_m"] == 0.05
    assert out["spilled_rate"] in (0.0, 1.0)


@pytest.mark.slow
def test_rl_eval_water_runs_the_policy_through_the_loop_beside_the_nmpc(capsys) -> None:
    assert main(["rl", "eval", "--env", "water", "--episodes", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["env"] == "sloshless/WaterCarry-v0" and out["episodes"] == 1
    assert out["freeboard_m"] == pytest.approx(0.03)
    ep = out["per_episode"][0]
    assert out["reached_rate"] == float(ep["loop_reached"])
    assert set(out["success_rate_by_threshold"]) == {"0.05", "0.02"}
    assert out["nmpc"]["reached_rate"] == 1.0 and ep["nmpc_time_s"] > 0.0
    if ep["loop_reached"]:
        assert out["time_ratio_to_nmpc_p50"] == pytest.approx(
            ep["loop_time_s"] / ep["nmpc_time_s"])


def test_rl_distill_writes_a_policy_that_runs(tmp_path, capsys) -> None:
    from sloshless.controller.rl.water_policy import MlpPolicy

    out = tmp_path / "p.npz"
    assert main(["rl", "distill", "--rounds", "1", "--episodes", "1", "--epochs", "1",
                 "--out", str(out), "--json"]) == 0
    rounds = json.loads(capsys.readouterr().out)["rounds"]
    assert [r["round"] for r in rounds] == [0, 1] and rounds[0]["teacher_share"] == 1.0
    pol = MlpPolicy.load(out)
    # the command as given, not the test runner's own command line
    assert pol.meta["command"] == ("sloshless rl distill --rounds 1 --episodes 1 --epochs 1 "
                                   f"--out {out} --json")
    assert pol.meta["history"] == rounds
    from sloshless.controller.kinematics import default_model

    assert pol(pytest.importorskip("numpy").zeros(pol.n_inputs)).shape == (default_model().n_arm,)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["rl", "eval", "--episodes", "0"], "--episodes"),
        (["rl", "eval", "--threshold", "-1"], "--threshold"),
        (["rl", "eval", "--policy", "/nonexistent/p.zip"], "no such file"),
        (["rl", "eval", "--env", "water", "--policy", "p.zip"], "not a water policy"),
        (["rl", "eval", "--fill-height", "0.08"], "only with --env water"),
        (["rl", "eval", "--env", "water", "--fill-height", "0.2"], "fill_height"),
        (["rl", "distill", "--rounds", "0"], "rounds"),
        (["rl", "distill", "--out", "p.zip"], "--out"),
        (["rl", "train", "--steps", "0"], "total_steps"),
        (["rl", "train", "--threshold", "0", "--steps", "10"], "distance_threshold"),
        (["rl", "train", "--out", "model.pt", "--steps", "10"], "--out"),
        (["rl", "benchmark", "--jobs", "0"], "--jobs"),
        (["rl", "benchmark", "--seeds", "1", "1"], "--seeds"),
    ],
)
def test_bad_input_names_the_field(argv, message, capsys) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_train_config_file_and_flags(tmp_path) -> None:
    import argparse

    from sloshless.app.commands.rl import train_config

    cfg_file = tmp_path / "run.yaml"
    cfg_file.write_text("total_steps: 1234\ntask:\n  reward_type: continuous\n")
    args = argparse.Namespace(config=cfg_file, steps=None, action_mode="position",
                              reward_type=None, distance_threshold=None, tilt_weight=None,
                              tilt_source="water", start=None, eval_every=None, eval_episodes=None,
                              gradient_steps=None, train_freq=None, batch_size=None,
                              method="sac", seed=4)
    cfg = train_config(args)
    assert cfg.total_steps == 1234 and cfg.method == "sac" and cfg.seed == 4
    assert cfg.task.reward_type == "continuous" and cfg.task.action_mode == "position"
    assert cfg.task.tilt_source == "water"
    cfg_file.write_text("total_step: 5\n")
    with pytest.raises(ValueError, match="total_step"):
        train_config(args)


def test_benchmark_json_summarises_the_finished_runs(tmp_path, capsys) -> None:
    """``rl benchmark --summarise-only --json``: the study's summary of the stored runs as one
    JSON object (what docs/results/rl-study.json stores), without its learning curves, and the
    same figures as docs/rl/study.json."""
    import json
    import shutil
    from pathlib import Path

    study = Path(__file__).resolve().parents[3] / "docs" / "rl"
    shutil.copytree(study / "runs", tmp_path / "runs")
    assert main(["rl", "benchmark", "--summarise-only", "--json", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    stored = json.loads((study / "study.json").read_text())
    assert set(out["methods"]) == {"her", "sac"}
    for method, m in out["methods"].items():
        assert "curves" not in m
        assert m["success_0.02"] == stored["methods"][method]["success_0.02"]
    assert (tmp_path / "study.json").is_file() and (tmp_path / "table.md").is_file()


@pytest.mark.slow
def test_rl_train_on_another_robot_records_it_and_runs_only_there(tmp_path, capsys) -> None:
    """``rl train --robot``: a 7-joint Gen3's policy, its robot in the record; ``rl eval`` and
    the ``rl`` controller run it on the Gen3 and refuse it on the Jaco2 (and the Jaco2's
    shipped policy on the Gen3), naming both robots."""
    import numpy as np

    from sloshless.controller.cup import CupConfig
    from sloshless.controller.interface import Goal, RobotState
    from sloshless.controller.kinematics import default_model
    from sloshless.controller.rl.policy import _RlController, read_policy_meta
    from sloshless.controller.robot_description import ROBOTS_DIR
    from tests.robots import shipped_robot

    gen3 = ROBOTS_DIR / "jackal-gen3.yaml"
    out = tmp_path / "gen3.zip"
    assert main(["rl", "train", "--robot", str(gen3), "--steps", "200", "--eval-every", "200",
                 "--eval-episodes", "2", "--start", "home", "--out", str(out),
                 "--no-progress", "--json"]) == 0
    capsys.readouterr()
    meta = read_policy_meta(out)
    assert meta["robot"]["name"] == "jackal-gen3" and len(meta["robot"]["joints"]) == 7
    assert meta["train"]["robot"] == str(gen3.resolve())
    assert main(["rl", "eval", "--robot", str(gen3), "--policy", str(out), "--episodes", "1",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 1
    assert main(["rl", "eval", "--policy", str(out), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert "trained on robot 'jackal-gen3' (7 joints" in err and "'jackal-j2n6s300'" in err

    robot = shipped_robot("jackal-gen3")
    ctrl = _RlController(robot, CupConfig(), {"policy_path": str(out)})
    state = RobotState(t=0.0, base_pose=np.zeros(3), base_twist=np.zeros(2), q=robot.home.copy(),
                       dq=np.zeros(7))
    p, _ = robot.frame_pose(np.zeros(3), robot.home, "tray")
    ctrl.set_goal(Goal(position=tuple(p + [0.0, 0.0, 0.03])), state)
    assert ctrl.step(state).dq.shape == (7,) and ctrl.info.status == "ok"
    with pytest.raises(ValueError, match="trained on robot 'jackal-j2n6s300'"):
        _RlController(robot, CupConfig())  # the shipped policy
    with pytest.raises(ValueError, match="trained on robot 'jackal-gen3'"):
        _RlController(default_model(), CupConfig(), {"policy_path": str(out)})
