"""The baseline controller on an ideal kinematic robot (no pybullet: controller/ stands alone)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.baseline import (
    QUINTIC_PEAK_ACC,
    QUINTIC_PEAK_JERK,
    QUINTIC_PEAK_VEL,
    BaselineConfig,
    BaselineController,
    quintic,
    straight_duration,
    turn_duration,
    wrap_angle,
)
from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Goal, RobotState
from sloshless.controller.kinematics import TRAY_FRAME, default_model
from sloshless.controller.registry import make_controller

DT = 0.01


@pytest.fixture(scope="module")
def robot():
    return default_model()


def simulate(robot, ctrl, goal: Goal, pose=(0.0, 0.0, 0.0), t_max: float = 20.0):
    """Integrate the commands exactly (unicycle + joints) at 100 Hz; returns the log."""
    pose = np.array(pose, dtype=float)
    q = np.array(kin.HOME_Q)
    state = RobotState(0.0, pose.copy(), np.zeros(2), q.copy(), np.zeros(6))
    ctrl.set_goal(goal, state)
    log = {"t": [], "p": [], "R": [], "v": [], "omega": [], "dq": [], "phase": []}
    for k in range(int(t_max / DT)):
        cmd = ctrl.step(state)
        v, omega, dq = cmd.v, cmd.omega, np.asarray(cmd.dq)
        yaw = pose[2]
        if abs(omega) > 1e-12:
            pose = pose + [v / omega * (math.sin(yaw + omega * DT) - math.sin(yaw)),
                           -v / omega * (math.cos(yaw + omega * DT) - math.cos(yaw)), omega * DT]
        else:
            pose = pose + [v * DT * math.cos(yaw), v * DT * math.sin(yaw), 0.0]
        q = q + dq * DT
        state = RobotState((k + 1) * DT, pose.copy(), np.array([v, omega]), q.copy(), dq.copy())
        p, R = robot.frame_pose(pose, q, TRAY_FRAME)
        for key, val in (("t", state.t), ("p", p), ("R", R), ("v", v), ("omega", omega),
                         ("dq", dq), ("phase", ctrl.info.message)):
            log[key].append(val)
    return {k: np.array(v) if k != "phase" else v for k, v in log.items()}


def tray_yaw(R: np.ndarray) -> float:
    return math.atan2(R[1, 0], R[0, 0])


def test_quintic_time_scaling() -> None:
    s0, ds0, dds0 = quintic(0.0)
    s1, ds1, dds1 = quintic(1.0)
    assert (s0, ds0, dds0, s1, ds1, dds1) == pytest.approx((0, 0, 0, 1, 0, 0))
    taus = np.linspace(0, 1, 2001)
    vals = np.array([quintic(t) for t in taus])
    assert vals[:, 1].max() == pytest.approx(QUINTIC_PEAK_VEL, rel=1e-4)
    assert np.abs(vals[:, 2]).max() == pytest.approx(QUINTIC_PEAK_ACC, rel=1e-4)
    jerk = np.gradient(vals[:, 2], taus)
    assert np.abs(jerk).max() == pytest.approx(QUINTIC_PEAK_JERK, rel=1e-2)
    T = straight_duration(2.0, v_max=1.0, a_max=2.0, j_max=10.0)
    assert QUINTIC_PEAK_VEL * 2.0 / T <= 1.0 + 1e-12
    assert QUINTIC_PEAK_ACC * 2.0 / T**2 <= 2.0 + 1e-12
    assert QUINTIC_PEAK_JERK * 2.0 / T**3 <= 10.0 + 1e-12
    assert straight_duration(0.0, 1, 1, 1) == 0.0


def test_turn_duration_bounds_the_tray_acceleration_including_centripetal() -> None:
    r, a_max = 0.57, 2.0
    T = turn_duration(math.pi, r, v_max=1.0, a_max=a_max, j_max=10.0, omega_max=1.5)
    taus = np.linspace(0, 1, 1001)
    vals = np.array([quintic(t) for t in taus])
    omega = math.pi * vals[:, 1] / T
    alpha = math.pi * vals[:, 2] / T**2
    acc = r * np.hypot(alpha, omega**2)
    assert acc.max() <= a_max * 1.001
    assert (r * omega).max() <= 1.0 + 1e-9 and omega.max() <= 1.5 + 1e-9
    jerk_use = QUINTIC_PEAK_JERK * math.pi * r / T**3 / 10.0
    # and not needlessly slow: some limit is met
    active = max((r * omega).max() / 1.0, omega.max() / 1.5, acc.max() / a_max, jerk_use)
    assert active > 0.98
    # a short, quick turn is bound by the acceleration (centripetal included)
    T = turn_duration(0.5, r, v_max=5.0, a_max=a_max, j_max=1e3, omega_max=10.0)
    omega = 0.5 * vals[:, 1] / T
    alpha = 0.5 * vals[:, 2] / T**2
    assert r * np.hypot(alpha, omega**2).max() == pytest.approx(a_max, rel=0.03)


def test_reaches_a_goal_ahead_with_a_level_tray_within_limits(robot) -> None:
    cfg = BaselineConfig()
    ctrl = BaselineController(robot, CupConfig(), cfg)
    goal = Goal((2.0, 0.0, 0.75), 0.0)
    log = simulate(robot, ctrl, goal, t_max=10.0)
    err = np.linalg.norm(log["p"][-1] - np.array(goal.position))
    assert err < 2e-3
    assert abs(wrap_angle(tray_yaw(log["R"][-1]) - goal.yaw)) < math.radians(0.5)
    assert ctrl.info.message == "hold" and ctrl.info.status == "ok"
    # the tray stays level all the way
    tilt = np.degrees(np.arccos(np.clip(log["R"][:, 2, 2], -1, 1)))
    assert tilt.max() < 1.0
    # speed and acceleration of the tray within the limits (finite differences at 100 Hz)
    vel = np.diff(log["p"], axis=0) / DT
    speed = np.linalg.norm(vel, axis=1)
    acc = np.linalg.norm(np.diff(vel, axis=0) / DT, axis=1)
    assert speed.max() <= cfg.max_tray_speed * 1.05
    assert acc.max() <= cfg.max_tray_acc * 1.15
    assert speed.max() > 0.8 * cfg.max_tray_speed  # it does use its limits
    # joint rates within the Jaco2's limits
    assert np.all(np.abs(log["dq"]) <= np.array(kin.VELOCITY_LIMITS) + 1e-9)
    # the sequence: face, drive, (turn), arm, hold
    phases = list(dict.fromkeys(log["phase"]))
    assert phases[0] == "turn" and "drive" in phases and phases[-2:] == ["arm", "hold"]


def test_nonholonomic_plan_turns_for_a_goal_behind(robot) -> None:
    ctrl = BaselineController(robot, CupConfig())
    goal = Goal((-1.5, 0.2, 0.80), math.pi)
    log = simulate(robot, ctrl, goal, t_max=12.0)
    assert np.linalg.norm(log["p"][-1] - np.array(goal.position)) < 2e-3
    assert abs(wrap_angle(tray_yaw(log["R"][-1]) - math.pi)) < math.radians(0.5)
    assert np.abs(log["omega"]).max() > 0.5  # it turned on the spot
    assert log["v"].max() > 0.5 and log["v"].min() > -0.02  # facing the goal, it drove forwards


def test_backs_up_when_that_needs_less_turning(robot) -> None:
    goal = Goal((-1.0, -0.14, 0.80), 0.0)  # behind, same heading
    log = simulate(robot, BaselineController(robot, CupConfig()), goal, t_max=8.0)
    assert log["v"].min() < -0.3 and np.abs(log["omega"]).max() < 0.2
    assert np.linalg.norm(log["p"][-1] - np.array(goal.position)) < 2e-3
    forward_only = BaselineController(robot, CupConfig(), {"allow_reverse": False})
    log = simulate(robot, forward_only, goal, t_max=14.0)
    assert log["v"].min() > -0.02 and np.abs(log["omega"]).max() > 0.5
    assert np.linalg.norm(log["p"][-1] - np.array(goal.position)) < 2e-3


def test_arm_only_goal_moves_the_tray_in_a_straight_line(robot) -> None:
    ctrl = BaselineController(robot, CupConfig())
    p0, _ = robot.frame_pose((0, 0, 0), kin.HOME_Q, TRAY_FRAME)
    goal = Goal(tuple(p0 + np.array([0.0, 0.0, 0.2])), 0.0)  # straight up 20 cm
    log = simulate(robot, ctrl, goal, t_max=3.0)
    assert np.all(log["v"] == 0.0) and np.all(log["omega"] == 0.0)  # base stands
    assert log["phase"][0] == "arm"
    path = log["p"] - p0
    lateral = np.linalg.norm(path[:, :2], axis=1)
    assert lateral.max() < 2e-3  # straight up, within 2 mm
    assert path[-1, 2] == pytest.approx(0.2, abs=1e-3)


def test_idle_without_goal_and_bad_goals(robot) -> None:
    ctrl = make_controller("baseline", robot, CupConfig())
    state = RobotState(0.0, np.zeros(3), np.zeros(2), np.array(kin.HOME_Q), np.zeros(6))
    cmd = ctrl.step(state)
    assert (cmd.v, cmd.omega) == (0.0, 0.0) and not np.any(cmd.dq)
    assert ctrl.info.status == "idle"
    with pytest.raises(ValueError, match="finite"):
        ctrl.set_goal(Goal((float("nan"), 0.0, 0.8)), state)
    ctrl.set_goal(Goal((1.0, 0.0, 0.8)), state)
    ctrl.set_goal(None, state)
    assert ctrl.step(state).v == 0.0 and ctrl.info.status == "idle"
    with pytest.raises(ValueError, match="max_tray_speed"):
        BaselineController(robot, CupConfig(), {"max_tray_speed": -1.0})
    with pytest.raises(ValueError, match="extra|Extra"):
        BaselineController(robot, CupConfig(), {"turbo": True})


def test_takes_a_payload_or_a_cup(robot) -> None:
    """``make_controller`` hands the baseline a Payload; a CupConfig becomes a one-cup payload."""
    from sloshless.controller.payload import Payload

    two = Payload.model_validate([
        {"name": "a", "radius": 0.03, "height": 0.1, "mass": 0.05, "friction": 0.5,
         "position": [-0.06, 0.0], "fill_height": 0.06},
        {"name": "b", "radius": 0.03, "height": 0.1, "mass": 0.05, "friction": 0.5,
         "position": [0.06, 0.0]},
    ])
    assert make_controller("baseline", robot, two).payload is two
    one = make_controller("baseline", robot, CupConfig()).payload
    assert one.names == ["cup"] and one.objects[0].position == (0.0, 0.0)
    with pytest.raises(TypeError, match="payload must be a Payload, a CupConfig or a list"):
        make_controller("baseline", robot, {"radius": 0.03})
