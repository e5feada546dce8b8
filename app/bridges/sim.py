"""The pybullet twin as a robot bridge.

The twin runs in-process; one :meth:`SimBridge.advance` steps it one control period. The control
loop is what paces it to the wall clock (100 Hz), so the twin itself is unpaced. The twin observes
everything: tray, cup and water come straight from its telemetry.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from sloshless.app.bridges.base import BridgeReading, BridgeStatus, RobotBridge
from sloshless.app.errors import BridgeError
from sloshless.app.schemas import CupFrame, ObjectFrame, ObjectWaterFrame, TrayFrame, WaterFrame
from sloshless.app.telemetry import quat_wxyz_to_rotation
from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Command, RobotState
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.obstacles import Obstacle
from sloshless.controller.payload import Payload, as_payload
from sloshless.sims.config import TwinConfig
from sloshless.sims.telemetry import TwinTelemetry
from sloshless.sims.twin import Twin


def object_frame(obj: Any, shape: str) -> ObjectFrame:
    """One object of the twin's telemetry (``sims.telemetry.ObjectTelemetry``) as a frame: world
    pose, slip and tilt, and for a liquid its water (surface normal turned into the world)."""
    water = None
    if obj.liquid:
        R = quat_wxyz_to_rotation(obj.quat_world_wxyz)
        water = ObjectWaterFrame(
            slosh_deg=float(obj.slosh_deg), spill_margin=float(obj.spill_margin),
            wall_rise_m=float(obj.wall_rise_m),
            normal=(R @ np.asarray(obj.water_normal, float)).tolist(),
            rise_azimuth_deg=float(obj.rise_azimuth_deg), spilled=bool(obj.spilled))
    return ObjectFrame(name=obj.name, shape=shape, position=np.asarray(obj.p_world).tolist(),
                       quat_wxyz=np.asarray(obj.quat_world_wxyz).tolist(),
                       slip_m=float(obj.slip_m), tilt_deg=float(obj.tilt_deg),
                       fell=bool(obj.fell), water=water)


def reading_from_twin(state: RobotState, tel: TwinTelemetry,
                      payload: Payload | None = None) -> BridgeReading:
    """A bridge reading of the twin's state and telemetry (world frame, wxyz quaternions); the
    per-object telemetry with each object's shape from ``payload`` (cylinder when not given)."""
    R_world_cup = quat_wxyz_to_rotation(tel.quat_world_cup_wxyz)
    shapes = {o.name: o.shape for o in payload.objects} if payload is not None else {}
    objects = [object_frame(o, shapes.get(o.name, "cylinder"))
               for o in getattr(tel, "objects", None) or []]
    return BridgeReading(
        state=state,
        tray=TrayFrame(position=tel.p_world_tray.tolist(),
                       quaternion=np.asarray(tel.quat_world_tray_wxyz).tolist(),
                       tilt_deg=tel.tray_tilt_deg, speed_mps=tel.tray_speed_mps,
                       acc_mps2=tel.tray_acc_mps2),
        cup=CupFrame(position=tel.p_world_cup.tolist(),
                     quaternion=np.asarray(tel.quat_world_cup_wxyz).tolist(),
                     slip_m=tel.cup_slip_m, tilt_deg=tel.cup_tilt_deg, fell=bool(tel.cup_fell)),
        water=WaterFrame(slosh_deg=tel.slosh_deg, wall_rise_m=tel.wall_rise_m,
                         spill_margin=tel.spill_margin, spilled=bool(tel.spilled),
                         surface_normal=(R_world_cup @ tel.water_normal_cup).tolist()),
        objects=objects or None,
    )


class SimBridge(RobotBridge):
    """The twin, stepped by the control loop.

    Args:
        robot: the robot model the twin loads.
        payload: the objects on the tray (a :class:`CupConfig`: that cup alone, at the centre).
        start_pose: base ``(x, y, yaw)`` the twin starts and resets at, m, m, rad.
        start_q: arm posture at start, rad (default: Kinova's home).
        control_hz: the control loop's rate (one :meth:`advance` = one period).
        twin_config: the scenario's twin settings (its rate and pacing are overridden).
    """

    name = "sim"
    simulated = True

    def __init__(self, robot: RobotModel, payload: Payload | CupConfig,
                 start_pose: Sequence[float] = (0.0, 0.0, 0.0),
                 start_q: Sequence[float] | None = None, control_hz: float = 100.0,
                 twin_config: TwinConfig | None = None,
                 obstacles: Sequence[Obstacle] = ()) -> None:
        self._robot = robot
        self._obstacles = tuple(obstacles)
        self._payload = as_payload(payload)
        self._start_pose = tuple(float(v) for v in start_pose)
        self._start_q = tuple(float(v) for v in (robot.home if start_q is None else start_q))
        base = twin_config or TwinConfig()
        self._config = TwinConfig.model_validate(
            {**base.model_dump(), "control_hz": control_hz, "paced": False})
        self._twin: Twin | None = None

    def connect(self) -> None:
        try:
            self._twin = Twin(self._robot, self._payload, self._config, self._obstacles)
            self._twin.reset(self._start_pose, self._start_q)
        except Exception as exc:
            self.close()
            raise BridgeError(f"could not start the twin: {exc}") from exc

    @property
    def twin(self) -> Twin:
        if self._twin is None:
            raise BridgeError("the twin is not running")
        return self._twin

    def read(self) -> BridgeReading:
        return reading_from_twin(self.twin.state(), self.twin.telemetry(), self._payload)

    def send(self, command: Command) -> None:
        self.twin.apply(command)

    def advance(self) -> None:
        self.twin.step()

    def stop(self) -> None:
        if self._twin is not None:
            self._twin.apply(Command.zero(self._robot.n_arm))

    def status(self) -> BridgeStatus:
        if self._twin is None:
            return BridgeStatus(False, False, "the twin is not running")
        return BridgeStatus(True, True)

    def close(self) -> None:
        if self._twin is not None:
            try:
                self._twin.close()
            finally:
                self._twin = None

    def reset(self) -> RobotState:
        self.twin.reset(self._start_pose, self._start_q)
        return self.twin.state()

    def set_obstacles(self, obstacles: Sequence[Obstacle]) -> None:
        self.twin.set_obstacles(list(obstacles))
        self._obstacles = tuple(obstacles)

    def set_payload(self, payload: Payload) -> None:
        self.twin.set_payload(payload)
        self._payload = payload
