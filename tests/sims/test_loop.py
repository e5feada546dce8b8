"""The one loop: controllers built from the scene, one goal supervision, one "reached"."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller.interface import Goal, RobotState
from sloshless.controller.kinematics import TRAY_FRAME, default_model
from sloshless.controller.kinova_j2n6s300 import HOME_Q
from sloshless.sims import loop
from sloshless.sims.scenario import load_scenario, parse_scenario, scenarios_dir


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


def _tilted_state(t: float, robot, tilt: float) -> RobotState:
    """At rest, the wrist joint turned by ``tilt`` rad (the tray tilts with it)."""
    q = np.array(HOME_Q, float)
    q[4] += tilt
    return RobotState(t=t, base_pose=np.zeros(3), base_twist=np.zeros(2), q=q, dq=np.zeros(6))


def test_a_goal_reached_with_the_tray_tilted_is_not_reached_but_a_stall(robot) -> None:
    state = _tilted_state(0.0, robot, 0.15)
    obs = loop.observe(robot, state)
    assert obs.tray_tilt_deg > 3.0
    sup = loop.GoalSupervisor(loop.ReachCriteria(stall_s=1.0))
    sup.start(Goal(tuple(obs.p_world_tray), obs.tray_yaw), 0.0, 10.0)
    verdicts = [sup.check(loop.observe(robot, _tilted_state(k * 0.1, robot, 0.15))).verdict
                for k in range(25)]
    # at the goal, at rest, but tilted: never reached; no error improves, so a stall per second
    assert "reached" not in verdicts
    assert verdicts.count("stalled") == 2 and verdicts[10] == "stalled" and sup.stalls == 2
    level = loop.GoalSupervisor()
    p, R = robot.frame_pose(np.zeros(3), HOME_Q, TRAY_FRAME)
    level.start(Goal(tuple(p), float(np.arctan2(R[1, 0], R[0, 0]))), 0.0, 10.0)
    assert level.check(loop.observe(robot, _state())).verdict == "reached"


def test_progress_is_no_stall_and_stopping_short_is(robot) -> None:
    p, _ = robot.frame_pose(np.zeros(3), HOME_Q, TRAY_FRAME)
    sup = loop.GoalSupervisor(loop.ReachCriteria(stall_s=1.0))
    sup.start(Goal(tuple(p + [1.0, 0.0, 0.0]), 0.0), 0.0, 30.0, controls_yaw=False)
    verdicts = []
    for k in range(40):  # the base drives towards the goal at 0.1 m/s: progress every tick
        s = _state(k * 0.1, twist=(0.1, 0.0))
        s.base_pose = np.array([0.01 * k, 0.0, 0.0])
        verdicts.append(sup.check(loop.observe(robot, s)).verdict)
    assert set(verdicts) == {None}
    for k in range(40, 60):  # stopped 0.6 m short
        s = _state(k * 0.1)
        s.base_pose = np.array([0.39, 0.0, 0.0])
        verdicts.append(sup.check(loop.observe(robot, s)).verdict)
    assert verdicts.count("stalled") == 1 and verdicts.index("stalled") == 49


def test_settling_on_the_goal_is_no_stall(robot) -> None:
    # the tray on the goal and level, a joint still turning slowly (not at rest): the goal is
    # not reached yet, but nothing to re-plan either (a re-plan took the tray off the goal)
    p, R = robot.frame_pose(np.zeros(3), HOME_Q, TRAY_FRAME)
    sup = loop.GoalSupervisor(loop.ReachCriteria(stall_s=1.0))
    sup.start(Goal(tuple(p + [0.004, 0.0, 0.0]), float(np.arctan2(R[1, 0], R[0, 0]))), 0.0, 30.0)
    moving = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.1])
    verdicts = [sup.check(loop.observe(robot, _state(k * 0.1, dq=moving))).verdict
                for k in range(40)]
    assert set(verdicts) == {None} and sup.stalls == 0
    # 2 cm off it, the same: a stall
    sup.start(Goal(tuple(p + [0.02, 0.0, 0.0]), float(np.arctan2(R[1, 0], R[0, 0]))), 0.0, 30.0)
    verdicts = [sup.check(loop.observe(robot, _state(k * 0.1, dq=moving))).verdict
                for k in range(40)]
    assert "stalled" in verdicts


def test_replan_prefers_the_controllers_own() -> None:
    calls = []

    class Plain:
        def set_goal(self, goal, state):
            calls.append("set_goal")

    class Own(Plain):
        def replan(self, goal, state):
            calls.append("replan")

    loop.replan(Plain(), Goal((0.0, 0.0, 0.8), 0.0), _state())
    loop.replan(Own(), Goal((0.0, 0.0, 0.8), 0.0), _state())
    assert calls == ["set_goal", "replan"]
