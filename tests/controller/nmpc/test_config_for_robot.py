"""NmpcConfig.for_robot: every per-axis vector sized for the robot (issue 28)."""

from __future__ import annotations

import warnings

import pytest

from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.robot_description import (
    ROBOTS_DIR,
    RobotFileWarning,
    default_robot_description,
    load_robot_description,
)


def _gen3():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotFileWarning)
        return load_robot_description(ROBOTS_DIR / "jackal-gen3.yaml")


def test_the_default_robot_keeps_the_config_as_it_is() -> None:
    config = NmpcConfig()
    assert config.for_robot(default_robot_description()) is config


def test_a_seven_dof_arm_gets_its_own_limits_and_the_default_weights() -> None:
    gen3 = _gen3()
    sized = NmpcConfig().for_robot(gen3)
    assert sized.limits.velocity == (1.9, 2.5, *gen3.velocity_limits)
    assert sized.limits.jerk == (30.0, 50.0, *gen3.jerk_limits)
    assert sized.weights.velocity == (0.05, 0.05) + (0.1,) * 7
    assert sized.stop.velocity == (4.0, 2.0) + (1.0,) * 7


def test_a_vector_given_for_another_robot_names_the_field() -> None:
    config = NmpcConfig.model_validate({"weights": {"jerk": [0.003] * 8}})
    with pytest.raises(ValueError, match=r"^weights\.jerk: 8 values, the robot has 2 base "
                       r"inputs and 7 arm joints \(9\)$"):
        config.for_robot(_gen3())


def _robot(name: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotFileWarning)
        return load_robot_description(ROBOTS_DIR / f"{name}.yaml")


def test_an_omni_base_gets_a_sideways_axis_and_a_fixed_one_none() -> None:
    omni, fixed = _robot("ridgeback-ur5e"), _robot("table-ur5e")
    sized = NmpcConfig().for_robot(omni)
    lim = omni.base_limits
    assert sized.limits.velocity == (lim.speed.linear, lim.speed.linear, lim.speed.angular,
                                     *omni.velocity_limits)
    assert sized.weights.velocity == (0.05, 0.05, 0.05) + (0.1,) * 6
    assert sized.stop.velocity == (4.0, 4.0, 2.0) + (1.0,) * 6
    table = NmpcConfig().for_robot(fixed)
    assert table.limits.velocity == tuple(fixed.velocity_limits)
    assert table.weights.jerk == NmpcConfig().weights.jerk[2:3] * 6
    with pytest.raises(ValueError, match=r"^limits\.velocity: 8 values, the robot has 0 base "
                       r"inputs and 6 arm joints \(6\)$"):
        NmpcConfig.model_validate({"limits": {"velocity": [1.0] * 8}}).for_robot(fixed)


def test_the_guidance_turn_follows_the_base_limits() -> None:
    """The Ridgeback-class base turns at 0.6 and accelerates its turn at half the Jackal's: the
    reference's turn is the default's in the same proportions; the speed, acceleration and jerk
    along the path (the tray's) stay; a value the config sets stays; the Jackal's, with any arm,
    is the default."""
    from tests.robots import shipped_description

    default = NmpcConfig().guidance
    omni = NmpcConfig().for_robot(shipped_description("ridgeback-ur5e")).guidance
    assert omni.turn_rate == pytest.approx(default.turn_rate * 1.5 / 2.5)
    assert omni.turn_acceleration == pytest.approx(default.turn_acceleration * 3.0 / 6.0)
    assert omni.turn_jerk == pytest.approx(default.turn_jerk * 30.0 / 50.0)
    assert (omni.speed, omni.acceleration, omni.jerk, omni.lateral_acceleration) == (
        default.speed, default.acceleration, default.jerk, default.lateral_acceleration)
    given = NmpcConfig.model_validate({"guidance": {"turn_rate": 0.7}})
    assert given.for_robot(shipped_description("ridgeback-ur5e")).guidance.turn_rate == 0.7
    # the Gen3 on the Jackal: the base's turn as the default; the shoulder's turn the same
    # fraction of its joint 1's rate limit (0.87 rad/s against the Jaco2's 0.63)
    gen3 = NmpcConfig().for_robot(_gen3()).guidance
    jaco1 = default_robot_description().velocity_limits[0]
    assert gen3.shoulder_rate == pytest.approx(
        default.shoulder_rate * _gen3().velocity_limits[0] / jaco1)
    assert gen3.model_copy(update={"shoulder_rate": default.shoulder_rate}) == default
