"""The twin in a process of its own (``settings.twin_process``) is the twin the loop steps itself
with a command latency of one control period at least: the same states, bit for bit, tick after
tick; and a twin process that dies makes the bridge not ok with a message, never a hang."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.app.bridges.sim import SimBridge
from sloshless.app.bridges.sim_process import SimProcessBridge, inner_twin_config
from sloshless.app.errors import BridgeError
from sloshless.controller.interface import Command
from sloshless.controller.kinematics import RobotModel
from sloshless.sims.config import TwinConfig
from sloshless.sims.scenario import load_scenario, scenarios_dir


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel()


def _with_latency(config: TwinConfig, latency_s: float) -> TwinConfig:
    return config.model_copy(update={"realism": config.realism.model_copy(
        update={"command_latency_s": latency_s})})


def _command(k: int, n_arm: int) -> Command:
    """A varied command: the base weaving, the arm's joints each at its own rate."""
    return Command(v=0.4 * np.sin(k / 15.0), omega=0.3 * np.cos(k / 10.0),
                   dq=0.2 * np.sin(k / 12.0 + np.arange(n_arm)))


def _state_vector(bridge) -> np.ndarray:
    r = bridge.read()
    s = r.state
    return np.concatenate([[s.t], s.base_pose, s.base_twist, s.q, s.dq, r.tray.position,
                           [r.water.slosh_deg, r.cup.slip_m]])


@pytest.mark.parametrize("configured_s, total_s", [(0.0, 0.01), (0.03, 0.03)])
def test_the_twin_in_its_process_is_the_twin_with_a_command_latency_of_a_period_at_least(
        robot: RobotModel, configured_s: float, total_s: float) -> None:
    """The scenario's own latency (``configured_s``) where it is a period or more, else one
    period (``total_s``)."""
    sc = load_scenario(scenarios_dir() / "two-cups.yaml")
    pose = (sc.robot.base.x, sc.robot.base.y, sc.robot.base.yaw)
    here = SimBridge(robot, sc.payload, pose, sc.robot.q, 100.0,
                     twin_config=_with_latency(sc.twin, total_s))
    there = SimProcessBridge(robot, sc.payload, pose, sc.robot.q, 100.0,
                             twin_config=_with_latency(sc.twin, configured_s))
    here.connect()
    there.connect()
    try:
        assert there.status().ok
        for k in range(100):
            np.testing.assert_array_equal(_state_vector(there), _state_vector(here),
                                          err_msg=f"tick {k}")
            cmd = _command(k, robot.n_arm) if k < 60 or k > 80 else Command.zero(robot.n_arm)
            for b in (here, there):
                b.send(cmd)
                b.advance()
        assert np.abs(there.read().state.base_twist).max() > 0.05  # it moves
        # a reset starts it again at the start, at rest, and the pipeline runs on from there
        state = there.reset()
        assert state.t == 0.0 and np.allclose(state.base_pose, pose)
        for _ in range(3):
            there.send(Command.zero(robot.n_arm))
            there.advance()
        assert there.read().state.t == pytest.approx(0.03)
        assert np.allclose(there.read().state.base_twist, 0.0)
    finally:
        there.close()
        here.close()


def test_the_latency_the_twin_keeps_is_the_configured_one_less_a_period() -> None:
    assert inner_twin_config(_with_latency(TwinConfig(), 0.03), 100.0) \
        .realism.command_latency_s == pytest.approx(0.02)
    assert inner_twin_config(TwinConfig(), 100.0).realism.command_latency_s == 0.0


def test_a_twin_process_that_dies_makes_the_bridge_not_ok_with_why(robot: RobotModel) -> None:
    bridge = SimProcessBridge(robot, load_scenario(scenarios_dir() / "straight-2m.yaml").payload)
    bridge.connect()
    try:
        bridge.advance()
        bridge._process.kill()
        bridge._process.join(5.0)
        with pytest.raises(BridgeError, match="the twin's process exited"):
            for _ in range(3):  # the step in flight may have been answered before the kill
                bridge.send(Command.zero(robot.n_arm))
                bridge.advance()
        status = bridge.status()
        assert not status.ok and "exited" in status.message
        bridge.stop()  # stopping a dead twin is not an error
    finally:
        bridge.close()
    assert not bridge.status().connected
