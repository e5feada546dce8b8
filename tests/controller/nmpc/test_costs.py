"""The cost's SO(3) orientation error (seed eq. 6) and the stage parameters."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.nmpc.costs import (
    NP,
    P_DT,
    P_NU_REF,
    P_W_ACC,
    P_W_JERK,
    P_W_POS,
    P_W_TILT,
    P_W_VEL,
    P_W_YAW,
    PARAMS,
    HorizonParams,
    hold_factor,
    horizon_params,
    orientation_error,
    stage_params,
)


def _rz(yaw):
    return Rotation.from_euler("z", yaw).as_matrix()


def test_orientation_error_zero_at_goal():
    R = _rz(0.7)
    assert np.allclose(orientation_error(R, R, lib=np), 0.0)


def test_orientation_error_positive_elsewhere_and_equals_trace_form():
    rng = np.random.default_rng(0)
    R_ref = _rz(-1.2)
    for _ in range(50):
        R = Rotation.from_rotvec(rng.normal(size=3) * rng.uniform(0.01, 3.0)).as_matrix() @ R_ref
        E = orientation_error(R, R_ref, lib=np)
        assert E.shape == (9,)
        assert E @ E > 0
        assert np.isclose(E @ E, 2 * (3 - np.trace(R.T @ R_ref)))


def test_tilt_column_sees_only_the_tilt():
    """The third column of I - R^T R_ref ignores the heading and grows with the tilt."""
    R_ref = _rz(0.3)
    yawed = _rz(1.3)
    assert np.allclose(orientation_error(yawed, R_ref, lib=np)[6:9], 0.0)
    tilted = Rotation.from_euler("y", 0.2).as_matrix() @ R_ref
    assert np.linalg.norm(orientation_error(tilted, R_ref, lib=np)[6:9]) > 0.1


def test_horizon_params_equal_stage_params():
    cfg = NmpcConfig(horizon_s=0.5, dt_s=0.1)  # uniform: every stage weighs the same
    n = 6
    rng = np.random.default_rng(1)
    p = rng.normal(size=(n, 3))
    yaw = rng.normal(size=n)
    base = rng.normal(size=(n, 3))
    phase = np.linspace(0, 1, n)
    q = rng.normal(size=6)
    nu = rng.normal(size=(n, 8))
    P = horizon_params(cfg, p, yaw, base, q, phase, 0.4, nu_ref=nu)
    assert P.shape == (NP, n)
    for k in range(n):
        ref = stage_params(cfg, p[k], yaw[k], base[k], q, phase[k], terminal=k == n - 1,
                           friction_scale=0.4, nu_ref=nu[k])
        assert np.allclose(P[:, k], ref)
    assert np.allclose(P[P_NU_REF, :-1], nu[:-1].T) and np.all(P[P_NU_REF, -1] == 0.0)
    # transport weights light on the tilt, goal weights heavy
    assert P[P_W_TILT, 0] < P[P_W_TILT, n - 2]
    assert P[P_W_POS, 0] < P[P_W_POS, n - 2]


def test_a_non_uniform_grid_puts_each_interval_in_its_stage_and_weighs_it_by_its_length():
    cfg = NmpcConfig(grid=[(2, 0.05), (2, 0.1), (1, 0.2)])
    assert cfg.horizon_steps == 5 and np.isclose(cfg.horizon_s, 0.5) and cfg.dt_s == 0.05
    assert np.allclose(cfg.node_times_s, [0, 0.05, 0.1, 0.2, 0.3, 0.5])
    n = cfg.horizon_steps + 1
    P = horizon_params(cfg, np.zeros((n, 3)), np.zeros(n), np.zeros((n, 3)), np.zeros(6),
                       np.zeros(n))
    assert np.allclose(P[P_DT, :-1], [0.05, 0.05, 0.1, 0.1, 0.2])
    uniform = horizon_params(NmpcConfig(horizon_s=0.5, dt_s=0.1), np.zeros((n, 3)), np.zeros(n),
                             np.zeros((n, 3)), np.zeros(6), np.zeros(n))
    # the square roots of the weights scale with sqrt(dt / mean dt): a stage counts its time
    ratio = P[P_W_POS, :-1] / uniform[P_W_POS, :-1]
    assert np.allclose(ratio, np.sqrt(np.array([0.05, 0.05, 0.1, 0.1, 0.2]) / 0.1))
    assert np.isclose(P[P_W_POS, -1], uniform[P_W_POS, -1])  # the terminal node is not a stage


def test_arrival_grows_the_velocity_and_pose_weights_with_node_time():
    """Where the reference has arrived (WeightsConfig.arrival_velocity_time, arrival_pose_time)
    node k's velocity weights are (1 + c_v t_k) and its pose weights (1 + c_p t_k) times those
    without; nodes not yet arrived and the terminal node keep theirs."""
    cfg = NmpcConfig(horizon_s=0.5, dt_s=0.1,
                     weights={"arrival_velocity_time": 60.0, "arrival_pose_time": 30.0})
    n = 6
    args = (cfg, np.zeros((n, 3)), np.zeros(n), np.zeros((n, 3)), np.zeros(6), np.ones(n))
    plain = horizon_params(*args)
    arrival = np.array([0.0, 0.0, 0.5, 1.0, 1.0, 1.0])
    P = horizon_params(*args, arrival=arrival)
    t = 0.1 * np.arange(n)
    for k in range(n - 1):
        gv, gp = 1 + 60.0 * arrival[k] * t[k], 1 + 30.0 * arrival[k] * t[k]
        assert np.allclose(P[P_W_VEL, k], gv * plain[P_W_VEL, k])
        for row in (P_W_POS, P_W_TILT, P_W_YAW):
            assert np.isclose(P[row, k], gp * plain[row, k])
    assert np.allclose(P[:, :2], plain[:, :2]) and np.allclose(P[:, -1], plain[:, -1])
    assert np.allclose(np.delete(P, np.r_[P_W_VEL, P_W_POS, P_W_TILT, P_W_YAW], axis=0),
                       np.delete(plain, np.r_[P_W_VEL, P_W_POS, P_W_TILT, P_W_YAW], axis=0))
    off = NmpcConfig(horizon_s=0.5, dt_s=0.1,
                     weights={"arrival_velocity_time": 0.0, "arrival_pose_time": 0.0})
    assert np.allclose(horizon_params(off, *args[1:], arrival=arrival),
                       horizon_params(off, *args[1:]))


def test_the_hold_raises_the_velocity_weights_to_the_larger_of_it_and_the_arrival():
    """hold = 1: every stage's velocity weights at least weights.hold_scale times their plain
    value, the arrival's growth where that is larger (not their product); hold = 0.5: half of
    the way; nothing else changes, the terminal node neither."""
    cfg = NmpcConfig(horizon_s=2.0, dt_s=0.5, weights={"arrival_velocity_time": 60.0,
                                                       "hold_scale": 50.0})
    n = 5
    args = (cfg, np.zeros((n, 3)), np.zeros(n), np.zeros((n, 3)), np.zeros(6), np.ones(n))
    arrival = np.ones(n)
    plain = horizon_params(*args)
    grown = horizon_params(*args, arrival=arrival)
    held = horizon_params(*args, arrival=arrival, hold=1.0)
    half = horizon_params(*args, arrival=arrival, hold=0.5)
    growth = 1 + 60.0 * 0.5 * np.arange(n - 1)  # 1, 31, 61, 91
    for k in range(n - 1):
        assert np.allclose(grown[P_W_VEL, k], growth[k] * plain[P_W_VEL, k])
        assert np.allclose(held[P_W_VEL, k], max(growth[k], 50.0) * plain[P_W_VEL, k])
        assert np.allclose(half[P_W_VEL, k], max(growth[k], 25.5) * plain[P_W_VEL, k])
    assert np.allclose(held[:, -1], grown[:, -1])
    assert np.allclose(np.delete(held, P_W_VEL, axis=0), np.delete(grown, P_W_VEL, axis=0))


def test_the_hold_needs_the_reference_arrived_and_the_tray_at_the_goal():
    """hold_factor: 1 once arrived with every error within its bound, 0 at twice any bound or
    before the reference arrives, linear between; each error against its own bound."""
    bounds = (0.008, 1.0, 2.0)  # m, tilt deg, heading deg: all different
    assert hold_factor(1.0, (0.004, 0.5, 1.5), bounds) == 1.0
    assert hold_factor(0.0, (0.0, 0.0, 0.0), bounds) == 0.0
    assert hold_factor(0.5, (0.0, 0.0, 0.0), bounds) == pytest.approx(0.5)
    assert hold_factor(1.0, (0.012, 0.0, 0.0), bounds) == pytest.approx(0.5)
    assert hold_factor(1.0, (0.0, 1.5, 0.0), bounds) == pytest.approx(0.5)   # tilt: 1 deg
    assert hold_factor(1.0, (0.0, 0.0, 3.0), bounds) == pytest.approx(0.5)   # heading: 2 deg
    assert hold_factor(1.0, (0.0, 2.0, 0.0), bounds) == 0.0  # tilted: the arm still levels it
    assert hold_factor(1.0, (0.016, 0.0, 0.0), bounds) == 0.0


def test_grid_must_match_the_horizon_it_is_given_with():
    with pytest.raises(ValueError, match="grid: its intervals sum to 0.5 s, horizon_s is 2 s"):
        NmpcConfig(grid=[(5, 0.1)], horizon_s=2.0)
    with pytest.raises(ValueError, match="first interval"):
        NmpcConfig(grid=[(5, 0.1)], horizon_s=0.5, dt_s=0.05)
    assert NmpcConfig(horizon_s=0.4).grid is None  # a horizon alone: uniform on dt_s


def test_smoothing_weights_fall_to_their_goal_scale():
    """At the goal the acceleration and jerk weights are smoothing_goal_scale of their transport
    values, so the last motions die out quickly (WeightsConfig.smoothing_goal_scale)."""
    cfg = NmpcConfig(horizon_s=0.5, dt_s=0.1, weights={"smoothing_goal_scale": 0.25})
    n = 6
    P = horizon_params(cfg, np.zeros((n, 3)), np.zeros(n), np.zeros((n, 3)), np.zeros(6),
                       np.array([0.0, 0.0, 0.5, 1.0, 1.0, 1.0]))
    w = cfg.weights
    assert np.allclose(P[P_W_JERK, 0], w.jerk) and np.allclose(P[P_W_ACC, 0], w.acceleration)
    assert np.allclose(P[P_W_JERK, 2], 0.625 * np.asarray(w.jerk))
    assert np.allclose(P[P_W_JERK, 3], 0.25 * np.asarray(w.jerk))
    assert np.allclose(P[P_W_ACC, 4], 0.25 * np.asarray(w.acceleration))


def test_each_liquids_slosh_weight_is_scaled_by_its_own_bound(robot):
    """The slosh weights mean the same fraction of every liquid's bound: the default cup's
    factor is 1, a cup filled to 1.5 cm below its rim (half the freeboard) about twice that."""
    import math

    from sloshless.controller.cup import CupConfig
    from sloshless.controller.nmpc.constraints import PathConstraints, slosh_limit_angle

    cfg = NmpcConfig()
    assert np.allclose(PathConstraints(robot, CupConfig(), cfg).slosh_weight_scale, 1.0)
    full = CupConfig(fill_height=0.085)
    scale = PathConstraints(robot, full, cfg).slosh_weight_scale
    m = cfg.margins.spill_margin_min
    expected = math.tan(slosh_limit_angle(CupConfig(), m)) / math.tan(slosh_limit_angle(full, m))
    assert scale.shape == (4,) and np.allclose(scale, expected) and 1.9 < expected < 2.1


def test_a_fuller_cup_gets_a_gentler_reference(robot):
    """The guidance's accelerations scale with the fullest liquid's bound over the default
    cup's (GuidanceConfig.liquid_scaling; the bound ratio is half for a cup filled to 1.5 cm
    below its rim), not at all for the default cup or a payload without liquid."""
    from sloshless.controller.cup import CupConfig
    from sloshless.controller.nmpc.config import GuidanceConfig
    from sloshless.controller.nmpc.constraints import PathConstraints

    cfg = NmpcConfig()
    assert PathConstraints(robot, CupConfig(), cfg).liquid_bound_ratio == 1.0
    ratio = PathConstraints(robot, CupConfig(fill_height=0.085), cfg).liquid_bound_ratio
    assert 0.45 < ratio < 0.55
    g = GuidanceConfig()
    s = g.scaled(ratio)
    assert np.isclose(s.acceleration, ratio * g.acceleration)
    assert np.isclose(s.lateral_acceleration, ratio * g.lateral_acceleration)
    assert np.isclose(s.turn_acceleration, ratio * g.turn_acceleration)
    assert s.speed == g.speed and s.jerk == g.jerk and g.scaled(1.0) is g
    # the reference scales by the ratio to liquid_scaling_power (0.65: the NMPC tilts the
    # tray against the slosh, so a fuller cup follows more than its ratio)
    f = g.for_liquid(ratio)
    assert np.isclose(f.acceleration, ratio ** g.liquid_scaling_power * g.acceleration)
    assert ratio < ratio ** g.liquid_scaling_power < 1.0 and g.for_liquid(1.0) is g
    off = g.model_copy(update={"liquid_scaling": False})
    assert off.for_liquid(ratio) is off
    with pytest.raises(ValueError, match="factor must be in"):
        g.scaled(0.0)


def test_kept_horizon_params_give_fresh_numbers_call_after_call():
    """A controller's HorizonParams keeps the weight rows while the phase, arrival and hold stay
    the same: every call gives, bit for bit, what a fresh one gives with the same arguments, and
    each result is an array of its own."""
    cfg = NmpcConfig()
    n = cfg.horizon_steps + 1
    rng = np.random.default_rng(7)
    kept = HorizonParams(cfg, 0.9, (0.5, 0.3))
    zero, ramp = np.zeros(n), np.linspace(0.0, 1.0, n)
    calls = [(zero, None, 0.0), (zero, None, 0.0), (zero, zero, 0.0), (ramp, ramp, 0.0),
             (ramp, ramp, 0.0), (ramp, ramp, 0.4), (zero, zero, 0.0), (zero, zero, 0.0)]
    last = None
    for phase, arrival, hold in calls:
        refs = (rng.normal(size=(n, 3)), rng.normal(size=n), rng.normal(size=(n, 3)),
                rng.normal(size=(n, 6)))
        nu = rng.normal(size=(n, 8))
        P = kept(*refs, phase, nu_ref=nu, arrival=arrival, hold=hold)
        fresh = HorizonParams(cfg, 0.9, (0.5, 0.3))(*refs, phase, nu_ref=nu, arrival=arrival,
                                                    hold=hold)
        np.testing.assert_array_equal(P, fresh)
        np.testing.assert_array_equal(P, horizon_params(cfg, *refs, phase, 0.9, (0.5, 0.3),
                                                        nu_ref=nu, arrival=arrival, hold=hold))
        if last is not None:
            assert P is not last and not np.shares_memory(P, last)
        last = P
        P[:] = np.nan  # a caller writing into its result spoils nothing kept
    with pytest.raises(ValueError, match="phase"):
        kept(*refs, np.zeros(n - 1))


def _horizon_params_row_by_row(config, p_ref, yaw_ref, base_ref, q_nominal, phase,
                               friction_scale=1.0, frictions=(), nu_ref=None, arrival=None,
                               hold=0.0, params=PARAMS):
    """horizon_params as it was written first, row by row (the reference of the stacked one)."""
    w, Q = config.weights, params
    n = len(phase)
    a = np.clip(np.asarray(phase, float), 0.0, 1.0)
    P = np.zeros((Q.np, n))
    P[Q.ref] = np.asarray(p_ref).T
    P[Q.yaw] = (np.cos(yaw_ref), np.sin(yaw_ref))
    base_ref = np.asarray(base_ref)
    P[Q.base] = (base_ref[:, 0], base_ref[:, 1], np.cos(base_ref[:, 2]), np.sin(base_ref[:, 2]))
    q_nominal = np.asarray(q_nominal, float)
    P[Q.qnom] = q_nominal.T if q_nominal.ndim == 2 else q_nominal[:, None]
    scale = np.ones(n)
    scale[-1] = w.terminal_scale
    P[Q.w_pos] = scale * ((1 - a) * w.position_transport + a * w.position_goal)
    P[Q.w_tilt] = scale * ((1 - a) * w.tilt_transport + a * w.tilt_goal)
    P[Q.w_yaw] = scale * ((1 - a) * w.yaw_transport + a * w.yaw_goal)
    P[Q.w_base] = (1 - a) * w.base_transport + a * w.base_goal
    P[Q.w_posture] = w.posture * (1 - a)
    arm = 1.0 + a * (w.velocity_goal_scale - 1.0)
    base = 1.0 + a * (w.base_velocity_goal_scale - 1.0)
    P[Q.w_vel] = np.asarray(w.velocity, float)[:, None] * np.stack([base, base, *([arm] * 6)])
    smoothing = (1 - a) + a * w.smoothing_goal_scale
    P[Q.w_acc] = np.asarray(w.acceleration)[:, None] * smoothing
    P[Q.w_vel, -1] = w.terminal_rest
    P[Q.w_acc, -1] = w.terminal_rest
    P[Q.w_jerk] = np.asarray(w.jerk)[:, None] * smoothing
    P[Q.w_slosh] = (1 - a) * w.slosh + a * w.slosh_goal
    P[Q.w_slosh, -1] *= 3.0
    P[Q.rho] = w.slack_l1
    P[Q.rho_obstacle] = w.slack_l1_obstacle
    P[Q.l2] = w.slack_l2
    P[Q.mu] = friction_scale
    P[Q.friction] = 0.0
    P[Q.friction.start:Q.friction.start + len(frictions)] = np.asarray(frictions)[:, None]
    P[Q.obstacles] = np.asarray(Q.far_obstacles)[:, None]
    dts = config.intervals_s
    P[Q.dt, :-1] = dts
    P[Q.dt, -1] = dts[-1]
    if nu_ref is not None:
        P[Q.nu_ref, :-1] = np.asarray(nu_ref, float)[:-1].T
    growth = np.ones(n - 1)
    if arrival is not None:
        b = np.clip(np.asarray(arrival, float), 0.0, 1.0)[:-1]
        t = np.concatenate([[0.0], np.cumsum(dts)])[:-1]
        growth = 1.0 + w.arrival_velocity_time * b * t
        P[[Q.w_pos, Q.w_tilt, Q.w_yaw], :-1] *= (1.0 + w.arrival_pose_time * b * t)[None, :]
    if hold > 0.0:
        growth = np.maximum(growth, 1.0 + min(hold, 1.0) * (w.hold_scale - 1.0))
    P[Q.w_vel, :-1] *= growth[None, :]
    P[Q.stage_weights, :-1] *= np.sqrt(dts / dts.mean())[None, :]
    return P


def test_the_stacked_weight_rows_are_the_row_by_row_numbers_bit_for_bit():
    """HorizonParams computes the weight rows stacked (a few array operations instead of one
    per row): every number is the row-by-row formula's exactly, whatever the weights, phase,
    arrival and hold (the closed loop stays bit for bit what it was)."""
    rng = np.random.default_rng(11)
    names = ("position_transport", "position_goal", "tilt_transport", "tilt_goal",
             "yaw_transport", "yaw_goal", "base_transport", "base_goal", "posture", "slosh",
             "slosh_goal", "smoothing_goal_scale", "velocity_goal_scale",
             "base_velocity_goal_scale", "terminal_scale", "terminal_rest",
             "arrival_velocity_time", "arrival_pose_time")
    for trial in range(20):
        weights = {k: float(rng.uniform(0.1, 50.0)) for k in names}
        weights.update(velocity=tuple(rng.uniform(0.1, 5.0, 8)),
                       acceleration=tuple(rng.uniform(0.1, 5.0, 8)),
                       jerk=tuple(rng.uniform(0.01, 1.0, 8)),
                       hold_scale=float(rng.uniform(1.0, 300.0)))
        cfg = NmpcConfig(weights=weights)
        n = cfg.horizon_steps + 1
        refs = (rng.normal(size=(n, 3)), rng.normal(size=n), rng.normal(size=(n, 3)),
                rng.normal(size=(n, 6)))
        phase = np.clip(rng.uniform(-0.3, 1.3, n), -0.2, 1.2) if trial % 3 else np.zeros(n)
        arrival = None if trial % 4 == 0 else rng.uniform(-0.2, 1.2, n)
        hold = float(rng.choice([0.0, 0.3, 1.0, 1.7]))
        nu = rng.normal(size=(n, 8))
        got = HorizonParams(cfg, 0.8, (0.4, 0.6, 0.2))(*refs, phase, nu_ref=nu, arrival=arrival,
                                                       hold=hold)
        want = _horizon_params_row_by_row(cfg, *refs, phase, 0.8, (0.4, 0.6, 0.2), nu_ref=nu,
                                          arrival=arrival, hold=hold)
        np.testing.assert_array_equal(got, want)
