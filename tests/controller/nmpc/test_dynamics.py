"""The prediction model: tray motion by the chain rule; the discretisation vs fine integration."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sloshless.controller.cup import GRAVITY
from sloshless.controller.nmpc.dynamics import (
    ACC,
    ARM,
    NUV,
    POSE,
    initial_state,
    tray_velocity_function,
)

SLOSH = slice(25, 29)  # the one cup's pendulum


def _fk_world(robot, x):
    return robot.frame_pose(x[POSE], x[ARM])


def test_tray_at_rest_feels_gravity_only(model, home_q):
    p, R, f, w, a = (np.asarray(v) for v in model.motion(home_q, np.zeros(8), np.zeros(8)))
    assert np.allclose(f.ravel(), R.T @ [0, 0, GRAVITY], atol=1e-9)
    assert np.allclose(w, 0) and np.allclose(a, 0)


def test_tray_acceleration_matches_finite_differences(robot, model, home_q):
    """f_tray by the symbolic chain rule equals R^T (p'' - g) from pinocchio finite differences."""
    rng = np.random.default_rng(3)
    nu = rng.uniform(-0.5, 0.5, 8)
    acc = rng.uniform(-1.0, 1.0, 8)
    x0 = initial_state(np.array([0.3, -0.2, 0.7]), home_q, nu, acc)

    def state_at(t):
        x = x0.copy()
        x[NUV] = nu + acc * t
        x[ARM] = home_q + nu[2:] * t + acc[2:] * t**2 / 2
        # base: integrate the unicycle finely
        sol = solve_ivp(
            lambda s, y: [
                (nu[0] + acc[0] * s) * np.cos(y[2]),
                (nu[0] + acc[0] * s) * np.sin(y[2]),
                nu[1] + acc[1] * s,
            ],
            (0, t) if t > 0 else (0, 1e-12),
            x0[POSE],
            rtol=1e-12,
            atol=1e-12,
        )
        x[POSE] = sol.y[:, -1] if t > 0 else x0[POSE]
        return x

    h = 1e-3
    ps = [_fk_world(robot, state_at(t))[0] for t in (0.0, h, 2 * h)]
    a_fd = (ps[2] - 2 * ps[1] + ps[0]) / h**2  # at t = h
    xm = state_at(h)
    _, R = _fk_world(robot, xm)
    f_fd = R.T @ (a_fd + [0, 0, GRAVITY])
    _, _, f, _, _ = model.motion(xm[ARM], xm[NUV], xm[ACC])
    assert np.allclose(np.asarray(f).ravel(), f_fd, atol=2e-3)


def test_discrete_step_equals_fine_integration(model, home_q):
    """One 0.1 s step of the discretised model against a tight-tolerance ODE solve."""
    rng = np.random.default_rng(7)
    x0 = initial_state(
        np.array([0.1, 0.2, 0.4]),
        home_q + rng.uniform(-0.2, 0.2, 6),
        rng.uniform(-0.4, 0.4, 8),
        rng.uniform(-1.5, 1.5, 8),
        np.array([0.05, -0.03, 0.2, 0.1]),
    )
    u = rng.uniform(-8, 8, 8)
    rhs = model.continuous_rhs()
    sol = solve_ivp(
        lambda t, x: np.asarray(rhs(x, u)).ravel(), (0, 0.1), x0, rtol=1e-10, atol=1e-12
    )
    x_fine = sol.y[:, -1]
    x_step = np.asarray(model.step(x0, u, 0.1)).ravel()
    err = np.abs(x_step - x_fine)
    exact = np.r_[2:3, 3:9, 9:17, 17:25]  # yaw, q, nu, acc are polynomials: exact
    assert err[exact].max() < 1e-9
    assert err[0:2].max() < 1e-6  # base x, y by RK4
    # water: RK4 on a quadratically interpolated drive (angles rad, rates rad/s)
    assert err[SLOSH][:2].max() < 1e-3
    assert err[SLOSH][2:].max() < 1e-2
    assert x_step.shape == (model.nx,) == (29,)


def test_prediction_over_a_horizon_tracks_fine_integration(model, home_q):
    """Twenty steps (a 2 s horizon) stay close to the fine solution: slosh angle within 0.3 deg."""
    rng = np.random.default_rng(11)
    x = initial_state(np.zeros(3), home_q)
    rhs = model.continuous_rhs()
    x_fine = x.copy()
    for _k in range(20):
        u = rng.uniform(-3, 3, 8)
        u[0] = 4.0 * np.sign(np.sin(_k))  # drive the base back and forth
        x = np.asarray(model.step(x, u, 0.1)).ravel()
        x_fine = solve_ivp(
            lambda t, y, u=u: np.asarray(rhs(y, u)).ravel(), (0, 0.1), x_fine, rtol=1e-10,
            atol=1e-12,
        ).y[:, -1]
    assert np.degrees(np.abs(x[SLOSH][:2] - x_fine[SLOSH][:2]).max()) < 0.3
    assert np.abs(x[POSE][:2] - x_fine[POSE][:2]).max() < 1e-5
    assert np.abs(x[SLOSH][:2]).max() > np.radians(0.5)  # the water did move


def test_tray_velocity_matches_finite_differences(robot, home_q):
    """The tray's speed from ``tray_velocity_function`` equals the world FK's central
    difference, whatever the base's yaw (the function is written at yaw 0, in base axes)."""
    rng = np.random.default_rng(5)
    nu = rng.uniform(-0.8, 0.8, 8)
    v_fn = tray_velocity_function(robot)
    for yaw in (0.0, 1.1):
        x = initial_state(np.array([0.4, -0.3, yaw]), home_q, nu)
        h = 1e-5

        def at(t, x=x, yaw=yaw):
            y = x.copy()
            y[POSE] = x[POSE] + t * np.array([nu[0] * np.cos(yaw), nu[0] * np.sin(yaw), nu[1]])
            y[ARM] = home_q + t * nu[2:]
            return _fk_world(robot, y)[0]

        v_fd = (at(h) - at(-h)) / (2 * h)
        v = np.asarray(v_fn(home_q, nu)).ravel()
        assert np.linalg.norm(v) == pytest.approx(np.linalg.norm(v_fd), rel=1e-5)
        assert np.linalg.norm(v) > 0.1
