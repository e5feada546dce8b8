"""The stopping MPC's pieces and the offline minimum-time stop it is measured against."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.nmpc.constraints import PathConstraints, state_bounds
from sloshless.controller.nmpc.costs import P_DT, P_W_POS, P_W_SLOSH, P_W_TILT, P_W_VEL
from sloshless.controller.nmpc.dynamics import ACC, ARM, NUV, initial_state, tray_velocity_function
from sloshless.controller.nmpc.min_time import min_time_stop
from sloshless.controller.nmpc.stop import motion_signs, no_reversal, stop_bounds, stop_params


def test_the_stop_objective_is_only_stage_parameters(home_q):
    cfg = NmpcConfig()
    P = stop_params(cfg, np.array([0.5, 0.0, 0.8]), 0.1, np.zeros(3), home_q)
    assert P.shape[1] == cfg.horizon_steps + 1
    assert np.all(P[P_W_POS] == 0.0)  # no place to go: only rest
    t = cfg.stop.dt_s * np.arange(cfg.horizon_steps)  # the stop's own uniform grid
    w = np.asarray(cfg.stop.velocity)[:, None] * (1.0 + cfg.stop.time_weight * t)
    assert np.allclose(P[P_W_VEL, :-1], w)  # motion left late costs more than motion now
    assert np.all(P[P_DT] == cfg.stop.dt_s)
    assert np.all(np.diff(P[P_W_VEL, :-1], axis=1) > 0)
    assert np.all(P[P_W_TILT] == 0.0) and np.all(P[P_W_SLOSH] == 0.0)  # free to tilt, no damping
    tilted = NmpcConfig(stop={"tilt_terminal": 10.0, "time_weight": 0.0})
    P = stop_params(tilted, np.array([0.5, 0.0, 0.8]), 0.1, np.zeros(3), home_q)
    assert P[P_W_TILT, -1] == 10.0
    assert np.all(P[P_W_VEL, :-1] == np.asarray(cfg.stop.velocity)[:, None])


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


@pytest.mark.slow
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


@pytest.mark.slow
def test_the_minimum_time_stop_of_an_axis_just_off_rest(robot, cup, model, home_q):
    """An axis within reverse_tolerance of rest but not at it (straight-2m's e-stop: omega
    -0.015 rad/s, accelerating away from rest) keeps its own sign: IPOPT reported the problem
    infeasible when it was pinned to zero. To the loop's rest criteria it is no slower than to
    exact rest, and the trajectory ends at rest."""
    cfg = NmpcConfig()
    x0 = initial_state(np.zeros(3), home_q, nu=np.array([1.0, -0.015, 0, 0, 0, 0, 0, 0]))
    x0[ACC.start + 1] = -0.2
    r = min_time_stop(model, PathConstraints(robot, cup, cfg), cfg, x0, N=12)
    assert r.success, r.status
    assert r.X.shape == (13, model.nx) and r.U.shape == (12, 8)
    assert np.allclose(r.X[-1, NUV], 0.0, atol=1e-6) and np.allclose(r.X[-1, ACC], 0.0, atol=1e-6)
    assert np.all(r.X[:, NUV.start + 1] <= 1e-6)  # omega never reversed past rest
    tol = np.array([0.01] + [0.02] * 7)
    loose = min_time_stop(model, PathConstraints(robot, cup, cfg), cfg, x0, N=12, rest_tol=tol)
    assert loose.success, loose.status
    assert loose.time_s <= r.time_s + 1e-6
    assert np.all(np.abs(loose.X[-1, NUV]) <= tol + 1e-6)
    # the loop's whole rest set: the tray's world speed too (the arm may not swing it on)
    whole = min_time_stop(model, PathConstraints(robot, cup, cfg), cfg, x0, N=12, rest_tol=tol,
                          tray_speed_tol=0.01, t_guess=loose.time_s)
    assert whole.success, whole.status
    assert loose.time_s - 1e-6 <= whole.time_s <= r.time_s + 1e-6
    v_end = tray_velocity_function(robot)(whole.X[-1, ARM], whole.X[-1, NUV])
    assert np.linalg.norm(np.asarray(v_end)) <= 0.01 + 1e-6
    # started from the exact-rest optimum (feasible for the looser set) it finds the same
    warm = min_time_stop(model, PathConstraints(robot, cup, cfg), cfg, x0, N=12, rest_tol=tol,
                         tray_speed_tol=0.01, warm=r)
    assert warm.success, warm.status
    assert abs(warm.time_s - whole.time_s) < 1e-3
