"""Cup-on-tray contact conditions: lift, slip (friction cone), tip (ZMP in the base circle)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from sloshless.controller.cup import GRAVITY, CupConfig
from sloshless.controller.nonprehensile import (
    contact_margins,
    cup_inertia,
    sliding_angle,
    tipping_angle,
)

CUP = CupConfig()  # r 0.035, h 0.10, fill 0.07, mu 0.5


def _tilted(phi: float, f_world) -> np.ndarray:
    """Specific force in a tray frame pitched by ``phi`` about y."""
    c, s = math.cos(phi), math.sin(phi)
    R_world_tray = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return R_world_tray.T @ np.asarray(f_world, float)


def test_at_rest_all_margins_are_positive() -> None:
    m = contact_margins([0.0, 0.0, GRAVITY], CUP)
    assert m.normal == pytest.approx(GRAVITY)
    assert m.slip == pytest.approx(CUP.friction * GRAVITY)
    assert m.tip == pytest.approx(CUP.radius * GRAVITY)


def test_horizontal_acceleration_of_mu_g_saturates_slip() -> None:
    a = CUP.friction * GRAVITY
    assert contact_margins([a, 0.0, GRAVITY], CUP).slip == pytest.approx(0.0, abs=1e-12)
    assert contact_margins([0.0, -a * 0.99, GRAVITY], CUP).slip > 0
    assert contact_margins([a * 0.7, a * 0.72, GRAVITY], CUP).slip < 0  # |f_xy| > mu g
    safer = contact_margins([a * 0.95, 0.0, GRAVITY], CUP, mu_margin=0.1)
    assert safer.slip < 0  # the safety margin holds back 10 % of mu


def test_level_tray_tipping_threshold_is_atan_r_over_h() -> None:
    cup = CupConfig(friction=2.0, radius=0.03, height=0.15, fill_height=0.12)  # tips first
    phi = tipping_angle(cup)
    assert phi == pytest.approx(math.atan(cup.radius / cup.com_height))
    f = GRAVITY * np.array([math.tan(phi), 0.0, 1.0])  # level tray, horizontal accel g tan(phi)
    assert contact_margins(f, cup).tip == pytest.approx(0.0, abs=1e-12)
    assert contact_margins(f * [1.02, 1, 1], cup).tip < 0
    assert contact_margins(f * [0.98, 1, 1], cup).tip > 0
    # The same threshold as a static tilt of the tray.
    at = contact_margins(_tilted(phi, [0, 0, GRAVITY]), cup)
    assert at.tip == pytest.approx(0.0, abs=1e-12)
    assert at.slip > 0  # friction 2.0: it tips before it slides
    assert sliding_angle(cup) == pytest.approx(math.atan(2.0))


def test_waiter_tilt_into_the_acceleration_restores_the_margins() -> None:
    accel = 0.8 * GRAVITY  # beyond mu g = 0.5 g on a level tray
    f_world = np.array([accel, 0.0, GRAVITY])
    level = contact_margins(_tilted(0.0, f_world), CUP)
    assert level.slip < 0
    phi = math.atan2(accel, GRAVITY)  # tray normal along the effective gravity
    waiter = contact_margins(_tilted(phi, f_world), CUP)
    norm = np.linalg.norm(f_world)
    assert waiter.normal == pytest.approx(norm)
    assert waiter.slip == pytest.approx(CUP.friction * norm)
    assert waiter.tip == pytest.approx(CUP.radius * norm)
    assert min(waiter) > 0


def test_lift_when_the_tray_drops_faster_than_gravity() -> None:
    assert contact_margins([0.0, 0.0, -1.0], CUP).normal < 0
    assert contact_margins([0.0, 0.0, 2.0], CUP, fz_min=3.0).normal < 0


def test_spin_and_tilting_acceleration_use_the_inertia() -> None:
    m = CUP.total_mass
    ixx, izz = cup_inertia(CUP)
    # Spin alone saturates at the disc's torsional friction 2/3 mu N r.
    alpha_z = (2 / 3) * CUP.friction * m * GRAVITY * CUP.radius / izz
    spin = contact_margins([0, 0, GRAVITY], CUP, alpha_tray=[0, 0, alpha_z])
    assert spin.slip == pytest.approx(0.0, abs=1e-9)
    # A pitching acceleration shifts the centre of pressure by I alpha / (m f_z).
    alpha_y = CUP.radius * m * GRAVITY / ixx
    tip = contact_margins([0, 0, GRAVITY], CUP, alpha_tray=[0, alpha_y, 0])
    assert tip.tip == pytest.approx(0.0, abs=1e-9)
    # A centre-of-mass offset (e.g. the slosh bob's shift) eats into the tipping margin.
    off = contact_margins([0, 0, GRAVITY], CUP, com_offset=[0.01, 0.0])
    assert off.tip == pytest.approx((CUP.radius - 0.01) * GRAVITY)


def test_casadi_equals_numpy_and_smooth_forms_agree_in_sign() -> None:
    f, al, w, off = ca.SX.sym("f", 3), ca.SX.sym("al", 3), ca.SX.sym("w", 3), ca.SX.sym("c", 2)
    outs = []
    for smooth in (False, True):
        outs += list(contact_margins(f, CUP, lib=ca, mu_margin=0.1, alpha_tray=al, omega_tray=w,
                                     com_offset=off, smooth=smooth))
    fun = ca.Function("margins", [f, al, w, off], outs)
    rng = np.random.default_rng(5)
    for _ in range(50):
        fv = np.array([0, 0, GRAVITY]) + rng.normal(0, 4, 3)
        alv, wv, offv = rng.normal(0, 20, 3), rng.normal(0, 2, 3), rng.normal(0, 0.005, 2)
        got = [float(v) for v in fun(fv, alv, wv, offv)]
        plain = contact_margins(fv, CUP, mu_margin=0.1, alpha_tray=alv, omega_tray=wv,
                                com_offset=offv)
        smooth = contact_margins(fv, CUP, mu_margin=0.1, alpha_tray=alv, omega_tray=wv,
                                 com_offset=offv, smooth=True)
        np.testing.assert_allclose(got, [*plain, *smooth], rtol=1e-10, atol=1e-12)
        if fv[2] > 0:
            assert np.sign(plain.slip) == np.sign(smooth.slip)
            assert np.sign(plain.tip) == np.sign(smooth.tip)


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="mu_margin"):
        contact_margins([0, 0, GRAVITY], CUP, mu_margin=1.5)
    with pytest.raises(ValueError, match="f_tray"):
        contact_margins([0, GRAVITY], CUP)
