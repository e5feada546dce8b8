"""The robot description file: one YAML beside the arm's URDF, as pydantic models.

A robot is a base (``diff_drive``, ``omni`` or ``fixed``), a serial arm read from a URDF between
``arm.root_link`` and ``arm.tip_link``, mounted at ``arm.mount`` in the base frame, and a tray held
at a fixed transform from the tip link. The ``bridge`` section names the ROS topics of a real robot.
:mod:`controller.robot_description` loads a file and resolves it against the URDF (joint names,
limits, home, tray frame, collision spheres).

SI units, angles in rad. Frames: ``base_link`` on the ground under the base's centre, x forward,
z up (for a ``fixed`` base: the table or floor the arm stands on); the arm's ``root_link`` at
``mount`` in ``base_link``; the tray frame at the centre of the tray's top surface, z along its
normal, given in ``tip_link``.

Only the model here is this module's; the checks that need the URDF (the chain, home within the
limits, overridden joints that exist) are the loader's.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, PositiveFloat, model_validator

from sloshless.controller.validation import FiniteFrozenModel

#: Sizes from 1 mm to 10 m, offsets within 10 m, angles within 10 rad (as robot_config).
MAX_LENGTH_M = 10.0
Coord = Annotated[float, Field(ge=-MAX_LENGTH_M, le=MAX_LENGTH_M)]
Angle = Annotated[float, Field(ge=-10.0, le=10.0)]
Length = Annotated[float, Field(ge=1e-3, le=MAX_LENGTH_M)]
Vec3 = tuple[Coord, Coord, Coord]
Rpy = tuple[Angle, Angle, Angle]
Size3 = tuple[Length, Length, Length]
Name = Annotated[str, Field(min_length=1, max_length=200, pattern=r"^[^\s]+$")]
Topic = Annotated[str, Field(min_length=1, max_length=200, pattern=r"^/?[A-Za-z_][\w/]*$")]
BaseKind = Literal["diff_drive", "omni", "fixed"]


class PlanarLimits(FiniteFrozenModel):
    """One derivative of the base's motion: translation (each of vx, vy for ``omni``; v for
    ``diff_drive``) and yaw."""

    linear: PositiveFloat = Field(description="m/s, m/s^2 or m/s^3")
    angular: PositiveFloat = Field(description="rad/s, rad/s^2 or rad/s^3")


class BaseLimits(FiniteFrozenModel):
    """The limits the controllers plan the base within (below the hardware's)."""

    speed: PlanarLimits = Field(description="|v| m/s, |omega| rad/s")
    acceleration: PlanarLimits = Field(description="m/s^2, rad/s^2")
    jerk: PlanarLimits = Field(description="m/s^3, rad/s^3")


#: Limits per base kind where the file gives none: ``diff_drive`` is today's Jackal planning
#: limits (the NMPC's defaults; hardware |v| <= 2 m/s, |omega| <= 4 rad/s), ``omni`` a
#: Ridgeback-class platform (hardware 1.1 m/s, 2 rad/s); a ``fixed`` base has none.
DEFAULT_BASE_LIMITS: dict[str, BaseLimits | None] = {
    "diff_drive": BaseLimits(speed=PlanarLimits(linear=1.9, angular=2.5),
                             acceleration=PlanarLimits(linear=3.0, angular=6.0),
                             jerk=PlanarLimits(linear=30.0, angular=50.0)),
    "omni": BaseLimits(speed=PlanarLimits(linear=1.0, angular=1.5),
                       acceleration=PlanarLimits(linear=1.5, angular=3.0),
                       jerk=PlanarLimits(linear=15.0, angular=30.0)),
    "fixed": None,
}


#: The body per base kind where the file gives none: ``diff_drive`` a Clearpath Jackal's
#: chassis, ``omni`` a Clearpath Ridgeback's; a ``fixed`` base has no body.
DEFAULT_BODY: dict[str, dict[str, object]] = {
    "diff_drive": {"footprint": (0.508, 0.430), "height": 0.290, "ground_clearance": 0.040},
    "omni": {"footprint": (0.960, 0.793), "height": 0.296, "ground_clearance": 0.045},
    "fixed": {},
}


class BaseSpec(FiniteFrozenModel):
    """The base: its kind, body and limits (each left out: the kind's default)."""

    kind: BaseKind = Field(description="diff_drive (v, omega) | omni (vx, vy, omega) | fixed")
    footprint: tuple[Length, Length] | None = Field(
        None, description="length (x) and width (y) of the body's outline, centred on base_link, "
        "m; default per kind (DEFAULT_BODY), none for a fixed base")
    height: Annotated[float, Field(ge=0.0, le=MAX_LENGTH_M)] = Field(
        0.0, description="top of the body above the ground, m; default per kind")
    ground_clearance: Annotated[float, Field(ge=0.0, le=MAX_LENGTH_M)] = Field(
        0.0, description="bottom of the body above the ground, m (the body's collision spheres "
        "cover height - ground_clearance); default per kind")
    limits: BaseLimits | None = Field(
        None, description="planning limits; default per kind (DEFAULT_BASE_LIMITS)")

    @model_validator(mode="before")
    @classmethod
    def _kind_defaults(cls, data: Any) -> Any:
        if isinstance(data, dict) and isinstance(data.get("kind"), str):
            defaults = DEFAULT_BODY.get(data["kind"], {})
            data = {**defaults, **data}
        return data

    @model_validator(mode="after")
    def _consistent(self) -> BaseSpec:
        if self.kind == "fixed":
            if self.limits is not None:
                raise ValueError("limits: a fixed base does not move (leave limits out)")
            return self
        if self.footprint is None:  # given as null
            raise ValueError(f"footprint: a {self.kind} base needs its footprint [length, width]")
        if self.height <= self.ground_clearance:
            raise ValueError("height: must be above ground_clearance")
        return self

    @property
    def planning_limits(self) -> BaseLimits | None:
        """The limits given, else the kind's defaults (``None`` for a fixed base)."""
        return self.limits if self.limits is not None else DEFAULT_BASE_LIMITS[self.kind]


class Mount(FiniteFrozenModel):
    """Where the arm's ``root_link`` sits in ``base_link``."""

    xyz: Vec3 = Field(description="m, in base_link")
    rpy: Rpy = Field((0.0, 0.0, 0.0), description="rad, URDF roll-pitch-yaw in base_link")


class JointLimitOverride(FiniteFrozenModel):
    """Limits of one joint replacing the URDF's (each one left out keeps the URDF's or the
    arm's default)."""

    lower: Angle | None = Field(None, description="rad")
    upper: Angle | None = Field(None, description="rad")
    velocity: PositiveFloat | None = Field(None, description="rad/s")
    acceleration: PositiveFloat | None = Field(None, description="rad/s^2")
    jerk: PositiveFloat | None = Field(None, description="rad/s^3")

    @model_validator(mode="after")
    def _ordered(self) -> JointLimitOverride:
        if self.lower is not None and self.upper is not None and self.lower >= self.upper:
            raise ValueError("lower must be below upper")
        return self


class ArmLimits(FiniteFrozenModel):
    """Acceleration and jerk limits of every joint (a URDF has none), and per-joint overrides."""

    acceleration: PositiveFloat = Field(3.0, description="rad/s^2, every joint")
    jerk: PositiveFloat = Field(30.0, description="rad/s^3, every joint")
    joints: dict[Name, JointLimitOverride] = Field(
        default_factory=dict, description="joint name -> limits replacing the URDF's")


class SphereSpec(FiniteFrozenModel):
    """A collision sphere fixed in a link of the arm (replaces the generated ones)."""

    name: Name | None = Field(None, description="what it covers, as clearances name it "
                              "(default: LINK/given/INDEX)")
    link: Name
    xyz: Vec3 = Field((0.0, 0.0, 0.0), description="centre in the link frame, m")
    radius: Length = Field(description="m")


class ArmSpec(FiniteFrozenModel):
    """The arm: a serial chain of revolute/continuous joints out of a URDF."""

    urdf: Annotated[str, Field(min_length=1, max_length=1000)] = Field(
        description="path of the URDF, relative to this file")
    root_link: Name = Field(description="the chain's first link (mounted on the base)")
    tip_link: Name = Field(description="the chain's last link (holds the tray)")
    mount: Mount
    home: tuple[Angle, ...] = Field(
        min_length=1, max_length=20, description="rad, one per moving joint, root to tip")
    limits: ArmLimits = Field(default_factory=ArmLimits)
    continuous: tuple[Name, ...] = Field(
        (), description="revolute joints to treat as continuous (their position limits dropped), "
        "e.g. a UR's +-2 pi joints")
    spheres: tuple[SphereSpec, ...] | None = Field(
        None, description="collision spheres of the arm; default: generated from the URDF's "
        "collision geometry, or along the links where it cannot be read")
    sphere_radius: Length = Field(
        0.06, description="radius of the spheres placed along a link whose collision geometry "
        "is missing, m")


class TraySpec(FiniteFrozenModel):
    """The tray held by the gripper: its frame in ``tip_link``, size and mass."""

    xyz: Vec3 = Field(description="tray centre (top surface) in tip_link, m")
    level_at_home: bool = Field(
        False, description="derive the orientation: at home the tray's axes are base_link's "
        "(x forward, z up)")
    rpy: Rpy | None = Field(None, description="rad, URDF roll-pitch-yaw in tip_link (instead of "
                            "level_at_home)")
    size: Size3 = Field(description="length x width x thickness, m")
    mass: Annotated[float, Field(gt=0.0, le=100.0)] = Field(description="kg")

    @model_validator(mode="after")
    def _one_orientation(self) -> TraySpec:
        if self.level_at_home == (self.rpy is not None):
            raise ValueError("give either level_at_home: true or rpy, not both or neither")
        return self


class TwistTopic(FiniteFrozenModel):
    """The base's velocity command (``linear.y`` carries vy on an omni base)."""

    topic: Topic
    type: Literal["geometry_msgs/Twist"] = "geometry_msgs/Twist"


class ArmCommandTopic(FiniteFrozenModel):
    """The arm's joint velocity command."""

    topic: Topic
    type: Literal["kinova_msgs/JointVelocity", "std_msgs/Float64MultiArray"] = Field(
        description="kinova-ros JointVelocity (joint1..7, deg/s) or ros2_control's "
        "forward_velocity_controller (rad/s, root to tip)")


class JointStateTopic(FiniteFrozenModel):
    """The arm's joint states."""

    topic: Topic
    type: Literal["sensor_msgs/JointState"] = "sensor_msgs/JointState"


class OdometryTopic(FiniteFrozenModel):
    """The base's odometry."""

    topic: Topic
    type: Literal["nav_msgs/Odometry"] = "nav_msgs/Odometry"


class BridgeSpec(FiniteFrozenModel):
    """The topics of the real robot (rosbridge)."""

    base_command: TwistTopic | None = None
    arm_command: ArmCommandTopic
    joint_state: JointStateTopic
    odometry: OdometryTopic | None = None


class RobotFile(FiniteFrozenModel):
    """A robot description file."""

    name: Annotated[str, Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9][\w.-]*$")]
    base: BaseSpec
    arm: ArmSpec
    tray: TraySpec
    bridge: BridgeSpec | None = Field(None, description="ROS topics of the real robot")

    @model_validator(mode="after")
    def _bridge_fits_base(self) -> RobotFile:
        if self.bridge is None:
            return self
        moving = self.base.kind != "fixed"
        for field in ("base_command", "odometry"):
            given = getattr(self.bridge, field) is not None
            if given != moving:
                what = "needs one" if moving else "has none (leave it out)"
                raise ValueError(f"bridge.{field}: a {self.base.kind} base {what}")
        return self

