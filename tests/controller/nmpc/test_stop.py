"""The stopping MPC's pieces and the offline minimum-time stop it is measured against."""

from __future__ import annotations

import numpy as np

from controller.nmpc.config import NmpcConfig
from controller.nmpc.constraints import PathConstraints, state_bounds
from controller.nmpc.costs import P_W_POS, P_W_TILT, P_W_VEL
from controller.nmpc.dynamics import NUV, initial_state
from controller.nmpc.min_time import min_time_stop
from controller.nmpc.stop import motion_signs, no_reversal, stop_bounds, stop_params


def test_the_stop_objective_is_only_stage_parameters(home_q):
    cfg = NmpcConfig()
    P = stop_params(cfg, np.array([0.5, 0.0, 0.8]), 0.1, np.zeros(3), home_q)
    assert P.shape[1] == cfg.horizon_steps + 1
    assert np.all(P[P_W_POS] == 0.0)  # no place to go: only rest
    assert np.all(P[P_W_VEL, :-1] == np.asarray(cfg.stop.velocity)[:, None])
    assert P[P_W_TILT, -1] == cfg.stop.tilt_terminal  # level at the end


def test_no_base_axis_reverses_past_rest(model):
    cfg = NmpcConfig()
    signs = motion_signs(np.array([0.5, -1.0, 0.3, 0, 0, 0, 0, 0]), 0.02)
    assert signs.tolist() == [1.0, -1.0]
    lo, hi = stop_bounds(state_bounds(cfg, model.layout), signs, 0.02)
    assert lo[NUV.start] == -0.02 and hi[NUV.start] == cfg.limits.velocity[0]
    assert hi[NUV.start + 1] == 0.02 and lo[NUV.start + 1] == -cfg.limits.velocity[1]
    nu, acc = no_reversal(np.array([-0.01, -0.2, -0.3, 0, 0, 0, 0, 0]), np.ones(8), signs)
    assert nu[0] == 0.0 and acc[0] == 0.0  # would have crossed rest: held there
    assert nu[1] == -0.2 and nu[2] == -0.3  # still braking; the arm is free to tilt the tray


def test_the_minimum_time_stop_is_bounded_by_the_acceleration_limit(robot, cup, model, home_q):
    cfg = NmpcConfig()
    x0 = initial_state(np.zeros(3), home_q, nu=np.array([1.0, 0, 0, 0, 0, 0, 0, 0]))
    r = min_time_stop(model, PathConstraints(robot, cup, cfg), cfg, x0, N=12)
    assert r.success, r.status
    # no faster than the base's acceleration limit allows (plus the jerk-limited ramp), and
    # slower: the cup's friction and the water hold the deceleration below it
    a, j = cfg.limits.acceleration[0], cfg.limits.jerk[0]
    assert r.time_s > 1.0 / a + 0.5 * a / j
    assert r.time_s < 2.0
