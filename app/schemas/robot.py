"""``GET /api/robot`` (and ``sloshless robot check --json``): the loaded robot described for
clients: its name, base kind and limits, the arm's joints root to tip with their limits and home,
the mount, the tray and its pose at home.

SI units, angles in rad. Frames: ``base_link`` (the base, x forward, z up), the arm's
``root_link`` at ``mount``, the tray in ``tip_link``. Quaternions ``[w, x, y, z]``.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field

from sloshless.app.schemas.base import Quat, Response
from sloshless.controller.kinematics import rotation_to_quat_wxyz
from sloshless.controller.robot_description import RobotDescription
from sloshless.controller.tray_workspace import tray_workspace


class PlanarLimitsInfo(Response):
    """One derivative of the base's motion."""

    linear: float = Field(description="m/s, m/s^2 or m/s^3 (each of vx, vy on an omni base)")
    angular: float = Field(description="rad/s, rad/s^2 or rad/s^3")


class BaseLimitsInfo(Response):
    """The base's planning limits."""

    speed: PlanarLimitsInfo
    acceleration: PlanarLimitsInfo
    jerk: PlanarLimitsInfo


class RobotBaseInfo(Response):
    """The base."""

    kind: Literal["diff_drive", "omni", "fixed"] = Field(
        description="diff_drive: commands (v, omega); omni: (vx, vy, omega); fixed: none")
    footprint: list[float] | None = Field(None, description="length, width of the body, m")
    height: float = Field(description="top of the body above the ground, m")
    limits: BaseLimitsInfo | None = Field(None, description="None for a fixed base")


class RobotJointInfo(Response):
    """One moving joint of the arm."""

    name: str
    type: Literal["revolute", "continuous"] = Field(description="the URDF's joint type")
    continuous: bool = Field(description="no position limits (lower and upper are None)")
    lower: float | None = Field(description="rad")
    upper: float | None = Field(description="rad")
    velocity: float = Field(description="|dq| limit, rad/s")
    acceleration: float = Field(description="|ddq| limit, rad/s^2")
    jerk: float = Field(description="|dddq| limit, rad/s^3")
    home: float = Field(description="the home posture's value, rad")


class PoseInfo(Response):
    """A frame's pose in a parent frame."""

    frame: str = Field(description="the parent frame")
    position_m: list[float] = Field(description="m")
    quaternion_wxyz: Quat


class RobotArmInfo(Response):
    """The arm: its chain out of the URDF."""

    urdf: str = Field(description="the URDF file's name")
    root_link: str
    tip_link: str
    n_joints: int = Field(description="the moving joints (the arm's share of a command)")
    joints: list[RobotJointInfo] = Field(description="root to tip")
    mount: PoseInfo = Field(description="root_link in base_link")


class TrayBoxInfo(Response):
    """The box the tray's origin may occupy, in ``base_link``: the arm's level-tray reach ahead
    of its root and above the base (the NMPC's default ``limits.workspace_lower``/``upper``;
    a fixed base refuses goals outside it)."""

    lower_m: list[float] = Field(description="lower corner (x, y, z), m")
    upper_m: list[float] = Field(description="upper corner (x, y, z), m")


class RobotTrayInfo(Response):
    """The tray held at the tip."""

    size_m: list[float] = Field(description="length, width, thickness, m")
    mass_kg: float
    in_tip: PoseInfo = Field(description="the tray frame in tip_link")
    at_home: PoseInfo = Field(description="the tray frame in base_link at home")
    tilt_at_home_deg: float = Field(description="angle of the tray's normal from vertical at "
                                    "home, deg")
    reach: TrayBoxInfo = Field(description="where the tray can be carried, in base_link")


class RobotResponse(Response):
    """``GET /api/robot``: the robot the service drives."""

    name: str
    base: RobotBaseInfo
    arm: RobotArmInfo
    tray: RobotTrayInfo
    spheres: int = Field(description="collision spheres (base and arm)")
    warnings: list[str] = Field(default_factory=list, description="what loaded with a warning "
                                "(meshes not found)")

    @classmethod
    def of(cls, desc: RobotDescription) -> RobotResponse:
        """The description of a loaded robot."""
        base = desc.spec.base
        limits = desc.base_limits
        T_home = desc.home_tray_pose()
        normal = T_home[:3, 2]
        box = tray_workspace(desc)
        return cls(
            name=desc.name,
            base=RobotBaseInfo(
                kind=base.kind, footprint=list(base.footprint) if base.footprint else None,
                height=base.height,
                limits=None if limits is None else BaseLimitsInfo.model_validate(
                    limits.model_dump())),
            arm=RobotArmInfo(
                urdf=desc.urdf_path.name, root_link=desc.root_link, tip_link=desc.tip_link,
                n_joints=desc.n_arm,
                joints=[RobotJointInfo(name=j.name, type=j.kind, continuous=j.continuous,
                                       lower=j.lower, upper=j.upper, velocity=j.velocity,
                                       acceleration=j.acceleration, jerk=j.jerk, home=j.home)
                        for j in desc.joints],
                mount=_pose("base_link", desc.T_base_root)),
            tray=RobotTrayInfo(
                size_m=list(desc.spec.tray.size), mass_kg=desc.spec.tray.mass,
                in_tip=_pose(desc.tip_link, desc.T_tip_tray),
                at_home=_pose("base_link", T_home),
                tilt_at_home_deg=math.degrees(math.atan2(float(np.linalg.norm(normal[:2])),
                                                         float(normal[2]))),
                reach=TrayBoxInfo(lower_m=list(box.lower), upper_m=list(box.upper))),
            spheres=len(desc.spheres),
            warnings=list(desc.warnings),
        )


def _pose(frame: str, T: np.ndarray) -> PoseInfo:
    return PoseInfo(frame=frame, position_m=[float(v) for v in T[:3, 3]],
                    quaternion_wxyz=[float(v) for v in rotation_to_quat_wxyz(T[:3, :3])])
