"""Guidance: the placement, the turn-drive-turn base path and its time parametrisation."""

from __future__ import annotations

import math

import numpy as np

from sloshless.controller.angles import wrap_angle
from sloshless.controller.interface import Goal
from sloshless.controller.nmpc.config import GuidanceConfig
from sloshless.controller.nmpc.guidance import BasePath, Guidance, SmoothRamp


def test_smooth_ramp_respects_limits_and_arrives():
    for d in (0.05, 1.0, 4.0, -2.0):
        r = SmoothRamp.plan(d, 0.8, 1.0)
        t = np.linspace(0, r.duration, 2001)
        s, v = np.array([r.sample(x) for x in t]).T
        assert math.isclose(s[-1], d, abs_tol=1e-9) and abs(v[-1]) < 1e-9 and s[0] == 0
        assert np.abs(v).max() <= 0.8 + 1e-9
        assert np.abs(np.diff(v) / np.diff(t)).max() <= 1.0 + 1e-3


def test_path_turns_drives_turns_to_the_placement():
    cfg = GuidanceConfig(overlap=0.0)
    start, end = np.array([0.0, 0.0, 0.0]), np.array([-2.0, 0.5, math.pi])
    path = BasePath.plan(start, end, cfg)
    assert np.allclose(path.sample(0.0), start)
    final = path.sample(path.duration)
    assert np.allclose(final[:2], end[:2]) and math.isclose(math.cos(final[2] - end[2]), 1.0)
    # nonholonomic: between samples the base moves along its heading only
    t = np.linspace(0, path.duration, 3000)
    poses = np.array([path.sample(x) for x in t])
    d = np.diff(poses[:, :2], axis=0)
    lateral = -np.sin(poses[:-1, 2]) * d[:, 0] + np.cos(poses[:-1, 2]) * d[:, 1]
    assert np.abs(lateral).max() < 1e-3 * np.abs(d).max() + 1e-9


def test_a_placement_behind_facing_away_is_driven_to_in_reverse():
    # 4 m behind the base, facing as the base does: forward takes two half turns, reverse none
    start, end = np.array([0.0, 0.0, 0.0]), np.array([-4.0, 0.3, 0.1])
    path = BasePath.plan(start, end, GuidanceConfig())
    forward = BasePath.plan(start, end, GuidanceConfig(reverse=False))
    assert path.duration < forward.duration - 1.0
    t = np.linspace(0, path.duration, 3000)
    poses = path.sample_many(t)
    assert np.allclose(poses[-1], end, atol=1e-6)
    assert np.abs(poses[:, 2]).max() < 0.2  # it never turns round
    d = np.diff(poses[:, :2], axis=0)
    along = np.cos(poses[:-1, 2]) * d[:, 0] + np.sin(poses[:-1, 2]) * d[:, 1]
    lateral = -np.sin(poses[:-1, 2]) * d[:, 0] + np.cos(poses[:-1, 2]) * d[:, 1]
    assert along.max() <= 1e-9 and np.abs(lateral).max() < 1e-3 * np.abs(d).max()
    assert forward.segments[1].distance > 0 > path.segments[1].distance
    # a base already driving forward keeps driving forward
    assert BasePath.plan(start, end, GuidanceConfig(), speed=0.5).duration == forward.duration
    # and a goal ahead is driven to forward
    ahead = BasePath.plan(start, np.array([4.0, 0.3, 0.1]), GuidanceConfig())
    assert ahead.segments[1].distance > 0


def test_placement_puts_the_nominal_tray_on_the_goal(robot, home_q):
    goal = Goal((-1.5, 0.2, 0.8), math.pi)
    cfg = GuidanceConfig(shoulder_turn=0.0, arm_turn=0.0)  # (the arm turns no part of it)
    g = Guidance(robot, goal, np.zeros(3), np.array([0.55, -0.14, 0.8]), home_q, cfg)
    assert not g.direct
    p, R = robot.frame_pose(g.placement, home_q)
    assert np.allclose(p[:2], goal.position[:2], atol=1e-6)
    assert math.isclose(math.cos(math.atan2(R[1, 0], R[0, 0]) - goal.yaw), 1.0, abs_tol=1e-6)
    end = g.at(g.duration)
    assert np.allclose(end.p_world_tray, goal.position)


def test_reference_waits_for_a_lagging_tray(robot, home_q):
    goal = Goal((3.0, 0.0, 0.8), 0.0)
    p0 = np.array([0.55, -0.14, 0.8])
    g = Guidance(robot, goal, np.zeros(3), p0, home_q, GuidanceConfig())
    for k in range(400):  # the tray never moves
        g.advance(0.01 * k, p0)
    assert g.tau < 0.5 * g.duration
    assert np.linalg.norm(g.at(g.tau).p_world_tray - p0) <= GuidanceConfig().lag_stop + 0.02


def test_nearby_goal_is_direct(robot, home_q):
    goal = Goal((0.6, -0.1, 0.75), 0.0)
    g = Guidance(robot, goal, np.zeros(3), np.array([0.55, -0.14, 0.8]), home_q, GuidanceConfig())
    assert g.direct and g.duration == 0.0
    p, yaw, base, phase = g.horizon_arrays(0.1 * np.arange(6))
    assert np.allclose(p, goal.position) and np.allclose(base, g.placement)


def test_the_reference_arrives_over_the_last_arrive_time_of_its_path(robot, home_q):
    cfg = GuidanceConfig()
    g = Guidance(robot, Goal((3.0, 0.0, 0.8), 0.0), np.zeros(3), np.array([0.55, -0.14, 0.8]),
                 home_q, cfg)
    T, a = g.duration, cfg.arrive_time
    offsets = np.array([0.0, T - a - 0.01, T - a / 2, T, T + 1.0])
    assert np.allclose(g.arrival(offsets), [0.0, 0.0, 0.5, 1.0, 1.0])
    near = Guidance(robot, Goal((0.6, -0.1, 0.75), 0.0), np.zeros(3),
                    np.array([0.55, -0.14, 0.8]), home_q, cfg)
    assert near.direct  # a direct goal: the distance phase (the tray 10 cm off: partly arrived)
    near.advance(0.0, np.array([0.5, -0.1, 0.75]))
    b = near.arrival(np.zeros(3))
    assert np.allclose(b, near.horizon_arrays(np.zeros(3))[3]) and 0.0 < b[0] < 1.0


def test_vectorised_samples_equal_the_scalar_ones():
    for d in (0.0, 0.05, 1.0, -2.0):
        r = SmoothRamp.plan(d, 0.8, 1.0)
        t = np.linspace(-0.5, r.duration + 0.5, 501)
        assert np.allclose(r.sample_many(t), [r.sample(x)[0] for x in t], rtol=0, atol=1e-12)
    for overlap in (0.0, 0.3):
        cfg = GuidanceConfig(overlap=overlap)
        path = BasePath.plan(np.array([0.2, -0.1, 0.4]), np.array([-2.0, 0.5, math.pi]), cfg)
        t = np.linspace(-0.2, path.duration + 0.2, 701)
        expected = np.array([path.sample(x) for x in t])
        assert np.allclose(path.sample_many(t), expected, rtol=0, atol=1e-12)


def test_overlapped_path_is_nonholonomic_shorter_and_ends_on_the_placement():
    start, end = np.array([0.2, -0.1, 0.4]), np.array([-2.0, 0.5, math.pi])
    plain = BasePath.plan(start, end, GuidanceConfig(overlap=0.0))
    path = BasePath.plan(start, end, GuidanceConfig(overlap=0.4))
    assert path.track is not None and path.duration < plain.duration - 0.5
    assert np.allclose(path.sample(0.0), start)
    _assert_a_unicycle_s_to(path, end)


def _assert_a_unicycle_s_to(path: BasePath, end: np.ndarray) -> None:
    """``path`` ends on ``end``, its base moves along its heading (at each step's midpoint) and
    really curves meanwhile (it turns while it drives)."""
    final = path.sample(path.duration)
    assert np.hypot(*(final[:2] - end[:2])) < 1e-5
    assert math.isclose(math.cos(final[2] - end[2]), 1.0)
    t = np.linspace(0, path.duration, 3000)
    poses = path.sample_many(t)
    d = np.diff(poses[:, :2], axis=0)
    yaw_mid = path.sample_many(0.5 * (t[:-1] + t[1:]))[:, 2]
    lateral = -np.sin(yaw_mid) * d[:, 0] + np.cos(yaw_mid) * d[:, 1]
    assert np.abs(lateral).max() < 1e-3 * np.abs(d).max() + 1e-9
    moving = np.hypot(*d.T) > 1e-4
    turning = np.abs(np.diff(poses[:, 2])) > 1e-4
    assert np.any(moving & turning)


def test_a_turn_may_overlap_all_of_the_drive():
    """overlap_fraction 1: a turn may run wholly while the base drives (a turn shorter than the
    drive starts with it, or ends with it): the path is quicker than with half, still the
    unicycle's and still ends on the placement."""
    start, end = np.array([0.0, 0.0, 0.0]), np.array([-0.95, 0.23, -2.14])  # goal-behind's
    half = BasePath.plan(start, end, GuidanceConfig(overlap_fraction=0.5))
    whole = BasePath.plan(start, end, GuidanceConfig(overlap_fraction=1.0))
    assert whole.duration < half.duration - 0.15
    turn1, drive, turn2 = whole.segments
    assert whole.starts[1] == 0.0 or whole.starts[1] + drive.duration >= turn1.duration - 1e-9
    _assert_a_unicycle_s_to(whole, end)


def test_a_goal_to_the_side_takes_the_quicker_smooth_path_and_a_nearby_one_stays_direct(
        robot, home_q):
    """goal-side's goal: the smooth path (leaving along the heading, one blended corner,
    arriving along the final heading) beats turn-drive-turn (its turns overlapping the drive by
    half at most: wholly, turn-drive-turn is the quicker) and is taken without any obstacle;
    the base still ends where the arm reaches the goal."""
    from sloshless.controller.nmpc.smooth_path import SmoothPath

    p0 = np.array([0.55, -0.14, 0.8])
    goal = Goal((0.5, 1.5, 0.8), math.pi / 2)
    # the base turns all of it
    cfg = GuidanceConfig(shoulder_turn=0.0, arm_turn=0.0, overlap_fraction=0.5)
    g = Guidance(robot, goal, np.zeros(3), p0, home_q, cfg)
    plain = BasePath.plan(np.zeros(3), g.placement, cfg)
    assert isinstance(g.path, SmoothPath) and not g.direct
    assert g.duration < plain.duration - 0.3
    end = g.at(g.duration)
    assert np.allclose(end.p_world_tray, goal.position) and end.phase == 1.0
    assert np.hypot(*(np.asarray(g.path.end[:2]) - g.placement[:2])) < 0.05
    near = Guidance(robot, Goal((0.6, -0.1, 0.75), 0.1), np.zeros(3), p0, home_q,
                    GuidanceConfig())
    assert near.direct and near.duration == 0.0


def test_the_shoulder_takes_up_part_of_a_turn_where_that_is_quicker(robot, home_q):
    """two-cups' goal (1.5 m ahead, 1 m left, facing left): the arm's first joint turns the tray
    part of the way round, so the base turns less and arrives sooner; the reference still ends
    on the goal with its heading, and the posture it asks for there puts the tray on it (the
    shoulder alone: the whole arm's turn is tests/controller/nmpc/test_arm_turn.py's)."""
    p0 = np.array([0.55, -0.14, 0.8])
    goal = Goal((1.5, 1.0, 0.78), math.pi / 2)
    cfg = GuidanceConfig(arm_turn=0.0)
    g = Guidance(robot, goal, np.zeros(3), p0, home_q, cfg)
    fixed = Guidance(robot, goal, np.zeros(3), p0, home_q,
                     GuidanceConfig(shoulder_turn=0.0, arm_turn=0.0))
    assert fixed.arm_yaw == 0.0 and g.arm_yaw != 0.0 and g.postures.name == "shoulder"
    assert g.duration < fixed.duration - 0.15
    assert abs(g.arm_yaw) <= g.postures.reach(g.duration) and abs(g.arm_yaw) <= cfg.shoulder_turn
    # the base faces less far round
    assert abs(wrap_angle(g.placement[2])) < abs(wrap_angle(fixed.placement[2])) - 0.2
    end = g.at(g.duration)
    assert np.allclose(end.p_world_tray, goal.position)
    assert math.isclose(math.cos(end.yaw - goal.yaw), 1.0, abs_tol=1e-9)
    q_end = g.posture(np.array([g.duration]))[0]
    assert math.isclose(abs(q_end[0] - home_q[0]), abs(g.arm_yaw))
    assert np.allclose(q_end[1:], home_q[1:])
    p, R = robot.frame_pose(g.placement, q_end)
    assert np.allclose(p[:2] + g.arm_offset[:2], goal.position[:2], atol=1e-6)
    assert math.isclose(math.cos(math.atan2(R[1, 0], R[0, 0]) - goal.yaw), 1.0, abs_tol=1e-9)
    # it blends in from the nominal posture; the reference's tray follows the posture's
    assert np.allclose(g.posture(np.zeros(1))[0], home_q)
    mid = 0.5 * g.duration
    ref = g.at(mid)
    pb, Rb = robot.frame_pose(ref.base_pose, g.posture(np.array([mid]))[0])
    assert math.isclose(math.cos(math.atan2(Rb[1, 0], Rb[0, 0]) - ref.yaw), 1.0, abs_tol=1e-9)
    assert np.allclose(pb[:2] + g.blend(np.array([mid]))[0] * g.arm_offset[:2],
                       ref.p_world_tray[:2], atol=1e-6)


def test_jerk_limited_ramp_respects_speed_acceleration_and_jerk():
    for d, v_max in ((0.02, 1.9), (0.3, 1.9), (1.45, 1.9), (4.0, 1.9), (-1.0, 2.5)):
        r = SmoothRamp.plan(d, v_max, 3.0, 30.0)
        t = np.linspace(0, r.duration, 40001)
        s, v = np.array([r.sample(x) for x in t]).T
        assert math.isclose(s[-1], d, abs_tol=1e-9) and abs(v[-1]) < 1e-9 and s[0] == 0
        assert np.allclose(r.sample_many(t), s, rtol=0, atol=1e-12)
        assert np.allclose(np.gradient(s, t)[5:-5], v[5:-5], atol=1e-4)  # ds/dt is the speed
        a = np.diff(v) / np.diff(t)
        assert np.abs(v).max() <= v_max + 1e-9 and np.abs(a).max() <= 3.0 + 1e-3
        assert np.abs(np.diff(a) / np.diff(t)[1:]).max() <= 30.0 * 1.01
    # the jerk-limited ramp reaches its acceleration sooner: quicker than the raised cosine's
    assert SmoothRamp.plan(2.0, 1.9, 3.0, 30.0).duration < SmoothRamp.plan(2.0, 1.9, 3.0).duration
    # a long distance at full speed: two ramps of v/a + a/j, then cruise
    r = SmoothRamp.plan(4.0, 1.9, 3.0, 30.0)
    assert math.isclose(r.ramp, 1.9 / 3.0 + 0.1) and math.isclose(r.cruise, 1.9)


def test_base_velocities_are_the_paths_own(robot, home_q):
    goal = Goal((0.0, -1.5, 0.7), -1.5)
    g = Guidance(robot, goal, np.zeros(3), np.array([0.55, -0.14, 0.8]), home_q,
                 GuidanceConfig())
    assert not g.direct
    t = np.linspace(0.0, g.duration, 401)
    nu = g.base_velocities(t)
    poses = g.path.sample_many(t)
    yaw_rate = np.gradient(np.unwrap(poses[:, 2]), t)
    assert np.allclose(nu[1:-1, 1], yaw_rate[1:-1], atol=0.02)
    speed = np.hypot(*np.gradient(poses[:, :2], t, axis=0).T)
    assert np.allclose(np.abs(nu[1:-1, 0]), speed[1:-1], atol=0.02)
    assert np.all(g.base_velocities(np.array([g.duration + 0.1, 5.0])) == 0.0)  # at rest after


def test_arm_offset_blends_in_from_rest_to_rest(robot, home_q):
    """The reference tray takes up the arm's offset (height, lateral) smoothly: it starts on
    the tray, ends on the goal, and the offset's rate is zero at both ends."""
    p0 = robot.frame_pose(np.zeros(3), home_q)[0]  # the nominal tray at the start
    goal = Goal((2.0, 0.0, 0.75), 0.0)
    g = Guidance(robot, goal, np.zeros(3), p0, home_q, GuidanceConfig())
    T = g.duration
    b = g.blend(np.array([0.0, 1e-3, 0.5 * T, T - 1e-3, T]))
    assert b[0] == 0.0 and b[-1] == 1.0 and math.isclose(b[2], 0.5)
    assert b[1] < 1e-5 and 1.0 - b[3] < 1e-5
    assert np.allclose(g.at(0.0).p_world_tray, p0, atol=1e-6)
    assert np.allclose(g.at(T).p_world_tray, goal.position)


def test_the_path_modules_do_not_import_the_guidance():
    """profiles, base_path, smooth_path, placement and the reference clock stand below the
    guidance (no import circle: none of them imports controller.nmpc.guidance), and there is
    one TRACK_STEP."""
    import ast
    from pathlib import Path

    from sloshless.controller.nmpc import guidance, profiles, smooth_path

    for module in ("profiles", "smooth_path", "base_path", "placement", "reference_clock"):
        tree = ast.parse((Path(guidance.__file__).parent / f"{module}.py").read_text())
        imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        assert "sloshless.controller.nmpc.guidance" not in imported, module
    assert guidance.TRACK_STEP is profiles.TRACK_STEP is smooth_path.TRACK_STEP
    assert guidance.SmoothRamp is profiles.SmoothRamp


def test_wrap_angles_is_wrap_angle_elementwise():
    from sloshless.controller.angles import wrap_angles

    a = np.array([-7.0, -math.pi, -1.0, 0.0, 0.5, math.pi, 3.5, 10.0, 1e-12])
    assert np.allclose(wrap_angles(a), [wrap_angle(float(x)) for x in a], rtol=0, atol=1e-15)
    assert wrap_angles(np.array([math.pi]))[0] == math.pi  # (-pi, pi], as wrap_angle


def test_horizon_references_are_the_separate_methods_numbers(robot, home_q):
    """What the NMPC takes every tick in one call (the path sampled once) is, bit for bit, what
    horizon_arrays, posture, base_velocities and arrival give: on turn-drive-turn, on a smooth
    path and for a direct goal, all along the path; the clock moves on exactly as one that never
    gave its references (advance compares the tray with the reference the call kept)."""
    import copy

    from sloshless.controller.nmpc.config import NmpcConfig
    from sloshless.controller.nmpc.smooth_path import SmoothPath

    p0 = np.array([0.55, -0.14, 0.8])
    times = NmpcConfig().node_times_s
    side = GuidanceConfig(shoulder_turn=0.0, arm_turn=0.0, overlap_fraction=0.5)
    cases = [(Goal((-2.0, 0.0, 0.8), 0.0), GuidanceConfig()), (Goal((0.5, 1.5, 0.8), 1.5), side),
             (Goal((0.6, -0.1, 0.75), 0.1), GuidanceConfig())]
    kinds = []
    for goal, cfg in cases:
        g = Guidance(robot, goal, np.zeros(3), p0, home_q, cfg)
        kinds.append("direct" if g.direct else type(g.path).__name__)
        twin = copy.deepcopy(g)
        for k in range(0, 800, 7):
            tray = g.at(g.tau).p_world_tray + np.array([0.02, -0.01, 0.0]) * math.sin(k)
            g.advance(0.01 * k, tray)
            twin.advance(0.01 * k, tray)
            assert g.tau == twin.tau and g.goal_distance == twin.goal_distance
            refs = g.horizon_references(times)
            for got, want in zip(refs, (*g.horizon_arrays(times), g.posture(times),
                                        g.base_velocities(times), g.arrival(times)), strict=True):
                np.testing.assert_array_equal(got, want)
    assert kinds == ["BasePath", SmoothPath.__name__, "direct"]


def test_a_ramp_sampled_wholly_before_or_after_it_gives_its_end_values():
    """SmoothRamp.sample_many of times all before its start or after its end (a path's turns,
    most of the time) takes its two end values, bit for bit the full evaluation (the sign of a
    zero too); the turn profiles are kept, -0.0 and 0.0 apart."""
    from sloshless.controller.nmpc.profiles import turn_profile

    rng = np.random.default_rng(5)
    for d, jerk in ((1.3, None), (-0.7, None), (2.0, 30.0), (-0.2, 30.0), (-1e-12, None)):
        r = SmoothRamp.plan(d, 0.8, 1.0, jerk)
        T = r.duration
        for t in (rng.uniform(-2.0, -1e-9, 25), rng.uniform(T, T + 2.0, 25),
                  np.r_[-1.0, T, T + 1.0, np.inf, -np.inf]):
            got = r.sample_many(t)
            want = r._sample_many(t) if T > 0 else np.full(t.shape, r.distance)
            np.testing.assert_array_equal(got, want)
            assert np.array_equal(np.signbit(got), np.signbit(want))
    cfg = GuidanceConfig()
    assert turn_profile(0.4, cfg) is turn_profile(0.4, cfg)
    assert math.copysign(1.0, turn_profile(-0.0, cfg).distance) == -1.0
    assert math.copysign(1.0, turn_profile(0.0, cfg).distance) == 1.0
