"""The base kinds' velocity inputs (controller.base_motion): pose rates, their inverse, exact
integration, commands."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sloshless.controller.base_motion import base_motion, integrate_twist
from sloshless.controller.interface import Command
from sloshless.controller.kinematics import integrate_unicycle


@pytest.mark.parametrize("kind, nu", [("diff_drive", [0.7, 0.9]),
                                      ("omni", [0.4, -0.3, 1.1]),
                                      ("omni", [0.2, 0.5, 0.0]),
                                      ("fixed", [])])
def test_integrate_is_the_exact_solution_of_the_pose_rate(kind, nu) -> None:
    base = base_motion(kind)
    assert base.n == len(nu)
    pose0 = np.array([0.3, -0.2, 0.4])

    def rate(_t, p):
        return list(base.pose_rate(p[2], nu, np))

    ref = solve_ivp(rate, (0.0, 1.3), pose0, rtol=1e-11, atol=1e-12).y[:, -1]
    assert np.allclose(base.integrate(pose0, nu, 1.3), ref, atol=1e-8)


def test_the_rates_inputs_are_the_pose_rates_inverse() -> None:
    yaw = np.array([0.0, 0.7, -2.5])
    for kind, nu in (("diff_drive", np.array([[0.5, 0.2], [-0.3, 0.0], [1.0, -1.0]])),
                     ("omni", np.array([[0.5, 0.1, 0.2], [-0.3, 0.4, 0.0], [1.0, -0.2, -1.0]]))):
        base = base_motion(kind)
        dx, dy, dyaw = base.pose_rate(yaw, nu.T, np)
        assert np.allclose(base.inputs_of_rate(yaw, dx, dy, dyaw), nu)
    # a diff-drive base keeps the rate's component along its heading
    assert np.allclose(base_motion("diff_drive").inputs_of_rate(
        np.array([0.0]), np.array([0.3]), np.array([0.4]), np.array([0.1])), [[0.3, 0.1]])
    assert base_motion("fixed").inputs_of_rate(yaw, yaw, yaw, yaw).shape == (3, 0)


def test_the_unicycle_is_the_twist_without_sideways_speed() -> None:
    for omega in (0.0, 1e-12, 0.8):
        assert np.array_equal(integrate_unicycle([1.0, 2.0, 0.3], 0.6, omega, 0.01),
                              integrate_twist([1.0, 2.0, 0.3], 0.6, 0.0, omega, 0.01))


def test_a_command_carries_each_kinds_inputs() -> None:
    omni, diff, fixed = base_motion("omni"), base_motion("diff_drive"), base_motion("fixed")
    cmd = Command.of_inputs(omni, [0.2, -0.1, 0.5], [0.0] * 6)
    assert (cmd.v, cmd.vy, cmd.omega) == (0.2, -0.1, 0.5)
    assert cmd.base_inputs(omni) == [0.2, -0.1, 0.5] and cmd.base_inputs(diff) == [0.2, 0.5]
    assert cmd.base_inputs(fixed) == []
    assert omni.yaw_rate == 2 and diff.yaw_rate == 1 and fixed.yaw_rate is None
    assert omni.axes == ("linear", "linear", "angular") and not fixed.moves
    with pytest.raises(ValueError, match=r"^base kind 'tracked': expected one of diff_drive"):
        base_motion("tracked")
    assert math.isclose(Command(0.0, 0.0, np.zeros(6), vy=0.1).vy, 0.1)
