"""The shipped robots for tests: their models loaded once, without the warning about their
meshes (not vendored: the links are covered along their frames)."""

from __future__ import annotations

import warnings
from functools import cache

from sloshless.controller.kinematics import RobotModel
from sloshless.controller.robot_description import (
    ROBOTS_DIR,
    RobotDescription,
    RobotFileWarning,
    load_robot_description,
)


@cache
def shipped_description(name: str) -> RobotDescription:
    """The description of ``controller/data/robots/NAME.yaml``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotFileWarning)
        return load_robot_description(ROBOTS_DIR / f"{name}.yaml")


@cache
def shipped_robot(name: str) -> RobotModel:
    """The model of ``controller/data/robots/NAME.yaml``."""
    return RobotModel(shipped_description(name))
