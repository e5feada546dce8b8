"""The whole-body policy's pieces: its chain is the NMPC's, the NMPC follows what was sent, the
DAgger mix changes nothing while the teacher drives, and a policy from a tiny DAgger run loads
and runs as the ``rl-wholebody`` controller, refusing what it was not trained for."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Goal, RobotState
from sloshless.controller.kinematics import default_model
from sloshless.controller.obstacles import Obstacle
from sloshless.controller.payload import Payload
from sloshless.controller.rl.errors import GoalOutOfReachError
from sloshless.controller.rl.wholebody import AccelerationChain, WholeBodyObservation
from sloshless.sims.goals_bench import random_scenarios
from sloshless.sims.loop import Scene, build_controller
from sloshless.sims.runner import run_scenario
from sloshless.sims.wholebody_distill import DaggerMix

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def scenario():
    return random_scenarios(1, 7)[0]


@pytest.fixture(scope="module")
def nmpc(scenario):
    return build_controller("nmpc", default_model(), Scene.from_scenario(scenario))


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory):
    """``sloshless rl distill --env wholebody`` with one teacher round and one mixed round of two
    goals (the plain NMPC teacher, whose build the suite has cached): a policy that loads and
    runs, and the rounds' records."""
    pytest.importorskip("torch")
    from sloshless.app.cli import main

    path = tmp_path_factory.mktemp("wb") / "wb.npz"
    assert main(["rl", "distill", "--env", "wholebody", "--rounds", "1", "--episodes", "2",
                 "--epochs", "2", "--timeout", "4", "--teacher-fill", "0", "--out", str(path),
                 "--json"]) == 0
    from sloshless.controller.rl.water_policy import MlpPolicy

    return path, MlpPolicy.load(path).meta["history"]


def _rest(robot, base=(0.0, 0.0, 0.0), t=0.0) -> RobotState:
    return RobotState(t, np.asarray(base, float), np.zeros(robot.n_base_inputs),
                      np.array(robot.home, float), np.zeros(robot.n_arm))


def test_the_chain_integrates_as_the_nmpcs(nmpc, scenario) -> None:
    """The same jerk moves the policy's chain and the NMPC's alike, and the NMPC's acceleration
    after a tick is an action that reproduces its jerk."""
    robot = default_model()
    state = _rest(robot, (scenario.robot.base.x, scenario.robot.base.y, scenario.robot.base.yaw))
    nmpc.reset()
    nmpc.set_goal(Goal(tuple(scenario.goals[0].position), scenario.goals[0].yaw), state)
    for _ in range(3):  # the robot at the commanded velocity each tick
        cmd = nmpc.step(state)
        state = RobotState(state.t + 0.01, state.base_pose,
                           np.array(cmd.base_inputs(robot.base_motion)), state.q, cmd.dq)
    nu0, acc0, nu1, acc1, tau = nmpc.last_period()
    b = robot.n_base_inputs
    assert np.allclose(nu1[b:], cmd.dq) and np.allclose(nu1[:b], cmd.base_inputs(
        robot.base_motion))  # the command sent is where the chain ends
    ch = AccelerationChain(robot)
    ch.nu, ch.acc = nu0, acc0
    jerk = ch.jerk_towards(ch.action_of(acc1) * ch.acc_max, tau)
    ch.advance(jerk, tau)
    assert np.allclose(ch.acc, acc1, atol=1e-9)
    assert np.allclose(ch.nu, nu1, atol=1e-9)
    assert nmpc.info.status == "ok" and np.any(np.abs(acc1) > 1e-3)  # it is moving off


def test_the_nmpc_follows_the_jerk_that_was_sent(nmpc, scenario) -> None:
    robot = default_model()
    state = _rest(robot, (scenario.robot.base.x, scenario.robot.base.y, scenario.robot.base.yaw))
    nmpc.reset()
    nmpc.set_goal(Goal(tuple(scenario.goals[0].position), scenario.goals[0].yaw), state)
    nmpc.step(state)
    nu0, acc0, _, _, tau = nmpc.last_period()
    other = np.full(len(nu0), 0.5) * AccelerationChain(robot).jerk_max
    assert nmpc.follow_jerk(other)
    ch = AccelerationChain(robot)
    ch.nu, ch.acc = nu0, acc0
    ch.advance(other, tau)
    _, _, nu1, acc1, _ = nmpc.last_period()
    assert np.allclose(nu1, ch.nu) and np.allclose(acc1, ch.acc)
    if nmpc._sent.maxlen:  # the command of the known latency is what was sent
        assert np.allclose(nmpc._sent[-1], ch.nu)
    nmpc.set_goal(None, state)
    nmpc.step(state)
    assert nmpc.last_period() is None
    assert not nmpc.follow_jerk(other)  # a tick that held still did not advance the chain


def test_the_teachers_own_run_is_unchanged_by_the_mix(nmpc, scenario) -> None:
    """Round 0 (the teacher always sent) is the NMPC's own run, and every tick is labelled."""
    robot = default_model()
    plain = run_scenario(scenario, "nmpc", robot=robot)
    chain = AccelerationChain(robot)
    mix = DaggerMix(nmpc, None, 1.0, chain, WholeBodyObservation(robot, chain, CupConfig()),
                    np.random.default_rng(0))
    mixed = run_scenario(scenario, robot=robot, controller=mix)
    assert plain.goals[0].reached and mixed.goals[0].reached
    assert mixed.goals[0].time_s == pytest.approx(plain.goals[0].time_s, abs=0.011)
    assert len(mix.X) == len(mix.Y) > 100
    assert mix.student_ticks == 0
    Y = np.array(mix.Y)
    assert np.all(np.abs(Y) <= 1.0) and np.abs(Y).max() > 0.2
    assert np.all(np.isfinite(np.array(mix.X)))


def test_a_tiny_dagger_run_makes_a_policy_that_drives(tiny_policy, scenario) -> None:
    from sloshless.controller.rl.water_policy import MlpPolicy

    path, history = tiny_policy
    assert path.is_file() and [h["round"] for h in history] == [0, 1]
    assert history[0]["student_ticks"] == 0.0 and 0.0 < history[1]["student_ticks"] < 1.0
    assert history[1]["samples"] > history[0]["samples"] > 100
    policy = MlpPolicy.load(path)
    assert policy.meta["robot"]["joints"] == list(default_model().joint_names)
    data = scenario.model_dump(mode="json")
    data.update(controller="rl-wholebody", controller_config={"policy_path": str(path)})
    from sloshless.sims.scenario import Scenario

    r = run_scenario(Scenario.model_validate(data))
    assert r.controller == "rl-wholebody" and r.control_steps > 100
    assert math.isfinite(r.max_tray_speed_mps) and r.max_tray_speed_mps > 0.01  # it drove


def test_the_controller_refuses_what_it_was_not_trained_for(tiny_policy) -> None:
    from sloshless.controller.registry import make_controller

    path, _ = tiny_policy
    robot = default_model()
    state = _rest(robot)
    ctrl = make_controller("rl-wholebody", robot, CupConfig(), {"policy_path": str(path)})
    far = Goal((12.0, 0.0, 0.8), 0.0)
    with pytest.raises(GoalOutOfReachError, match="from the base; trained on goals within"):
        ctrl.set_goal(far, state)
    with pytest.raises(GoalOutOfReachError, match="tray height 1.50 m"):
        ctrl.set_goal(Goal((1.0, 0.0, 1.5), 0.0), state)
    assert ctrl.info.status == "idle"  # nothing changed
    fuller = make_controller("rl-wholebody", robot, CupConfig(fill_height=0.09),
                             {"policy_path": str(path)})
    with pytest.raises(GoalOutOfReachError, match="mm of freeboard"):
        fuller.set_goal(Goal((1.0, 0.0, 0.8), 0.0), state)
    cup = {"radius": 0.035, "height": 0.1, "fill_height": 0.07, "mass": 0.05, "friction": 0.5}
    two = Payload.model_validate([{"name": "a", "position": [0.06, 0.0], **cup},
                                  {"name": "b", "position": [-0.06, 0.0], **cup}])
    with pytest.raises(GoalOutOfReachError, match="one cup of water, not 2"):
        make_controller("rl-wholebody", robot, two, {"policy_path": str(path)}).set_goal(
            Goal((1.0, 0.0, 0.8), 0.0), state)
    pillar = Obstacle.model_validate({"name": "p", "shape": "cylinder", "position": [2, 0, 0.5],
                                      "radius": 0.1, "height": 1.0})
    ctrl.set_obstacles((pillar,))
    with pytest.raises(GoalOutOfReachError, match="trained without obstacles"):
        ctrl.set_goal(Goal((1.0, 0.0, 0.8), 0.0), state)
    ctrl.set_obstacles(())
    ctrl.set_goal(Goal((1.0, 0.0, 0.8), 0.0), state)  # served
    moving = RobotState(0.01, np.zeros(3), np.array([0.5, 0.0]), np.array(robot.home, float),
                        np.zeros(robot.n_arm))
    ctrl.set_goal(Goal((1.0, 0.0, 0.8), 0.0), moving)
    ctrl.set_obstacles((pillar,))  # appears under way: brake to rest
    speeds = []
    for k in range(200):
        cmd = ctrl.step(RobotState(0.01 * (k + 2), np.zeros(3), np.array([ctrl.chain.nu[0],
                                   ctrl.chain.nu[1]]), np.array(robot.home, float),
                                   np.zeros(robot.n_arm)))
        speeds.append(abs(cmd.v))
    assert ctrl.info.status == "fallback" and "obstacle" in ctrl.info.message
    assert speeds[-1] < 1e-3 and max(speeds) <= 0.5 + 1e-9


def test_the_cli_eval_says_what_is_wrong(capsys) -> None:
    from sloshless.app.cli import main

    assert main(["rl", "eval", "--env", "wholebody", "--policy", "x.zip"]) == 2
    assert "not a whole-body policy" in capsys.readouterr().err
    assert main(["rl", "eval", "--env", "wholebody", "--fill-height", "0.08"]) == 2
    assert "not with --env wholebody" in capsys.readouterr().err
    assert main(["rl", "distill", "--timeout", "3"]) == 2
    assert "--timeout: only with --env wholebody" in capsys.readouterr().err
    assert main(["rl", "distill", "--env", "wholebody", "--teacher-fill", "0.2"]) == 2
    assert "fill_m" in capsys.readouterr().err


def test_the_eval_reports_json(tmp_path, tiny_policy, capsys) -> None:
    from sloshless.app.cli import main

    path, _ = tiny_policy
    assert main(["rl", "eval", "--env", "wholebody", "--episodes", "1", "--no-nmpc",
                 "--policy", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n"] == 1 and set(out) >= {"reached", "spilled", "inference_ms_p50", "per_goal"}
    assert 0.0 < out["inference_ms_p50"] < 50.0


def test_without_a_shipped_policy_it_says_so(monkeypatch, tmp_path, capsys) -> None:
    """No policy shipped: the service lists rl-wholebody as unavailable with the reason, and
    building it without a policy_path, or evaluating it without --policy, says the same in one
    line."""
    from sloshless.controller.registry import make_controller
    from sloshless.controller.rl import wholebody_controller as wc

    monkeypatch.setattr(wc, "shipped_wholebody_policy_path", lambda: tmp_path / "none.npz")
    assert "sloshless rl distill --env wholebody" in wc.unavailable_reason()
    with pytest.raises(FileNotFoundError, match="no whole-body policy is shipped yet"):
        make_controller("rl-wholebody", default_model(), CupConfig())
    from sloshless.app.cli import main

    assert main(["rl", "eval", "--env", "wholebody", "--episodes", "1"]) == 2
    assert "--policy: no whole-body policy is shipped yet" in capsys.readouterr().err
    from sloshless.app.controllers import ControllerPool

    pool = ControllerPool(default_model().config, Scene.from_scenario(random_scenarios(1, 7)[0]))
    avail = {a.name: a for a in pool.availability()}
    assert not avail["rl-wholebody"].available
    assert "no whole-body policy is shipped yet" in avail["rl-wholebody"].reason
    assert avail["nmpc"].available and avail["baseline"].available


@pytest.mark.parametrize("name", ["jackal-gen3", "ridgeback-ur5e", "table-ur5e"])
def test_the_observation_and_the_chain_are_sized_by_the_robot(name) -> None:
    from tests.robots import shipped_robot

    robot = shipped_robot(name)
    chain = AccelerationChain(robot)
    assert chain.n == robot.n_base_inputs + robot.n_arm
    features = WholeBodyObservation(robot, chain, CupConfig())
    state = _rest(robot)
    features.reset(state)
    obs = features(state, Goal((0.5, 0.0, 0.8), 0.0))
    assert obs.shape == (features.size,) and np.all(np.isfinite(obs))
    cmd = chain.command()
    assert len(cmd.dq) == robot.n_arm
