"""Settings of the pybullet twin (experiment settings: YAML/pydantic, ``extra="forbid"``).

Defaults follow the hardware: Clearpath's ``jackal_control/config/control.yaml`` limits the
Jackal's ``cmd_vel`` to |v| <= 2.0 m/s, |omega| <= 4.0 rad/s with accelerations of 20 m/s^2 and
25 rad/s^2; the Jaco2's joint rate limits come from the URDF (36 deg/s joints 1-3, 48 deg/s
joints 4-6).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, model_validator

from sloshless.sims.realism import RealismConfig


class TwinConfig(BaseModel):
    """How the twin simulates the robot, the payload and the water.

    Where the objects stand comes from the payload (:class:`controller.payload.Payload`).

    Rates: physics at ``physics_hz``; one :meth:`sims.twin.Twin.step` advances one control
    period ``1 / control_hz``; the water model is stepped every ``physics_hz / water_hz``
    physics steps with each container's motion over that interval.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    physics_hz: float = Field(1000.0, ge=100.0, le=10000.0, description="physics rate, Hz")
    control_hz: float = Field(100.0, ge=1.0, le=1000.0, description="command rate, Hz")
    water_hz: float = Field(
        500.0, ge=50.0, le=10000.0,
        description=(
            "slosh model rate, Hz (a divisor of physics_hz; the first mode is ~3-5 Hz; peak "
            "slosh within 0.5 % of the 1-2 kHz result at 500 Hz, 2.6 % at 250 Hz)"
        ),
    )
    max_v: PositiveFloat = Field(2.0, le=10.0, description="base forward speed limit |v|, m/s")
    max_omega: PositiveFloat = Field(4.0, le=20.0, description="base yaw rate limit |omega|, rad/s")
    max_base_acc: PositiveFloat = Field(20.0, description="base forward acceleration limit, m/s^2")
    max_base_alpha: PositiveFloat = Field(25.0, description="base yaw acceleration limit, rad/s^2")
    max_joint_acc: PositiveFloat | None = Field(
        None, description="arm joint acceleration limit, rad/s^2 (None: only the command ramp)"
    )
    actuation: Literal["ramp", "hold"] = Field(
        "ramp",
        description=(
            "how the actuators follow a new command: 'ramp' goes linearly from the current "
            "velocity to the command over one control period (a velocity loop that tracks a "
            "stepwise command with bounded acceleration); 'hold' jumps at once (still within "
            "the acceleration limits)"
        ),
    )
    tray_friction: PositiveFloat = Field(
        1.0, le=2.0,
        description=(
            "lateral friction coefficient given to the tray link; it scales every object "
            "standing on the tray: such a contact has mu = obj.friction * tray_friction "
            "(pybullet multiplies the two bodies' coefficients); object-on-object contacts "
            "keep obj.friction"
        ),
    )
    water: bool = Field(True, description="simulate the slosh model (False: the water is rigid)")
    robot_mass_scale: PositiveFloat = Field(
        1000.0, ge=1.0,
        description=(
            "the robot is moved kinematically; its pybullet masses are scaled by this so that the "
            "cup's contact forces cannot push it between steps (velocity-controlled real robots "
            "reject such small loads)"
        ),
    )
    solver_iterations: int = Field(100, ge=10, le=1000, description="pybullet solver iterations")
    fell_tilt_deg: float = Field(
        60.0, gt=0.0, lt=180.0,
        description="an object's tilt on its support beyond which it has fallen over, deg",
    )
    fell_gap_m: PositiveFloat = Field(
        0.02, description="an object's base this far off its support's plane: it has left it, m"
    )
    paced: bool = Field(
        False, description="step() sleeps so that simulated time follows the wall clock"
    )
    realism: RealismConfig = Field(
        default_factory=RealismConfig,
        description=(
            "what a real robot adds: actuator lag, command and state latency, sensor noise, "
            "odometry drift, control-rate jitter (sims.realism; all off by default)"
        ),
    )
    settle_s: float = Field(
        0.05, ge=0.0, le=2.0,
        description="physics time the payload settles on the still tray at reset (before t = 0), s",
    )

    @model_validator(mode="after")
    def _rates_divide(self) -> TwinConfig:
        for name, rate in (("control_hz", self.control_hz), ("water_hz", self.water_hz)):
            ratio = self.physics_hz / rate
            if rate > self.physics_hz or abs(ratio - round(ratio)) > 1e-9:
                raise ValueError(f"{name} must divide physics_hz ({self.physics_hz:g} Hz)")
        return self

    @property
    def physics_dt(self) -> float:
        """Physics time step, s."""
        return 1.0 / self.physics_hz

    @property
    def control_dt(self) -> float:
        """Control period, s."""
        return 1.0 / self.control_hz

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return round(self.physics_hz / self.control_hz)

    @property
    def water_every(self) -> int:
        """Physics steps per water-model step."""
        return round(self.physics_hz / self.water_hz)
