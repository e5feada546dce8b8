"""The arm's postures that turn the tray (controller.nmpc.arm_turn) and the guidance's use of the
whole arm's turn."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sloshless.controller.angles import yaw_of
from sloshless.controller.interface import Goal
from sloshless.controller.kinematics import EE_FRAME, TRAY_FRAME
from sloshless.controller.kinova_j2n6s300 import HOME_Q, VELOCITY_LIMITS
from sloshless.controller.nmpc.arm_turn import (
    ARM_TURN_STEP,
    MIN_MANIPULABILITY_RATIO,
    ArmTurn,
    ShoulderCircle,
    turn_postures,
)
from sloshless.controller.nmpc.config import GuidanceConfig, LimitsConfig
from sloshless.controller.nmpc.constraints import joint_position_limits
from sloshless.controller.nmpc.guidance import Guidance

LIMITS = LimitsConfig()
WORKSPACE = (LIMITS.workspace_lower, LIMITS.workspace_upper)


@pytest.fixture(scope="module")
def arm(robot) -> ArmTurn:
    return ArmTurn.fit(robot, np.array(HOME_Q), 1.6, 1.0, WORKSPACE)


def test_every_posture_of_the_table_turns_the_tray_level_at_its_height(robot, home_q, arm):
    p0, R0 = robot.frame_pose([0.0, 0.0, 0.0], home_q, TRAY_FRAME)
    assert arm.lower < -1.0 and arm.upper > 1.4  # the home posture's range: -1.3 to 1.6 rad
    assert np.isclose(np.diff(arm.s), ARM_TURN_STEP).all() and 0.0 in arm.s
    q_lo, q_hi = joint_position_limits()
    m0 = robot.manipulability(home_q, EE_FRAME)
    for s, q, p_tab in zip(arm.s, arm.postures, arm.trays, strict=True):
        p, R = robot.frame_pose([0.0, 0.0, 0.0], q, TRAY_FRAME)
        assert math.isclose(math.cos(yaw_of(R) - yaw_of(R0) - s), 1.0, abs_tol=1e-9)
        assert R[2, 2] > math.cos(1e-5)  # level
        assert abs(p[2] - p0[2]) < 1e-5 and np.allclose(p, p_tab)
        assert np.all(q >= q_lo) and np.all(q <= q_hi)
        assert np.all(p >= WORKSPACE[0]) and np.all(p <= WORKSPACE[1])
        assert robot.manipulability(q, EE_FRAME) >= MIN_MANIPULABILITY_RATIO * m0
    # clockwise the manipulability ends it: one step further would fall below the ratio
    beyond = ArmTurn.fit(robot, home_q, 1.6, 1.0, WORKSPACE, VELOCITY_LIMITS)
    assert beyond.lower == arm.lower


def test_between_the_table_s_steps_the_interpolated_tray_is_the_posture_s(robot, arm):
    for s in (-0.95, -0.25, 0.05, 0.65, 1.35):
        p_tab, yaw_tab = arm.tray(s)
        p, R = robot.frame_pose([0.0, 0.0, 0.0], arm.q(s)[0], TRAY_FRAME)
        assert np.linalg.norm(p - p_tab) < 2e-3  # (linear in q and in p: a mm apart at most)
        assert abs(math.remainder(yaw_of(R) - yaw_tab, 2 * math.pi)) < 2e-3
    p, yaw = arm.tray(np.array([0.0, 0.8]))
    assert p.shape == (2, 3) and yaw.shape == (2,)


def test_the_whole_arm_turns_the_tray_faster_than_the_shoulder_alone(robot, home_q, arm):
    """Joints 1 and 5 share the turn: the tray turns about 1.4 times as fast as joint 1 (at
    its 0.63 rad/s limit) alone turns it, and its joints stay within their limits at the
    blend's peak."""
    circle = ShoulderCircle.fit(robot, home_q, 0.8, VELOCITY_LIMITS[0])
    assert arm.rate > 1.3 * circle.rate
    slope = np.abs(np.diff(arm.postures, axis=0)) / ARM_TURN_STEP
    assert np.all(slope * arm.rate <= np.asarray(VELOCITY_LIMITS) + 1e-9)
    assert np.isclose(slope * arm.rate / np.asarray(VELOCITY_LIMITS), 1.0).any()
    # the turn a path of T s offers: its raised-cosine blend peaks at pi/2 times the mean rate
    T = 1.5
    assert math.isclose(arm.reach(T), 2 * T * arm.rate / math.pi)
    assert arm.offers(0.8, T) and not arm.offers(arm.upper + 0.1, 10.0)
    assert not arm.offers(arm.reach(T) + 0.05, T)
    half = ArmTurn.fit(robot, home_q, 1.6, 0.5, WORKSPACE)
    assert math.isclose(half.rate, 0.5 * arm.rate)


def test_the_circle_turns_only_the_first_joint(robot, home_q):
    circle = ShoulderCircle.fit(robot, home_q, 0.8, 0.6)
    q = circle.q(np.array([0.5, -0.3]))
    assert np.allclose(q[:, 1:], home_q[1:])
    for s, qs in zip((0.5, -0.3), q, strict=True):
        p, R = robot.frame_pose([0.0, 0.0, 0.0], qs, TRAY_FRAME)
        p_c, yaw_c = circle.tray(s)
        assert np.allclose(p, p_c, atol=1e-9)
        assert math.isclose(math.cos(yaw_of(R) - yaw_c), 1.0, abs_tol=1e-12)
    assert (circle.lower, circle.upper) == (-0.8, 0.8)


def test_turn_postures_offers_what_the_settings_allow(robot, home_q):
    both = turn_postures(robot, home_q, 0.8, 0.6, 1.4, 1.0, WORKSPACE)
    assert [f.name for f in both] == ["shoulder", "arm"]
    assert both[1].upper == pytest.approx(1.4) and both[1].lower == pytest.approx(-1.3)
    assert [f.name for f in turn_postures(robot, home_q, 0.0, 0.6, 1.4, 1.0, WORKSPACE)] == ["arm"]
    assert turn_postures(robot, home_q, 0.0, 0.6, 0.0, 1.0, WORKSPACE) == ()
    # solved once per robot, posture and settings
    assert turn_postures(robot, home_q, 0.8, 0.6, 1.4, 1.0, WORKSPACE)[1] is both[1]


def test_two_cups_goal_is_reached_sooner_with_the_whole_arm_turning_the_tray(robot, home_q):
    """two-cups' goal (1.5 m ahead, 1 m left, facing left): the whole arm turns the tray
    further than the shoulder alone may (its joints make it within the path's duration), the
    base turns less and arrives sooner; the reference ends on the goal with its heading, and
    the posture it asks for there puts the tray on it."""
    p0 = np.array([0.55, -0.14, 0.8])
    goal = Goal((1.5, 1.0, 0.78), math.pi / 2)
    g = Guidance(robot, goal, np.zeros(3), p0, home_q, GuidanceConfig())
    shoulder = Guidance(robot, goal, np.zeros(3), p0, home_q, GuidanceConfig(arm_turn=0.0))
    assert g.postures.name == "arm" and abs(g.arm_yaw) > abs(shoulder.arm_yaw)
    assert g.postures.offers(g.arm_yaw, g.duration)
    assert g.duration < shoulder.duration - 0.1
    end = g.at(g.duration)
    assert np.allclose(end.p_world_tray, goal.position)
    assert math.isclose(math.cos(end.yaw - goal.yaw), 1.0, abs_tol=1e-9)
    q_end = g.posture(np.array([g.duration]))[0]
    assert np.allclose(q_end, g.postures.q(g.arm_yaw)[0])
    p, R = robot.frame_pose(end.base_pose, q_end)  # (the path's end: a smooth path drifts)
    assert np.allclose(p[:2] + g.arm_offset[:2], goal.position[:2], atol=1e-6)
    assert math.isclose(math.cos(yaw_of(R) - goal.yaw), 1.0, abs_tol=1e-6)
    # from the nominal posture, blending in; the joints' rates stay within their limits
    assert np.allclose(g.posture(np.zeros(1))[0], home_q)
    t = np.linspace(0.0, g.duration, 401)
    rates = np.abs(np.diff(g.posture(t), axis=0)) / np.diff(t)[:, None]
    assert np.all(rates <= np.asarray(VELOCITY_LIMITS) * 1.01)


def test_a_goal_set_with_the_tray_turned_turns_on_from_there(robot, home_q):
    """The last goal left the whole arm turning the tray by 0.8 rad: the next goal's reference
    starts in that posture with the tray's heading as it is, and its turn is timed from there;
    a tray barely turned (an arm's lateral offset) starts from the nominal posture."""
    arm = turn_postures(robot, home_q, 0.8, 0.6, 1.4, 1.0, WORKSPACE)[1]
    q0 = arm.q(0.8)[0]
    base = np.array([0.5, 0.2, 0.3])
    p0, R0 = robot.frame_pose(base, q0, TRAY_FRAME)
    goal = Goal((2.5, 1.5, 0.8), 1.0)
    g = Guidance(robot, goal, base, p0, home_q, GuidanceConfig(), q_start=q0)
    assert g.postures is g.families[1] and g.arm_yaw_start == pytest.approx(0.8)
    start = g.at(0.0)
    assert math.isclose(math.cos(start.yaw - yaw_of(R0)), 1.0, abs_tol=1e-6)
    assert np.allclose(g.posture(np.zeros(1))[0], q0, atol=1e-6)
    assert g.postures.offers(g.arm_yaw, g.duration, g.arm_yaw_start)
    end = g.at(g.duration)
    assert np.allclose(end.p_world_tray, goal.position)
    assert math.isclose(math.cos(end.yaw - goal.yaw), 1.0, abs_tol=1e-9)
    q_end = g.posture(np.array([g.duration]))[0]
    assert np.allclose(q_end, g.postures.q(g.arm_yaw)[0])
    # nearly nominal: no start turn
    q1 = home_q.copy()
    q1[0] += 0.05
    near = Guidance(robot, goal, base, robot.frame_pose(base, q1, TRAY_FRAME)[0], home_q,
                    GuidanceConfig(), q_start=q1)
    assert near.arm_yaw_start == 0.0


def test_a_goal_next_to_the_tray_turned_is_planned_in_finite_time(robot, home_q):
    """The arm left the tray turned 0.6 rad and the next goal is the nominal tray's spot next to
    it: one candidate placement of the arm's turn is 4 mm from the base, a smooth path under the
    speed profile's grid step; it once took 8.5e6 s and its overlap track asked for 32 GiB."""
    arm = turn_postures(robot, home_q, 0.8, 0.6, 1.4, 1.0, WORKSPACE)[1]
    q0 = arm.q(0.6)[0]
    base = np.zeros(3)
    p0, _ = robot.frame_pose(base, q0, TRAY_FRAME)
    goal = Goal((0.55, -0.14, 0.8), 0.0)  # the nominal tray's spot, to the millimetre
    g = Guidance(robot, goal, base, p0, home_q, GuidanceConfig(), q_start=q0)
    assert 0.0 < g.duration < 2.0
    end = g.at(g.duration)
    assert np.allclose(end.p_world_tray, goal.position, atol=1e-6)
