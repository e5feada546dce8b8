"""Scenarios on a robot that is not the default one: its description file sizes the twin and the
NMPC (issue 28). One cold NMPC compile per robot (cached after)."""

from __future__ import annotations

import warnings

import pytest

from sloshless.app.cli import main
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.robot_description import (
    ROBOTS_DIR,
    RobotFileWarning,
    load_robot_description,
)
from sloshless.sims.runner import run_scenario
from sloshless.sims.scenario import load_scenario, scenarios_dir

GEN3 = ROBOTS_DIR / "jackal-gen3.yaml"
STRAIGHT = scenarios_dir() / "straight-2m.yaml"


@pytest.mark.slow
def test_straight_2m_on_the_seven_dof_gen3() -> None:
    """The Gen3 7-DOF on the Jackal carries the cup 2 m with the NMPC: reached, not spilled,
    the cup not sliding (its nominal posture the file's home)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotFileWarning)  # its meshes are not vendored
        robot = RobotModel(load_robot_description(GEN3))
    assert robot.n_arm == 7
    result = run_scenario(load_scenario(STRAIGHT), "nmpc", robot=robot)
    assert result.all_reached and result.goals[0].time_s < 2.5
    assert not result.spilled and not result.cup_fell
    assert result.max_cup_slip_m < 5e-3
    assert result.controller_fallbacks == 0


def test_sim_run_refuses_a_bad_robot_file(tmp_path, capsys) -> None:
    bad = tmp_path / "robot.yaml"
    bad.write_text("name: x\nbase: {kind: diff_drive}\n")
    code = main(["sim", "run", str(STRAIGHT), "--robot", str(bad)])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("sloshless sim run: error: ") and "arm" in err[-1]


def test_a_start_posture_of_the_wrong_length_names_the_field() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotFileWarning)
        robot = RobotModel(load_robot_description(GEN3))
    scenario = load_scenario(STRAIGHT)
    scenario = scenario.model_copy(update={"robot": scenario.robot.model_copy(
        update={"arm": (4.8, 2.9, 1.0, 4.2, 1.4, 1.3)})})
    with pytest.raises(ValueError, match=r"robot: arm: 6 joint angles, the robot has 7"):
        run_scenario(scenario, "baseline", robot=robot)


@pytest.mark.parametrize("command", [["bench", "mpc", "--scenarios", "straight-2m"],
                                     ["bench", "goals"],
                                     ["bench", "estop", "--scenarios", "straight-2m"]])
def test_benches_take_the_robot_option(tmp_path, capsys, command) -> None:
    code = main([*command, "--robot", str(tmp_path / "none.yaml")])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f"sloshless {' '.join(command[:2])}: error: --robot: no robot "
                          "description file at")


@pytest.mark.slow
@pytest.mark.parametrize("shipped, urdf_dir", [("jackal-gen3", "gen3"),
                                               ("ridgeback-ur5e", "ur5e")])
def test_a_users_own_robot_file_runs_straight_2m(tmp_path, capsys, shipped, urdf_dir) -> None:
    """A robot that is not shipped: its URDF and robot file in the user's own folder under a
    name of its own (a 7-DOF arm on a diff-drive base; a 6-DOF one on an omni base), run by
    ``sim run --robot FILE`` with no code change: reached, nothing spilled."""
    import json
    import shutil

    (tmp_path / urdf_dir).mkdir()
    for f in (ROBOTS_DIR / urdf_dir).glob("*.urdf"):
        shutil.copy(f, tmp_path / urdf_dir / f.name)
    text = (ROBOTS_DIR / f"{shipped}.yaml").read_text()
    (tmp_path / "lab-robot.yaml").write_text(text.replace(f"name: {shipped}", "name: lab-robot"))
    code = main(["sim", "run", str(STRAIGHT), "--robot", str(tmp_path / "lab-robot.yaml"),
                 "--json"])
    out = capsys.readouterr().out.strip().splitlines()[-1]
    assert code == 0, out
    result = json.loads(out)
    assert result["all_reached"] and not result["spilled"] and not result["cup_fell"]
    assert result["max_cup_slip_m"] < 5e-3
