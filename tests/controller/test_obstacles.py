"""The obstacle model: motion (one definition), what a tracker observes, distances, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sloshless.controller.cup import GRAVITY
from sloshless.controller.kinematics import default_model
from sloshless.controller.kinova_j2n6s300 import HOME_Q
from sloshless.controller.obstacles import Obstacle, ObstacleError, check_goals, parse_obstacles
from sloshless.controller.robot_spheres import robot_spheres, sphere_centres

BALL = {"name": "ball", "shape": "sphere", "radius": 0.11, "position": [1.0, -2.0, 0.6],
        "velocity": [0.0, 2.67, 3.68], "ballistic": True, "launch_t": 1.0}


def test_static_walker_and_ball_follow_their_motion():
    pillar = Obstacle(name="p", shape="cylinder", radius=0.15, height=2.0, position=(1.2, 0, 0))
    assert np.allclose(pillar.position_at(7.0), [1.2, 0, 0])
    assert not pillar.moving
    walker = Obstacle(name="w", shape="cylinder", radius=0.25, height=1.8,
                      position=(2.5, 2.0, 0.0), velocity=(0.0, -0.6, 0.0))
    assert np.allclose(walker.position_at(2.0), [2.5, 0.8, 0.0])
    assert np.allclose(walker.velocity_at(2.0), [0, -0.6, 0])
    ball = Obstacle.model_validate(BALL)
    assert np.allclose(ball.position_at(0.5), BALL["position"])  # at rest before launch_t
    assert np.allclose(ball.velocity_at(0.5), 0.0)
    tau = 0.4
    expect = np.array([1.0, -2.0 + 2.67 * tau, 0.6 + 3.68 * tau - 0.5 * GRAVITY * tau * tau])
    assert np.allclose(ball.position_at(1.0 + tau), expect)
    assert np.allclose(ball.velocity_at(1.0 + tau), [0, 2.67, 3.68 - GRAVITY * tau])
    t_land = ball.landing_time()
    assert ball.position_at(t_land)[2] == pytest.approx(0.11, abs=1e-9)
    assert np.allclose(ball.position_at(t_land + 3.0), ball.position_at(t_land))
    assert np.allclose(ball.velocity_at(t_land + 0.1), 0.0)


def test_observed_state_predicts_the_same_path_only_once_thrown():
    ball = Obstacle.model_validate(BALL)
    before = ball.observed(0.9)
    assert before.velocity is None and not before.ballistic  # at rest: not known to be thrown
    seen = ball.observed(1.3)
    assert seen.ballistic and seen.launch_t == pytest.approx(1.3)
    for t in (1.3, 1.5, 1.8, 2.5):
        assert np.allclose(seen.position_at(t), ball.position_at(t), atol=1e-9)
    walker = Obstacle(name="w", shape="sphere", radius=0.2, position=(0, 0, 1.0),
                      velocity=(1.0, 0.0, 0.0), launch_t=2.0)
    assert np.allclose(walker.observed(3.0).position_at(4.0), walker.position_at(4.0))


@pytest.mark.parametrize("dt", [0.4, 1.0, 1.3, 2.2, 9.0])
def test_rebased_is_the_same_motion_on_a_restarted_clock(dt):
    ball = Obstacle.model_validate(BALL)  # thrown at 1.0 s, lands at about 1.9 s
    walker = Obstacle(name="w", shape="cylinder", radius=0.25, height=1.8,
                      position=(2.5, 2.0, 0.0), velocity=(0.0, -0.6, 0.0), launch_t=0.5)
    pillar = Obstacle(name="p", shape="cylinder", radius=0.15, height=2.0, position=(1.2, 0, 0))
    for ob in (ball, walker, pillar):
        moved = ob.rebased(dt)
        for t in (0.0, 0.2, 0.7, 1.5, 4.0):
            assert np.allclose(moved.position_at(t), ob.position_at(t + dt), atol=1e-9), (ob, t)
            assert np.allclose(moved.velocity_at(t), ob.velocity_at(t + dt), atol=1e-9), (ob, t)
    assert ball.rebased(0.4).launch_t == pytest.approx(0.6)  # still to come: keeps its delay
    landed = ball.rebased(9.0)
    assert landed.velocity is None and not landed.ballistic  # lies where it landed
    assert ball.rebased(1.3).ballistic and ball.rebased(1.3).launch_t == 0.0  # flies on


def test_signed_distances_of_each_shape():
    s = Obstacle(name="s", shape="sphere", radius=0.5, position=(0, 0, 1))
    assert s.distance([2, 0, 1]) == pytest.approx(1.5)
    assert s.distance([0, 0, 1]) == pytest.approx(-0.5)
    c = Obstacle(name="c", shape="cylinder", radius=0.2, height=1.0, position=(0, 0, 0))
    assert c.distance([1.0, 0, 0.5]) == pytest.approx(0.8)
    assert c.distance([0, 0, 1.5]) == pytest.approx(0.5)
    assert c.distance([0.6, 0, 1.3]) == pytest.approx(0.5)
    assert c.contains([0.1, 0, 0.2])
    b = Obstacle(name="b", shape="box", size=(1.0, 2.0, 1.0), position=(0, 0, 0))
    assert b.distance([1.5, 0, 0.5]) == pytest.approx(1.0)
    assert b.distance([0, 0, 0.5]) == pytest.approx(-0.5)
    assert b.capsule()[0] == pytest.approx(0.5 * math.hypot(1.0, 2.0))


@pytest.mark.parametrize("item, message", [
    ({"name": "p", "shape": "cylinder", "radius": 0.1, "position": [1, 0, 0]},
     "obstacles[0] (p): height: a cylinder needs radius and height"),
    ({"name": "p", "shape": "sphere", "radius": 0.1, "size": [1, 1, 1], "position": [1, 0, 1]},
     "obstacles[0] (p): size: not a field of a sphere"),
    ({"name": "p", "shape": "sphere", "radius": 0.3, "position": [1, 0, 0.1]},
     "obstacles[0] (p): position: below the floor"),
    ({"name": "p", "shape": "sphere", "radius": 0.1, "position": [1, 0, 1], "ballistic": True},
     "obstacles[0] (p): ballistic: a thrown obstacle needs its launch velocity"),
    ({"name": "p", "shape": "sphere", "radius": 0.1, "position": [1, 0, 1], "speed": 2},
     "obstacles[0] (p): speed: unknown field"),
    ({"name": "p", "shape": "cone", "radius": 0.1, "position": [1, 0, 1]},
     "obstacles[0] (p): shape: Input should be"),
    ({"name": "p", "shape": "sphere", "radius": 0.1, "position": [1, 0, 1],
      "velocity": [50, 0, 0]}, "obstacles[0] (p): velocity: speed above 30 m/s"),
])
def test_bad_obstacles_are_one_line_naming_obstacle_and_field(item, message):
    with pytest.raises(ObstacleError) as exc:
        parse_obstacles([item])
    assert str(exc.value).startswith(message)
    assert "\n" not in str(exc.value)


def test_duplicate_names_and_goal_inside():
    a = {"name": "a", "shape": "sphere", "radius": 0.2, "position": [1, 0, 1]}
    with pytest.raises(ObstacleError, match=r"obstacles\[1\] \(a\): name: duplicate"):
        parse_obstacles([a, a])
    obs = parse_obstacles([a])
    with pytest.raises(ObstacleError, match=r"obstacles\[0\] \(a\): position: goal 1 .* inside"):
        check_goals(obs, [(3, 0, 1), (1.1, 0, 1)])
    check_goals(obs, [(3, 0, 1)])


def test_robot_spheres_cover_the_tray_and_base():
    robot = default_model()
    spheres = robot_spheres(robot)
    centres = sphere_centres(robot, spheres, (0.0, 0.0, 0.0), HOME_Q)
    p_tray, _ = robot.frame_pose((0, 0, 0), HOME_Q)
    tray = [s for s in spheres if s.name == "tray"][0]
    i = spheres.index(tray)
    assert np.linalg.norm(centres[i] - p_tray) < 1e-9
    assert tray.radius >= math.hypot(0.14, 0.11)
    front = spheres[0]
    # the chassis corner (x 0.254, y 0.215, z 0.29) lies in the front base sphere
    assert np.linalg.norm(np.array([0.254, 0.215, 0.29]) - centres[0]) <= front.radius


def test_positions_at_is_position_at_at_each_time():
    times = np.linspace(0.0, 3.0, 31)
    for ob in (Obstacle.model_validate(BALL),
               Obstacle(name="w", shape="box", size=(1, 1, 1), position=(0, 0, 0),
                        velocity=(0.5, 0.1, 0.0), launch_t=1.0),
               Obstacle(name="s", shape="sphere", radius=0.2, position=(1, 1, 1))):
        assert np.allclose(ob.positions_at(times), [ob.position_at(t) for t in times])


def _in_capsule(p: np.ndarray, centre: np.ndarray, capsule: np.ndarray, tol: float = 1e-9
                ) -> bool:
    """Whether the point ``p`` lies within the capsule ``(rho, half_height, rounding)`` about
    ``centre`` (the NMPC's obstacle model)."""
    rho, half, rounding = capsule
    d = p - centre
    a = max(math.hypot(d[0], d[1]) - rho, 0.0)
    b = max(abs(d[2]) - half, 0.0)
    return math.hypot(a, b) <= rounding + tol


def test_a_swept_capsule_holds_a_falling_ball_over_each_interval():
    """A steep lob falls 0.35 m between two nodes 50 ms apart (more than a tray and a cup):
    the swept capsule of each node holds the whole ball over the interval to the next node,
    so it cannot pass between them unseen; at the last node it is the ball itself."""
    ball = Obstacle(name="ball", shape="sphere", radius=0.11, position=(3.0, -2.0, 3.6),
                    velocity=(0.2, 3.0, 0.0), ballistic=True, launch_t=1.0)
    times = np.array([1.60, 1.65, 1.70, 1.80, 2.00])
    centres, capsules = ball.swept_capsules(times)
    assert centres.shape == capsules.shape == (5, 3)
    for k in range(4):
        for t in np.linspace(times[k], times[k + 1], 21):
            c = ball.position_at(t)
            # every point of the ball's surface within the capsule: its centre within the
            # capsule's core by the radius
            assert _in_capsule(c, centres[k], capsules[k] - (0.0, 0.0, ball.radius))
    falls = -np.diff(ball.positions_at(times[:2])[:, 2])[0]
    assert falls > 0.3
    assert capsules[-1] == pytest.approx((0.0, 0.0, 0.11))
    assert centres[-1] == pytest.approx(ball.position_at(times[-1]))
    # a static obstacle is its own capsule at every time
    pillar = Obstacle(name="pillar", shape="cylinder", radius=0.15, height=2.0,
                      position=(1.0, 0.0, 0.0))
    c, caps = pillar.swept_capsules(times)
    assert caps == pytest.approx(np.tile(pillar.capsule(), (5, 1)))
    assert c == pytest.approx(np.tile(pillar.position_at(0.0) + pillar.centre_offset, (5, 1)))
