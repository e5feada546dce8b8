"""The safe stop: never NaN, within the jerk limits, at rest in the end, the cup kept in place."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller import nonprehensile
from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.nmpc.safe_stop import SafeStop


def _brake(ss, nu, acc, q, steps=600, dt=0.01):
    V, A = [nu.copy()], [acc.copy()]
    for _ in range(steps):
        nu, acc, _ = ss.step(np.zeros(3), q, nu, acc, dt)
        V.append(nu.copy())
        A.append(acc.copy())
    return np.array(V), np.array(A)


def test_brakes_to_rest_within_jerk_limits(robot, cup, home_q):
    cfg = NmpcConfig()
    ss = SafeStop(robot, cup, cfg)
    rng = np.random.default_rng(5)
    J = np.asarray(cfg.limits.jerk)
    for _ in range(10):
        nu = rng.uniform(-1, 1, 8) * np.asarray(cfg.limits.velocity)
        acc = rng.uniform(-1, 1, 8) * np.asarray(cfg.limits.acceleration)
        V, A = _brake(ss, nu, acc, home_q)
        assert np.all(np.isfinite(V)) and np.all(np.isfinite(A))
        assert np.all(np.abs(np.diff(A, axis=0)) / 0.01 <= J + 1e-9)
        # the commanded velocities themselves: their second differences are jerks too
        assert np.all(np.abs(np.diff(V, n=2, axis=0)[1:]) / 0.01**2 <= J * (1 + 1e-6))
        assert np.all(V[-1] == 0) and np.all(A[-1] == 0)


def test_never_nan(robot, cup, home_q):
    ss = SafeStop(robot, cup, NmpcConfig())
    nu = np.array([np.nan, 1.0, np.inf, 0, 0, 0, 0, 0])
    acc = np.array([0, np.nan, 0, 0, 0, 0, 0, -np.inf])
    out = ss.step(np.zeros(3), home_q, nu, acc, 0.01)
    assert all(np.all(np.isfinite(o)) for o in out)


@pytest.mark.parametrize(
    "nu0",
    [
        [1.8, 0.0, 0, 0, 0, 0, 0, 0],  # full speed ahead
        [1.2, 0.8, 0, 0, 0, 0, 0, 0],  # driving a curve
        [0.8, 0.0, 0.3, -0.3, 0.3, 0.0, 0.0, 0.0],  # base and arm together
    ],
)
def test_braking_keeps_the_cup_on_the_tray(robot, cup, model, home_q, nu0):
    """From speed the tray's deceleration stays inside the cup's friction and tip limits."""
    cfg = NmpcConfig()
    ss = SafeStop(robot, cup, cfg)
    nu = np.array(nu0, dtype=float)
    V, A = _brake(ss, nu, np.zeros(8), home_q, steps=500)
    assert np.all(V[-1] == 0)
    q = home_q.copy()
    margins = []
    for k in range(len(V) - 1):
        _, _, f, w, al = (np.asarray(v).ravel() for v in model.motion(q, V[k], A[k]))
        m = nonprehensile.contact_margins(f, cup, alpha_tray=al, omega_tray=w)
        margins.append(min(m.slip, m.tip, m.normal))
        q = q + 0.01 * V[k + 1][2:]
    assert margins[0] > 0  # a state the cup survives ...
    assert min(margins) > 0  # ... and so does the braking from it


def test_leveling_velocity_turns_the_tray_level_about_its_origin(robot, cup, home_q):
    ss = SafeStop(robot, cup, NmpcConfig())
    assert np.all(ss.leveling_velocity(np.zeros(3), home_q) == 0)  # home: the tray is level
    q = home_q.copy()
    q[3] += 0.15
    q[4] -= 0.1  # a tilted tray
    nu = ss.leveling_velocity(np.zeros(3), q)
    assert np.all(nu[:2] == 0) and np.any(nu[2:] != 0)  # the arm alone
    J = robot.whole_body_jacobian(np.zeros(3), q)
    twist = J @ nu
    # (almost) no translation: under 1 cm/s per rad/s (the inverse is damped)
    assert np.linalg.norm(twist[:3]) < 1e-2 * np.linalg.norm(twist[3:])
    _, R = robot.frame_pose(np.zeros(3), q)
    n = R[:, 2]
    dn = np.cross(twist[3:], n)
    assert dn[2] > 0  # the normal rises towards vertical: the tilt shrinks
    # braking with levelling from rest ends at rest with the tray level
    V = [np.zeros(8)]
    acc = np.zeros(8)
    for _ in range(400):
        nu_next, acc, _ = ss.step(np.zeros(3), q, V[-1], acc, 0.01, level=True)
        q = q + 0.01 * nu_next[2:]
        V.append(nu_next)
    _, R = robot.frame_pose(np.zeros(3), q)
    assert np.degrees(np.arccos(R[2, 2])) < 0.5 and np.abs(V[-1]).max() < 1e-3


def test_a_tray_at_rest_is_levelled_only_where_its_tilt_would_not_hold(robot, home_q):
    """The stop leaves the tray as tilted as the constraints allowed; the hold levels it only
    beyond LEVEL_HOLD_MAX (10 deg) or the tilt whose tangent is half the payload's friction and
    tipping ratio."""
    from sloshless.controller.cup import CupConfig

    def tilted(dq):
        q = home_q.copy()
        q[4] -= dq  # wrist 2: about 2.7 deg of tray tilt per 0.1 rad
        return q

    grippy = SafeStop(robot, CupConfig(friction=0.5), NmpcConfig())  # atan(0.5 * 0.375): 10.6
    slippery = SafeStop(robot, CupConfig(friction=0.1), NmpcConfig())  # atan(0.5 * 0.075): 2.1
    for ss in (grippy, slippery):
        assert not ss.needs_leveling(np.zeros(3), home_q)  # level
        assert not ss.needs_leveling(np.zeros(3), tilted(0.05))  # 1.3 deg
        assert ss.needs_leveling(np.zeros(3), tilted(0.5))  # 13 deg: beyond the cap
        assert ss.needs_leveling(np.zeros(3), np.full(6, np.nan))  # unknown pose: level
    assert np.degrees(grippy.tray_tilt(np.zeros(3), tilted(0.2))) > 5.0
    assert not grippy.needs_leveling(np.zeros(3), tilted(0.2))  # 5.4 deg holds with mu 0.5
    assert slippery.needs_leveling(np.zeros(3), tilted(0.2))  # not with mu 0.1
