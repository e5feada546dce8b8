"""The water drive: container motion from the tray's, finite differences, calm resets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sloshless.controller.cup import GRAVITY, CupConfig
from sloshless.controller.slosh import SloshParams
from sloshless.controller.water_drive import (
    WaterDrive,
    container_drive,
    container_motion,
    equilibrium_state,
)

PARAMS = SloshParams.from_cup(CupConfig())


def _rz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_container_motion_adds_the_rotation_of_its_offset() -> None:
    R = _rz(0.5)
    p, Rc, v, w = container_motion(np.array([1.0, 2.0, 0.8]), R, np.array([0.3, 0.0, 0.0]),
                                   np.array([0.0, 0.0, 2.0]), np.array([0.1, 0.0, 0.0]))
    r = R @ [0.1, 0.0, 0.0]
    assert p == pytest.approx([1.0 + r[0], 2.0 + r[1], 0.8])
    assert Rc is R and w == pytest.approx([0, 0, 2.0])
    assert v == pytest.approx(np.array([0.3, 0, 0]) + np.cross([0, 0, 2.0], r))


def test_container_drive_of_a_steady_turn_is_centripetal() -> None:
    """Spinning at 2 rad/s about the tray origin: a container 0.1 m out feels w^2 r = 0.4 m/s^2
    towards the axis, and g up; vectorised over samples."""
    R = np.stack([_rz(0.0), _rz(1.0)])
    f, w, al = container_drive(R, np.zeros((2, 3)), np.tile([0, 0, 2.0], (2, 1)),
                               np.zeros((2, 3)), np.array([0.1, 0.0, 0.0]))
    assert f == pytest.approx(np.tile([-0.4, 0.0, GRAVITY], (2, 1)))
    assert w == pytest.approx(np.tile([0, 0, 2.0], (2, 1))) and np.all(al == 0)


def test_finite_differences_match_the_analytic_drive() -> None:
    """The same steady turn sampled as velocities (update) and as the analytic drive (step)."""
    dt, omega, base = 0.002, 2.0, np.array([0.1, 0.0, 0.0])
    fd, an = WaterDrive(PARAMS), WaterDrive(PARAMS)
    w_world = np.array([0.0, 0.0, omega])
    fd.reset(np.eye(3), *container_motion(np.zeros(3), np.eye(3), np.zeros(3), w_world,
                                          base)[2:])
    an.reset(np.eye(3))
    for k in range(1, 500):
        R = _rz(omega * k * dt)
        _, Rc, v, w = container_motion(np.zeros(3), R, np.zeros(3), w_world, base)
        fd.update(k * dt, dt, Rc, v, w)
        f, wc, al = container_drive(R, np.zeros(3), w_world, np.zeros(3), base)
        an.step(dt, f, wc, al, k * dt)
    assert fd.sim.angle_deg > 1.0
    assert fd.sim.x == pytest.approx(an.sim.x, rel=0.02, abs=1e-4)


def test_reset_is_calm_along_the_specific_force_and_spills_are_dated() -> None:
    tilted = np.array([[1, 0, 0], [0, math.cos(0.2), -math.sin(0.2)],
                       [0, math.sin(0.2), math.cos(0.2)]])
    d = WaterDrive(PARAMS)
    d.reset(tilted)
    assert d.sim.angle_deg == pytest.approx(math.degrees(0.2), abs=1e-6)  # level surface
    assert d.surface_normal_cup == pytest.approx(tilted.T @ [0, 0, 1])
    assert equilibrium_state(np.array([0, 0, GRAVITY])) == pytest.approx([0, 0, 0, 0])
    d.reset(np.eye(3))
    azimuth = []
    for k in range(200):  # a hard shove: 6 m/s^2 along x
        d.update(0.01 * (k + 1), 0.01, np.eye(3), np.array([min(6.0 * 0.01 * (k + 1), 1.2),
                                                            0.0, 0.0]), np.zeros(3))
        azimuth.append(d.rise_azimuth_deg)
    assert d.sim.spilled and 0.0 < d.first_spill_t < 2.0
    assert abs(azimuth[5]) > 150.0  # while it accelerates, piled up at the back (-x)
    with pytest.raises(ValueError, match="dt"):
        d.update(3.0, 0.0, np.eye(3), np.zeros(3), np.zeros(3))


@pytest.mark.parametrize("x0", [[0.0, 0.0, 0.0, 0.0], [0.2, -0.3, 1.0, -2.0]])
def test_a_velocity_step_kicks_the_water_as_the_limit_of_a_short_pulse(x0) -> None:
    """The kick equals a 1 us pulse of the same change of velocity and angular velocity (an
    impulse: the bob keeps its inertial velocity across the rod); the surface has not moved."""
    dv, dw = np.array([0.01, -0.02, 0.005]), np.array([0.3, -0.1, 0.5])
    kicked, pulsed = WaterDrive(PARAMS), WaterDrive(PARAMS)
    kicked.sim.reset(np.array(x0))
    pulsed.sim.reset(np.array(x0))
    margin = kicked.sim.spill_margin
    kicked.velocity_step(dv, dw)
    tau, n = 1e-6, 10
    for i in range(n):
        pulsed.step(tau / n, dv / tau + np.array([0.0, 0.0, GRAVITY]), dw * (i + 0.5) / n,
                    dw / tau)
    assert kicked.sim.x[:2] == pytest.approx(x0[:2])
    assert kicked.sim.x[2:] == pytest.approx(pulsed.sim.x[2:], rel=1e-3)
    assert kicked.sim.spill_margin == margin and not kicked.sim.spilled
    assert abs(kicked.sim.x[2] - x0[2]) > 0.1  # it does kick
    with pytest.raises(ValueError, match="finite"):
        kicked.velocity_step(np.array([np.nan, 0, 0]), np.zeros(3))
