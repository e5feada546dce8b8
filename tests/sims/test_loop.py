"""The one loop: controllers built from the scene, one goal supervision, one "reached"."""

from __future__ import annotations

import numpy as np
import pytest

from controller.interface import Goal, RobotState
from controller.kinematics import TRAY_FRAME, default_model
from controller.kinova_j2n6s300 import HOME_Q
from sims import loop
from sims.scenario import load_scenario, parse_scenario, scenarios_dir


@pytest.fixture(scope="module")
def robot():
    return default_model()


def _state(t=0.0, twist=(0.0, 0.0), dq=(0.0,) * 6) -> RobotState:
    return RobotState(t=t, base_pose=np.zeros(3), base_twist=np.array(twist), q=np.array(HOME_Q),
                      dq=np.array(dq))


def test_the_nmpc_plans_with_the_contact_friction_the_twin_has(monkeypatch) -> None:
    """low-friction: the tray's 0.3 times the cup's 0.5. The service once planned with 0.5."""
    sc = load_scenario(scenarios_dir() / "low-friction.yaml")
    scene = loop.Scene.from_scenario(sc)
    seen = {}

    def fake_make(name, robot, payload, config):
        seen[name] = (payload, config)
        return object()

    monkeypatch.setattr(loop, "make_controller", fake_make)
    loop.build_controller("nmpc", None, scene)
    loop.build_controller("baseline", None, scene)
    assert seen["nmpc"][0].objects[0].friction == pytest.approx(0.15)
    assert scene.payload.objects[0].friction == 0.5  # the truth keeps the cup's coefficient
    assert seen["baseline"][1] is None  # the scenario's config is for its own controller


def test_the_model_override_is_the_only_difference_from_the_truth() -> None:
    base = load_scenario(scenarios_dir() / "straight-2m.yaml").model_dump(exclude_none=True)
    base.pop("payload")
    override = [{"name": "cup", "radius": 0.035, "height": 0.1, "mass": 0.05, "friction": 0.3,
                 "fill_height": 0.07}]
    sc = parse_scenario({**base, "model": {"payload": override}})
    scene = loop.Scene.from_scenario(sc)
    assert scene.payload.objects[0].friction == 0.5 and scene.model.objects[0].friction == 0.3
    slippery = parse_scenario({**base, "twin": {"tray_friction": 0.5},
                               "model": {"payload": override}})
    assert loop.Scene.from_scenario(slippery).model.objects[0].friction == 0.3  # as written


def test_config_goes_to_the_scenarios_controller_only() -> None:
    scene = loop.Scene.of(None)
    scene = loop.Scene(payload=scene.payload, model=scene.model, controller="nmpc",
                       controller_config={"horizon_s": 1.5})
    assert scene.config_for("nmpc") == {"horizon_s": 1.5} and scene.config_for("rl") is None


def test_observe_matches_the_kinematics(robot) -> None:
    obs = loop.observe(robot, _state(twist=(0.5, 0.0)))
    p, _ = robot.frame_pose(np.zeros(3), HOME_Q, TRAY_FRAME)
    assert obs.p_world_tray == pytest.approx(p)
    assert obs.tray_speed == pytest.approx(0.5, abs=1e-9)  # the base drives straight


def test_reached_needs_the_tolerance_rest_and_settle_time(robot) -> None:
    p, _ = robot.frame_pose(np.zeros(3), HOME_Q, TRAY_FRAME)
    sup = loop.GoalSupervisor(loop.ReachCriteria(settle_s=0.1))
    sup.start(Goal(tuple(p + [0.005, 0.0, 0.0]), 0.0), 0.0, 10.0, controls_yaw=False)
    assert sup.check(loop.observe(robot, _state(0.0, twist=(0.05, 0.0)))).verdict is None  # moving
    assert sup.check(loop.observe(robot, _state(0.01))).verdict is None  # settling
    assert sup.check(loop.observe(robot, _state(0.11))).verdict == "reached"
    far = loop.GoalSupervisor()
    far.start(Goal(tuple(p + [0.02, 0.0, 0.0]), 0.0), 0.0, 1.0, controls_yaw=False)
    assert far.check(loop.observe(robot, _state(0.5))).verdict is None
    check = far.check(loop.observe(robot, _state(1.0)))
    assert check.verdict == "timeout" and check.pos_err_m == pytest.approx(0.02, abs=1e-9)


def test_yaw_is_judged_only_when_controlled(robot) -> None:
    p, R = robot.frame_pose(np.zeros(3), HOME_Q, TRAY_FRAME)
    yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    for controls, verdict in ((True, None), (False, "reached")):
        sup = loop.GoalSupervisor()
        sup.start(Goal(tuple(p), yaw + 0.2), 0.0, 10.0, controls_yaw=controls)
        assert sup.check(loop.observe(robot, _state())).verdict == verdict
