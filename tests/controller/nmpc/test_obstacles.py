"""Obstacle avoidance in the NMPC: the stage parameters, the clearance rows, the detour."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from sloshless.controller.interface import Goal
from sloshless.controller.kinova_j2n6s300 import HOME_Q
from sloshless.controller.nmpc.config import GuidanceConfig, NmpcConfig, ObstacleAvoidanceConfig
from sloshless.controller.nmpc.constraints import CLEARANCE_CAP_M, PathConstraints
from sloshless.controller.nmpc.costs import (
    FAR_OBSTACLE,
    OBSTACLE_STRIDE,
    ObstacleParams,
    obstacle_params,
)
from sloshless.controller.nmpc.detour import detour, inflated_discs
from sloshless.controller.nmpc.dynamics import initial_state
from sloshless.controller.nmpc.guidance import Guidance
from sloshless.controller.nmpc.smooth_path import SmoothPath
from sloshless.controller.obstacles import MAX_OBSTACLES, Obstacle
from sloshless.controller.robot_spheres import robot_spheres, sphere_centres

BALL = Obstacle(name="ball", shape="sphere", radius=0.11, position=(1.0, -2.0, 0.6),
                velocity=(0.0, 2.67, 3.68), ballistic=True, launch_t=1.0)
PILLAR = Obstacle(name="pillar", shape="cylinder", radius=0.15, height=2.0,
                  position=(1.6, 0.0, 0.0))


def test_stage_parameters_carry_each_obstacles_predicted_centre():
    times = np.array([0.5, 1.2, 1.6])
    P = obstacle_params([BALL.observed(1.1), PILLAR], times)
    assert P.shape == (OBSTACLE_STRIDE * MAX_OBSTACLES, 3)
    assert np.allclose(P[0:3, 0], BALL.position_at(1.1))  # before its observation: where seen
    assert np.allclose(P[0:3, 1:].T, BALL.positions_at(times[1:]))  # from its observed state
    assert np.allclose(P[3:6, 0], (0.0, 0.0, 0.11))
    assert np.allclose(P[6:9].T, [[1.6, 0.0, 1.0]] * 3)  # the cylinder's centre, static
    assert np.allclose(P[9:12, 0], (0.15, 1.0, 0.0))
    assert np.allclose(P[12:, :], np.asarray(FAR_OBSTACLE * 2)[:, None])
    with pytest.raises(ValueError, match="at most 4"):
        obstacle_params([PILLAR] * 5, times)


def test_kept_obstacle_slots_are_the_fresh_ones_tick_after_tick():
    """A controller's ObstacleParams keeps the slots of static obstacles (reported anew every
    tick by the tracker): each tick's slots are, bit for bit, obstacle_params's; a static
    obstacle that moves, or another grid, gets its own."""
    kept = ObstacleParams()
    box = Obstacle(name="box", shape="box", size=(0.3, 0.4, 0.5), position=(0.5, 1.0, 0.0))
    for k in range(40):
        t = 0.01 * k
        moved = PILLAR.moved_to((1.6, 0.01 * (k // 10), 0.0))  # steps every 10 ticks
        obstacles = [BALL.observed(t + 0.9), moved.observed(t), box.observed(t)]
        times = t + (np.linspace(0.0, 2.0, 21) if k % 7 else np.linspace(0.0, 1.0, 11))
        np.testing.assert_array_equal(kept(obstacles, times), obstacle_params(obstacles, times))


def _rows(pc, x, obstacles):
    P = obstacle_params(obstacles, [0.0])[:, 0]
    rows = pc.obstacle_rows(ca.DM(x), ca.DM(P))
    return np.array([float(ca.evalf(r)) for r in rows])


def test_clearance_rows_measure_the_nearest_sphere(robot, cup):
    cfg = NmpcConfig(obstacles=ObstacleAvoidanceConfig(margin_m=0.05))
    pc = PathConstraints(robot, cup, cfg)
    oc = cfg.obstacles
    x = initial_state(np.zeros(3), np.asarray(HOME_Q), n_liquids=1)
    spheres = robot_spheres(robot, pc.payload)
    centres = sphere_centres(robot, spheres, (0, 0, 0), HOME_Q)
    tray = centres[-1]
    for gap in (0.3, 0.1, 0.0):
        ob = Obstacle(name="s", shape="sphere", radius=0.1,
                      position=(tray[0] + spheres[-1].radius + 0.1 + gap, tray[1], tray[2]))
        rows = _rows(pc, x, [ob])
        true = min(ob.distance(c) - s.radius for s, c in zip(spheres, centres, strict=True))
        assert true == pytest.approx(gap, abs=1e-6)
        # the smooth minimum is below the true one by at most ln(6) / sharpness
        assert (true - oc.margin_m - math.log(6) / oc.sharpness) / oc.row_scale_m - 1e-3 <= \
            rows[0] <= (true - oc.margin_m) / oc.row_scale_m + 1e-3
        assert np.allclose(rows[1:], CLEARANCE_CAP_M / oc.row_scale_m)  # empty slots
    assert rows[0] < 0  # touching: the row is violated by the margin


def test_detour_goes_around_and_keeps_out_of_every_disc():
    discs = inflated_discs([PILLAR], 0.5)
    assert detour((0, 0), (3.0, 0.0), []) == []
    assert detour((0, 0), (3.0, 2.0), discs) == []  # the line is clear
    corners = detour((0, 0), (3.0, 0.0), discs)
    assert corners
    pts = np.array([[0, 0], *corners, [3.0, 0.0]])
    s = np.linspace(0, 1, 200)
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        seg = a + s[:, None] * (b - a)
        assert np.min(np.linalg.norm(seg - [1.6, 0.0], axis=1)) >= 0.65 - 1e-6
    length = sum(np.linalg.norm(b - a) for a, b in zip(pts[:-1], pts[1:], strict=True))
    assert length < 3.0 + 0.6  # about the tangent path, not a wide loop
    # walled in (a ring of discs): no path, nothing planned (the NMPC keeps clear alone)
    ring = [(2.0 * math.cos(a), 2.0 * math.sin(a), 0.6) for a in np.arange(0, 2 * math.pi, 0.5)]
    assert detour((0, 0), (3, 0), ring) == []


def test_guidance_base_path_avoids_a_static_pillar(robot):
    q = np.asarray(HOME_Q)
    p_tray, _ = robot.frame_pose((0, 0, 0), q)
    oc = ObstacleAvoidanceConfig()
    cfg = NmpcConfig(guidance={"shoulder_turn": 0.0, "arm_turn": 0.0})  # the nominal posture
    plain = Guidance(robot, Goal((3.2, 0.0, 0.75), 0.0), np.zeros(3), p_tray, q, cfg.guidance)
    g = Guidance(robot, Goal((3.2, 0.0, 0.75), 0.0), np.zeros(3), p_tray, q, cfg.guidance,
                 obstacles=[PILLAR], obstacle_config=oc)
    assert isinstance(g.path, SmoothPath)
    # without the pillar the path runs straight through where it stands
    straight = plain.path.sample_many(np.linspace(0, plain.path.duration, 400))
    assert np.min(np.hypot(straight[:, 0] - 1.6, straight[:, 1])) < 0.15
    poses = g.path.sample_many(np.linspace(0, g.path.duration, 400))
    assert np.min(np.hypot(poses[:, 0] - 1.6, poses[:, 1])) > 0.15 + 0.3 + oc.margin_m
    assert np.allclose(poses[-1], g.path.end, atol=1e-6)
    # it ends on the placement's heading, within a few cm of it (the arm takes that up)
    assert abs(poses[-1, 2] - g.placement[2]) < 1e-6
    assert np.hypot(*(poses[-1, :2] - g.placement[:2])) < 0.05
    assert np.allclose(g.at(g.path.duration - 1e-9).p_world_tray, g.goal_position, atol=1e-3)
    steps = np.diff(poses[:, :2], axis=0)
    assert np.all(np.linalg.norm(steps, axis=1) < 0.1)  # continuous
    # one continuous motion: from its first to its last centimetre the base never stops (the
    # old legs each ended at rest), nonholonomic (it moves along its heading), and the yaw
    # changes smoothly
    t = np.linspace(0.0, g.path.duration, 2001)
    poses = g.path.sample_many(t)
    v = np.diff(poses[:, :2], axis=0) / np.diff(t)[:, None]
    speed = np.linalg.norm(v, axis=1)
    from_start = np.hypot(*(poses[1:, :2] - poses[0, :2]).T)
    to_end = np.hypot(*(poses[1:, :2] - poses[-1, :2]).T)
    moving = (from_start > 0.05) & (to_end > 0.05)
    assert np.min(speed[moving]) > 0.2
    heading = np.arctan2(v[:, 1], v[:, 0])
    yaw_mid = 0.5 * (poses[1:, 2] + poses[:-1, 2])
    assert np.max(np.abs(np.angle(np.exp(1j * (heading - yaw_mid)))[speed > 0.2])) < 0.02
    assert np.max(np.abs(np.diff(poses[:, 2]))) < 0.01
    assert g.path.duration < 0.7 * 7.31  # the leg-by-leg path took 7.31 s


def test_round_a_pillar_the_shoulder_saves_the_last_turn_and_the_path_keeps_its_width(robot):
    """pillar's goal: the path round the pillar arrives turned away from the goal's heading;
    with the shoulder taking that up the base does not turn in place at the end, and the
    path keeps clear of the pillar by the turned posture's (wider) half-width."""
    q = np.asarray(HOME_Q)
    p_tray, _ = robot.frame_pose((0, 0, 0), q)
    goal = Goal((3.2, 0.0, 0.75), 0.0)
    fixed = Guidance(robot, goal, np.zeros(3), p_tray, q,
                     GuidanceConfig(shoulder_turn=0.0, arm_turn=0.0), obstacles=[PILLAR])
    g = Guidance(robot, goal, np.zeros(3), p_tray, q, GuidanceConfig(), obstacles=[PILLAR])
    assert fixed.arm_yaw == 0.0 and g.arm_yaw != 0.0
    assert g.duration < fixed.duration - 0.5
    assert g.clearance >= fixed.clearance and g.inflate >= fixed.inflate
    assert np.allclose(g.planned_discs[0, 2], PILLAR.radius + g.inflate)
    poses = g.path.sample_many(np.linspace(0, g.duration, 800))
    assert np.min(np.hypot(poses[:, 0] - 1.6, poses[:, 1])) > PILLAR.radius + g.clearance
    # no turn in place at the end: in its last 0.5 s the heading barely changes
    def last_turn(guidance):
        ends = guidance.path.sample_many(np.array([guidance.duration - 0.5, guidance.duration]))
        return abs(ends[1, 2] - ends[0, 2])
    assert last_turn(fixed) > 0.3 and last_turn(g) < 0.05
    assert np.allclose(g.at(g.duration).p_world_tray, goal.position)



def test_guidance_sees_a_new_static_obstacle_block_its_path(robot):
    q = np.asarray(HOME_Q)
    p_tray, _ = robot.frame_pose((0, 0, 0), q)
    cfg = NmpcConfig()
    goal = Goal((3.2, 0.0, 0.75), 0.0)
    plain = Guidance(robot, goal, np.zeros(3), p_tray, q, cfg.guidance)
    assert plain.blocked([PILLAR])  # on the straight line
    aside = PILLAR.moved_to((1.6, 1.5, 0.0))
    assert not plain.blocked([aside])
    # within the NMPC's clearance of the path, but the NMPC need not take the base more than
    # path_margin_m off it: the path is kept (the NMPC deviates)
    beside = PILLAR.moved_to((1.6, 0.15 + plain.clearance - 0.1, 0.0))
    assert not plain.blocked([beside])
    assert plain.blocked([PILLAR.moved_to((1.6, 0.15 + plain.blocking - 0.02, 0.0))])
    moving = PILLAR.model_copy(update={"velocity": (0.0, 0.5, 0.0)})
    assert not plain.blocked([moving])  # the NMPC's alone
    around = Guidance(robot, goal, np.zeros(3), p_tray, q, cfg.guidance, obstacles=[PILLAR])
    assert not around.blocked([PILLAR]) and not around.blocked([PILLAR, aside])
    plain.tau = plain.duration  # passed: nothing left to block
    assert not plain.blocked([PILLAR])
