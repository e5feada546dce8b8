"""Obstacles in the twin: kinematic bodies moved along their motion, contacts, clearances."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.cup import CupConfig
from sloshless.controller.kinematics import TRAY_FRAME, default_model
from sloshless.controller.obstacles import Obstacle
from sloshless.sims.twin import Twin


@pytest.fixture(scope="module")
def robot():
    return default_model()


def ball_at_tray(robot, launch_t: float = 0.1) -> Obstacle:
    """upright's throw (v0 = [0, 2.67, 3.68] m/s) arriving at the still tray's origin."""
    p_tray, _ = robot.frame_pose((0, 0, 0), kin.HOME_Q, TRAY_FRAME)
    v = np.array([0.0, 2.67, 3.68])
    tau = 2.0 / v[1]
    p0 = p_tray - v * tau + np.array([0, 0, 0.5 * 9.81 * tau * tau])
    return Obstacle(name="ball", shape="sphere", radius=0.11, position=tuple(p0),
                    velocity=tuple(v), ballistic=True, launch_t=launch_t)


def test_a_ball_thrown_at_the_tray_is_one_collision(robot):
    ball = ball_at_tray(robot)
    far = Obstacle(name="far", shape="box", size=(0.4, 0.4, 1.0), position=(-3.0, 0.0, 0.0))
    with Twin(robot, CupConfig(), obstacles=[ball, far]) as twin:
        assert twin.obstacles == (ball, far)
        for _ in range(150):  # 1.5 s: flight and landing
            twin.step()
        m = twin.metrics()
    by = {o.name: o for o in m.obstacles}
    assert by["ball"].collided and by["ball"].collisions == 1
    assert by["ball"].min_clearance_m <= 0.0
    assert not by["far"].collided
    # the box's face at x = -2.8; the chassis' rear at x = -0.254 (wheels inside it)
    assert by["far"].min_clearance_m == pytest.approx(2.8 - 0.254, abs=0.01)
    assert m.collisions == 1 and m.min_clearance_m == by["ball"].min_clearance_m
    assert m.cup_fell or m.max_cup_slip_m > 0.005  # the ball knocked the cup


def test_a_walker_moves_along_its_motion_and_misses(robot):
    walker = Obstacle(name="walker", shape="cylinder", radius=0.25, height=1.8,
                      position=(2.0, 3.0, 0.0), velocity=(0.0, -1.0, 0.0))
    with Twin(robot, CupConfig(), obstacles=[walker]) as twin:
        seen = []
        for _ in range(500):
            twin.step()
            seen.append(twin.obstacle_clearances()[0])
        m = twin.metrics()
    assert 280 <= int(np.argmin(seen)) <= 320  # it crosses y = 0 at t = 3 s
    assert seen[-1] > min(seen) + 0.8 and seen[0] > min(seen) + 1.5
    assert m.collisions == 0 and not m.obstacles[0].collided
    assert m.min_clearance_m == pytest.approx(min(seen), abs=0.01)
    assert 0.9 < m.min_clearance_m < 1.2


def test_set_obstacles_validates_and_changes_nothing_on_error(robot):
    with Twin(robot, CupConfig()) as twin:
        assert twin.metrics().min_clearance_m is None
        with pytest.raises(ValueError, match=r"obstacles\[0\] \(x\): height"):
            twin.set_obstacles([{"name": "x", "shape": "cylinder", "radius": 0.1,
                                 "position": [1, 0, 0]}])
        assert twin.obstacles == ()
        twin.set_obstacles([Obstacle(name="s", shape="sphere", radius=0.1,
                                     position=(0.554 + 0.5, -0.138, 0.8))])
        assert twin.obstacle_clearances()[0] == pytest.approx(0.5 - 0.1 - 0.14, abs=0.02)
