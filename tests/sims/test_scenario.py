"""Scenario files: the shipped set, the issue's example, and every kind of bad file."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.baseline import BaselineController
from sloshless.controller.kinematics import TRAY_FRAME, default_model
from sloshless.sims.scenario import (
    MAX_SCENARIO_BYTES,
    ScenarioError,
    load_payload,
    load_scenario,
    scenarios_dir,
    shipped_scenarios,
)

ISSUE_EXAMPLE = """\
name: straight-2m
robot:
  base: {x: 0.0, y: 0.0, yaw: 0.0}        # m, m, rad
  arm: home                                # or six joint angles in rad
cup: {radius: 0.035, height: 0.10, fill_height: 0.07, mass: 0.05, friction: 0.5}
controller: nmpc                           # nmpc | baseline | rl
goals:                                     # tray frame origin in world, tray level, yaw in rad
  - {position: [2.0, 0.0, 0.75], yaw: 0.0, timeout: 20.0}
duration: 30.0                             # s of simulated time at most
"""

REQUIRED_KINDS = {"straight-2m", "goal-behind", "goal-side", "high-shelf", "low-shelf",
                  "multi-goal", "full-cup", "low-friction", "two-cups", "waiter", "seven",
                  "two-goal"}


def write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_the_issue_example_loads(tmp_path) -> None:
    s = load_scenario(write(tmp_path, ISSUE_EXAMPLE))
    assert s.name == "straight-2m" and s.controller == "nmpc"
    assert s.robot.q == kin.HOME_Q
    assert s.goals[0].position == (2.0, 0.0, 0.75) and s.goals[0].timeout == 20.0
    assert s.cup.friction == 0.5 and s.duration == 30.0


def test_six_joint_angles_and_optional_sections(tmp_path) -> None:
    text = ISSUE_EXAMPLE.replace("arm: home ", "arm: [4.8, 2.9, 1.0, 4.2, 1.4, 1.3]")
    text += "twin: {physics_hz: 2000, tray_friction: 0.4}\narena: {x: [-5, 5], y: [-3, 3]}\n"
    s = load_scenario(write(tmp_path, text))
    assert s.robot.q == (4.8, 2.9, 1.0, 4.2, 1.4, 1.3)
    assert s.twin.physics_hz == 2000 and s.twin.tray_friction == 0.4
    assert s.arena.contains(4.0, -2.0) and not s.arena.contains(6.0, 0.0)


def test_every_shipped_scenario_is_valid_and_they_cover_the_issue() -> None:
    files = shipped_scenarios()
    names = {load_scenario(f).name for f in files}
    assert REQUIRED_KINDS <= names
    assert {f.stem for f in files} == names  # file name = scenario name
    full = load_scenario(next(f for f in files if f.stem == "full-cup")).cup
    assert full.fill_height > 0.08  # a full cup
    slippery = load_scenario(next(f for f in files if f.stem == "low-friction"))
    assert slippery.cup.friction * slippery.twin.tray_friction < 0.2


def test_shipped_goals_are_reachable_with_a_level_tray() -> None:
    """From the base pose the baseline drives to, damped least-squares IK puts the level tray on
    every shipped goal, within the joint limits: the heights suit this robot."""
    robot = default_model()
    ctrl = BaselineController(robot, load_scenario(shipped_scenarios()[0]).cup)
    lower = np.array([-np.inf, math.radians(47), math.radians(19), -np.inf, -np.inf, -np.inf])
    upper = np.array([np.inf, math.radians(313), math.radians(341), np.inf, np.inf, np.inf])
    for f in shipped_scenarios():
        for g in load_scenario(f).goals:
            xy, yaw = ctrl._base_target(g.to_goal())
            base = (xy[0], xy[1], yaw)
            q = np.array(kin.HOME_Q)
            R_goal = pin.rpy.rpyToMatrix(0.0, 0.0, g.yaw)
            for _ in range(200):
                p, R = robot.frame_pose(base, q, TRAY_FRAME)
                e = np.concatenate([np.asarray(g.position) - p, pin.log3(R_goal @ R.T)])
                J = robot.whole_body_jacobian(base, q, TRAY_FRAME)[:, 2:]
                q = q + 0.5 * J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), e)
            assert np.linalg.norm(e) < 1e-4, f"{f.name}: goal {g.position} not reachable"
            assert np.all(q >= lower) and np.all(q <= upper), f"{f.name}: joint limits"


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (ISSUE_EXAMPLE + "colour: red\n", r"colour: unknown field"),
        (ISSUE_EXAMPLE.replace("friction: 0.5", "friction: 0.5, shape: round"),
         r"cup\.shape: unknown field"),
        (ISSUE_EXAMPLE.replace("duration: 30.0", "duration: soon"), r"duration: .*number"),
        (ISSUE_EXAMPLE.replace("duration: 30.0", "duration: .nan"), r"duration: .*finite"),
        (ISSUE_EXAMPLE.replace("yaw: 0.0, timeout", "yaw: .inf, timeout"),
         r"goals\[0\]\.yaw: .*finite"),
        (ISSUE_EXAMPLE.replace("[2.0, 0.0, 0.75]", "[2.0, 0.0]"), r"goals\[0\]\.position"),
        (ISSUE_EXAMPLE.replace("controller: nmpc", "controller: pid"), r"controller: "),
        (ISSUE_EXAMPLE.replace("arm: home", "arm: [4.8, 0.1, 1.0, 4.2, 1.4, 1.3]"),
         r"robot\.arm: joint 2 = 0\.1 rad is outside its limits"),
        (ISSUE_EXAMPLE.replace("fill_height: 0.07", "fill_height: 0.12"),
         r"cup: .*fill_height must be below"),
        (ISSUE_EXAMPLE.replace("name: straight-2m\n", ""), r"name: Field required"),
        (ISSUE_EXAMPLE.replace("duration: 30.0", "duration: 30.0\nduration: 40.0"),
         r"duplicate key 'duration'"),
        ("name: [unclosed\n", r"invalid YAML at line \d+, column \d+"),
        ("- just\n- a list\n", r"expected a mapping"),
        ("", r"expected a mapping"),
        ("name: x\ngoals: !!python/object/apply:os.system ['echo hacked']\n",
         r"invalid YAML at line 2.*constructor"),
        ("a: &a [1, 1]\nb: &b [*a, *a]\nc: [*b, *b]\n", r"aliases .* not allowed"),
    ],
)
def test_bad_files_give_one_clear_error_naming_the_field(tmp_path, text, expected) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError, match=expected) as info:
        load_scenario(path)
    msg = str(info.value)
    assert msg.startswith(str(path)) and "\n" not in msg.strip()


def test_missing_huge_binary_and_directory_files(tmp_path) -> None:
    with pytest.raises(ScenarioError, match="no such file"):
        load_scenario(tmp_path / "nope.yaml")
    with pytest.raises(ScenarioError, match="is a directory"):
        load_scenario(tmp_path)
    huge = write(tmp_path, "name: x\n# " + "x" * MAX_SCENARIO_BYTES + "\n", "huge.yaml")
    with pytest.raises(ScenarioError, match="at most"):
        load_scenario(huge)
    binary = tmp_path / "bin.yaml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ScenarioError, match="UTF-8"):
        load_scenario(binary)


def test_deeply_nested_yaml_is_refused(tmp_path) -> None:
    with pytest.raises(ScenarioError):
        load_scenario(write(tmp_path, "name: " + "[" * 5000 + "]" * 5000 + "\n"))


def test_on_stays_a_key_and_a_payload_file_loads(tmp_path) -> None:
    stack = ("- {name: saucer, radius: 0.065, height: 0.012, mass: 0.15, friction: 0.4}\n"
             "- {name: cup, radius: 0.03, height: 0.07, mass: 0.08, friction: 0.35, on: saucer,\n"
             "   fill_height: 0.045}\n")
    p = load_payload(write(tmp_path, stack, "p.yaml"))
    assert p.objects[1].on == "saucer" and p.placements()[1][2] == 0.012
    waiter = load_scenario(Path(scenarios_dir()) / "waiter.yaml")
    assert load_payload(Path(scenarios_dir()) / "waiter.yaml") == waiter.payload
    assert load_payload(Path(scenarios_dir()) / "straight-2m.yaml").names == ["cup"]
    bad = write(tmp_path, stack.replace("on: saucer", "on: plate"), "bad.yaml")
    with pytest.raises(ScenarioError, match=r"bad.yaml: payload\[1\] \(cup\): on: no object"):
        load_payload(bad)
    scen = write(tmp_path, ISSUE_EXAMPLE.replace(
        "cup: {radius: 0.035, height: 0.10, fill_height: 0.07, mass: 0.05, friction: 0.5}",
        "payload:\n" + "".join("  " + ln + "\n" for ln in stack.splitlines())), "s2.yaml")
    assert load_scenario(scen).payload.objects[1].on == "saucer"


OBSTACLES = """
obstacles:
  - {name: pillar, shape: cylinder, radius: 0.15, height: 2.0, position: [1.2, 0.0, 0.0]}
  - {name: walker, shape: cylinder, radius: 0.25, height: 1.8, position: [2.5, 2.0, 0.0],
     velocity: [0.0, -0.6, 0.0]}
  - {name: ball, shape: sphere, radius: 0.11, position: [1.0, -2.0, 0.6],
     velocity: [0.0, 2.67, 3.68], ballistic: true, launch_t: 1.0}
"""


def test_the_issue_obstacles_load(tmp_path) -> None:
    s = load_scenario(write(tmp_path, ISSUE_EXAMPLE + OBSTACLES))
    assert [o.name for o in s.obstacles] == ["pillar", "walker", "ball"]
    assert s.obstacles[2].ballistic and s.obstacles[2].launch_t == 1.0
    assert s.obstacles[1].position_at(1.0)[1] == pytest.approx(1.4)


@pytest.mark.parametrize("edit, expected", [
    (("radius: 0.15, height: 2.0", "radius: 0.15"),
     r": obstacles\[0\] \(pillar\): height: a cylinder needs radius and height$"),
    (("[1.2, 0.0, 0.0]", "[2.0, 0.0, 0.0]"),
     r": obstacles\[0\] \(pillar\): position: goal 0 at \[2\.0, 0\.0, 0\.75\] lies inside it$"),
    (("[1.2, 0.0, 0.0]", "[0.1, 0.0, 0.0]"),
     r": obstacles\[0\] \(pillar\): position: the robot starts in collision with it"),
    (("name: walker", "name: pillar"), r": obstacles\[1\] \(pillar\): name: duplicate"),
    (("ballistic: true, ", ""), None),
    (("velocity: [0.0, 2.67, 3.68], ", ""),
     r": obstacles\[2\] \(ball\): ballistic: a thrown obstacle needs its launch velocity$"),
])
def test_bad_obstacles_name_the_obstacle_and_field(tmp_path, edit, expected) -> None:
    text = ISSUE_EXAMPLE + OBSTACLES.replace(*edit)
    if expected is None:
        assert not load_scenario(write(tmp_path, text)).obstacles[2].ballistic
        return
    with pytest.raises(ScenarioError, match=expected) as info:
        load_scenario(write(tmp_path, text))
    assert "\n" not in str(info.value)


def test_the_controller_tests_waiter_is_the_shipped_one() -> None:
    """tests/controller/waiter.py (the controller tests build it without sims) is waiter.yaml's
    payload, object for object."""
    from sloshless.controller.payload import Payload
    from sloshless.sims.scenario import load_payload
    from tests.controller.waiter import WAITER

    assert Payload.model_validate(WAITER) == \
        load_payload(scenarios_dir() / "waiter.yaml")


def test_a_start_posture_is_checked_against_the_robot_it_runs_on(tmp_path) -> None:
    """A scenario's arm angles may be any robot's (the file names none); the default robot's
    length is checked against its limits on load, any length against the robot at the start."""
    sc = load_scenario(write(tmp_path, ISSUE_EXAMPLE.replace("arm: home", "arm: [1, 2, 3]")))
    with pytest.raises(ValueError, match=r"^arm: 3 joint angles, the robot has 6$"):
        sc.robot.q  # noqa: B018 (the default robot's start)


def test_a_scenario_validates_again_from_its_own_dump() -> None:
    """A cup scenario's dump holds the cup and the payload derived from it: it reads back the
    same; a payload that is not the cup's is still refused beside a cup."""
    from sloshless.sims.scenario import Scenario

    for path in shipped_scenarios():
        sc = load_scenario(path)
        again = Scenario.model_validate(sc.model_dump(mode="json"))
        assert again == sc, path.name
    data = load_scenario(scenarios_dir() / "straight-2m.yaml").model_dump(mode="json")
    data["payload"]["objects"][0]["fill_height"] = 0.05
    with pytest.raises(ValueError, match="give either cup or payload, not both"):
        Scenario.model_validate(data)
