"""The robot as data: base, arm mount and tray, validated from YAML.

SI units, angles in rad. Frames: ``base_link`` sits on the ground under the chassis centre, x
forward, z up; ``j2n6s300_link_base`` is the arm's base frame; ``tray`` is the centre of the tray's
top surface with z along its normal.
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Annotated

import yaml
from pydantic import Field, PositiveFloat, ValidationError

from sloshless.controller.validation import FiniteFrozenModel, format_validation_error

#: Bounds no mobile manipulator exceeds (a chassis of 10^300 m had infinite inertias, a wheel of
#: 10^-323 m an infinite speed limit): sizes from 1 mm to 10 m, offsets within 10 m, angles
#: within 10 rad, masses up to 1000 kg.
MIN_LENGTH_M = 1e-3
MAX_LENGTH_M = 10.0
MAX_MASS_KG = 1000.0
Coord = Annotated[float, Field(ge=-MAX_LENGTH_M, le=MAX_LENGTH_M)]
Length = Annotated[float, Field(ge=MIN_LENGTH_M, le=MAX_LENGTH_M)]
Mass = Annotated[PositiveFloat, Field(le=MAX_MASS_KG)]
Vec3 = tuple[Coord, Coord, Coord]
Size3 = tuple[Length, Length, Length]


class BaseConfig(FiniteFrozenModel):
    """Clearpath Jackal chassis and wheels."""

    chassis_size: Size3 = Field((0.508, 0.430, 0.250),
                                description="L x W x H of the chassis box, m")
    chassis_bottom_z: float = Field(0.040, ge=0, le=MAX_LENGTH_M,
                                    description="chassis bottom above ground, m")
    chassis_mass: Mass = Field(16.5, description="kg")
    wheel_radius: Length = Field(0.098, description="m")
    wheel_width: Length = Field(0.040, description="m")
    wheel_mass: Mass = Field(0.125, description="kg, each of four")
    wheelbase: Length = Field(0.262, description="front-to-rear axle distance, m")
    track: Length = Field(0.376, description="left-to-right wheel centre distance, m")


class ArmMount(FiniteFrozenModel):
    """Where the arm's root link (the default robot's ``j2n6s300_link_base``) sits in
    ``base_link``: URDF roll-pitch-yaw ``(roll, pitch, yaw)``."""

    xyz: Vec3 = Field((0.10, 0.0, 0.29), description="m, in base_link")
    yaw: float = Field(0.453057, ge=-MAX_LENGTH_M, le=MAX_LENGTH_M,
                       description="rad about base_link z")
    roll: float = Field(0.0, ge=-MAX_LENGTH_M, le=MAX_LENGTH_M, description="rad (URDF rpy)")
    pitch: float = Field(0.0, ge=-MAX_LENGTH_M, le=MAX_LENGTH_M, description="rad (URDF rpy)")

    @property
    def rpy(self) -> tuple[float, float, float]:
        """The URDF roll-pitch-yaw of the mount, rad."""
        return (self.roll, self.pitch, self.yaw)


class TrayConfig(FiniteFrozenModel):
    """The tray held by the fingers and its fixed transform from the arm's tip link (the default
    robot's ``j2n6s300_end_effector``)."""

    size: Size3 = Field((0.28, 0.22, 0.008), description="L x W x thickness, m")
    mass: Mass = Field(0.25, description="kg")
    xyz: Vec3 = Field(description="tray frame origin in j2n6s300_end_effector, m")
    rpy: Vec3 = Field(description="tray frame orientation in j2n6s300_end_effector, rad (URDF rpy)")


class RobotConfig(FiniteFrozenModel):
    """The whole robot's description parameters: the base's primitives, the mount and the tray,
    for the arm chain of a robot description file (:mod:`controller.robot_description`).

    ``robot_file`` names that file (``None``: the default robot's); a config made from a
    description (:func:`controller.kinematics.config_of_description`) names its file, so that a
    config sent to another process rebuilds the same robot there.
    """

    base: BaseConfig = BaseConfig()
    arm_mount: ArmMount = ArmMount()
    tray: TrayConfig
    robot_file: str | None = Field(
        None, description="the robot description file whose arm chain this is; None: the "
        "default robot (controller/data/robots/jackal-j2n6s300.yaml)")


DEFAULT_ROBOT_YAML = "robot.yaml"


def load_robot_config(path: str | Path | None = None) -> RobotConfig:
    """Load and validate a robot YAML file; ``None`` loads the shipped default.

    Raises:
        ValueError: unreadable file, bad YAML or an invalid field; one line naming the file and
            the field.
    """
    if path is None:
        source = DEFAULT_ROBOT_YAML
        text = resources.files("sloshless.controller.data").joinpath(DEFAULT_ROBOT_YAML).read_text()
    else:
        source = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except UnicodeDecodeError:
            raise ValueError(f"{source}: not UTF-8 text") from None
        except OSError as exc:
            raise ValueError(f"{source}: cannot read ({exc.strerror or exc})") from None
    try:
        data = yaml.safe_load(text)
    except (yaml.YAMLError, RecursionError) as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ValueError(f"{source}: invalid YAML{where}") from None
    try:
        return RobotConfig.model_validate(data)
    except ValidationError as exc:
        why = format_validation_error(exc, top="(top level)", unknown_field=True)
        raise ValueError(f"{source}: {why}") from None


@lru_cache(maxsize=1)
def default_robot_config() -> RobotConfig:
    """The shipped robot configuration (cached)."""
    return load_robot_config(None)
