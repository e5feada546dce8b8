"""Telemetry frames from bridge readings.

The twin observes everything (tray, every object, every water). A real robot reports only its
joints and odometry: there the tray's pose and motion come from the kinematics (pose from forward
kinematics, velocity from the whole-body Jacobian, acceleration by differencing), every object is
assumed standing where the payload puts it (unobserved: slip, tilt and fall unknown), and the
water of each liquid is *estimated* by its own slosh pendulum driven by its own container's
motion (:mod:`controller.water_drive`: a container off the tray's centre sees the tray's rotation
too). ``cup`` and ``water`` describe the first object. World frame, z up; quaternions
``[w, x, y, z]``.

Not thread-safe: one builder belongs to the control loop.
"""

from __future__ import annotations

import threading

import numpy as np

from sloshless.app.bridges.base import BridgeReading
from sloshless.app.schemas import (
    ArmFrame,
    BaseFrame,
    BridgeHealth,
    ControllerFrame,
    CupFrame,
    GoalRef,
    LoopFrame,
    ObjectFrame,
    ObjectWaterFrame,
    ObstacleFrame,
    TelemetryFrame,
    TrayFrame,
    WaterFrame,
)
from sloshless.controller.angles import tilt_deg_of
from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import ControllerInfo, RobotState
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel, rotation_to_quat_wxyz
from sloshless.controller.payload import Payload, as_payload
from sloshless.controller.slosh import SloshParams
from sloshless.controller.water_drive import WaterDrive, container_motion, rise_azimuth_deg
from sloshless.sims.closed_loop import Preparing


def quat_wxyz_to_rotation(q: list[float] | np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion ``[w, x, y, z]`` (normalised first)."""
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _preparing(preparing: Preparing | None, t: float) -> dict:
    """The controller frame's ``preparing`` fields at robot time ``t`` (s)."""
    if preparing is None:
        return {}
    return {"preparing": preparing.controller, "preparing_step": preparing.step,
            "preparing_s": round(max(0.0, t - preparing.since_t), 3)}


class TelemetryBuilder:
    """Turns one reading per tick into a :class:`TelemetryFrame`.

    Args:
        robot: kinematics used for the tray when the bridge does not observe it.
        payload: the objects on the tray, for their places and the water estimate (a
            :class:`CupConfig`: that cup alone at the centre).
    """

    def __init__(self, robot: RobotModel, payload: Payload | CupConfig) -> None:
        self.robot = robot
        self.seq = 0
        self.tray_position = np.zeros(3)
        self.R_world_tray = np.eye(3)
        self.tray_speed = 0.0
        self.set_payload(payload)

    def set_payload(self, payload: Payload | CupConfig) -> None:
        """Use ``payload`` for the objects' places and the water estimate; forgets the motion
        history."""
        self.payload = as_payload(payload)
        self._places = self.payload.placements()
        self._drives = {lq.object_index: WaterDrive(SloshParams.from_cup(lq.cup))
                        for lq in self.payload.liquids()}
        self.reset()

    def set_cup(self, cup: CupConfig) -> None:
        """One cup at the tray's centre as the whole payload (:meth:`set_payload`)."""
        self.set_payload(Payload.from_cup(cup))

    def reset(self) -> None:
        """Forget the motion history (after a reset of the robot): the water is calm again."""
        self._last: tuple[float, np.ndarray, np.ndarray] | None = None  # t, v, omega (world)
        self._prev_water_t: float | None = None
        self._acc = self._omega = self._alpha = np.zeros(3)
        self._v = np.zeros(3)
        self._objects: list[ObjectFrame] = []

    def tray_pose(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        """``(p_world_tray, R_world_tray)`` from the kinematics, m."""
        return self.robot.frame_pose(state.base_pose, state.q, TRAY_FRAME)

    def observe(self, reading: BridgeReading) -> tuple[TrayFrame, WaterFrame | None]:
        """The tray and the first object's water of this reading (measured, else estimated);
        updates :attr:`tray_position`, :attr:`R_world_tray`, :attr:`tray_speed` and the
        objects of the next :meth:`frame`."""
        s = reading.state
        if reading.tray is None:
            tray = self._kinematic_tray(s)
        else:
            tray = reading.tray
        self.R_world_tray = quat_wxyz_to_rotation(tray.quaternion)
        self.tray_position = np.asarray(tray.position, float)
        self.tray_speed = tray.speed_mps
        if reading.objects is not None:
            self._objects = list(reading.objects)
        else:
            if reading.tray is not None:
                self._tray_twist(s)
            self._objects = self._estimated_objects(s, reading.cup, reading.water)
        water = reading.water
        if water is None and reading.cup is None:
            water = self._first_water()
        return tray, water

    def frame(self, reading: BridgeReading, tray: TrayFrame, water: WaterFrame | None, *,
              info: ControllerInfo, controller: str | None, goal: GoalRef | None, estop: bool,
              bridge: BridgeHealth, late_ms: float, on_time: bool,
              obstacles: list[ObstacleFrame] | None = None,
              preparing: Preparing | None = None) -> TelemetryFrame:
        """Assemble the frame of this tick (objects as of the last :meth:`observe`;
        ``preparing``: what the next goal waits for, :attr:`sims.closed_loop.ClosedLoop.
        preparing`)."""
        s = reading.state
        self.seq += 1
        path = np.asarray(info.predicted_tray_path, float).reshape(-1, 3)
        v, vy, omega = self.robot.base_motion.to_command(s.base_twist)
        return TelemetryFrame(
            seq=self.seq,
            t=float(s.t),
            base=BaseFrame(x=float(s.base_pose[0]), y=float(s.base_pose[1]),
                           yaw=float(s.base_pose[2]), v=v, omega=omega, vy=vy),
            arm=ArmFrame(q=[float(v) for v in s.q], dq=[float(v) for v in s.dq]),
            tray=tray,
            cup=reading.cup,
            water=water,
            objects=self._objects,
            controller=ControllerFrame(name=controller, status=info.status,
                                       solve_ms=float(info.solve_ms), message=info.message,
                                       **_preparing(preparing, float(s.t))),
            goal=goal,
            estop=estop,
            bridge=bridge,
            loop=LoopFrame(late_ms=late_ms, on_time=on_time),
            predicted_tray_path=path[np.all(np.isfinite(path), axis=1)].tolist(),
            obstacles=obstacles or [],
            min_clearance_m=min((o.clearance_m for o in obstacles), default=None)
            if obstacles else None,
        )

    # ----------------------------------------------------------------- estimates
    def _tray_twist(self, s: RobotState) -> tuple[np.ndarray, np.ndarray]:
        """Tray velocity and angular velocity (world, m/s, rad/s) from the whole-body Jacobian;
        updates the differenced acceleration."""
        J = self.robot.whole_body_jacobian(s.base_pose, s.q, TRAY_FRAME)
        twist = J @ np.concatenate([np.asarray(s.base_twist, float), np.asarray(s.dq, float)])
        v, w = twist[:3], twist[3:]
        acc = np.zeros(3)
        alpha = np.zeros(3)
        if self._last is not None and s.t > self._last[0]:
            dt = s.t - self._last[0]
            acc = (v - self._last[1]) / dt
            alpha = (w - self._last[2]) / dt
        self._last = (float(s.t), v, w)
        self._v, self._acc, self._omega, self._alpha = v, acc, w, alpha
        return v, w

    def _kinematic_tray(self, s: RobotState) -> TrayFrame:
        p, R = self.tray_pose(s)
        v, _ = self._tray_twist(s)
        return TrayFrame(position=p.tolist(), quaternion=rotation_to_quat_wxyz(R).tolist(),
                         tilt_deg=tilt_deg_of(R), speed_mps=float(np.linalg.norm(v)),
                         acc_mps2=float(np.linalg.norm(self._acc)))

    def _estimated_objects(self, s: RobotState, cup: CupFrame | None,
                           water: WaterFrame | None) -> list[ObjectFrame]:
        """Every object standing at its place on the tray, each liquid's water driven by its own
        container's motion (call after the tray's pose and twist are known). An observed
        ``cup`` (and ``water``) is the first object's."""
        R, p_tray = self.R_world_tray, self.tray_position
        q_tray = rotation_to_quat_wxyz(R).tolist()
        t0 = self._prev_water_t
        advance = t0 is not None and s.t > t0
        out = []
        for i, o in enumerate(self.payload.objects):
            p, Rc, v, w = container_motion(p_tray, R, self._v, self._omega, self._places[i])
            drive = self._drives.get(i)
            wf = None
            if drive is not None:
                if t0 is None:
                    drive.reset(Rc, v, w)
                elif advance:
                    try:
                        drive.update(float(s.t), float(s.t - t0), Rc, v, w)
                    except ValueError:  # diverged (a violent jolt): keep the spilled state
                        pass
                n_cup = drive.surface_normal_cup
                sim = drive.sim
                wf = ObjectWaterFrame(slosh_deg=sim.angle_deg, spill_margin=sim.spill_margin,
                                      wall_rise_m=sim.wall_rise_m, normal=(Rc @ n_cup).tolist(),
                                      rise_azimuth_deg=rise_azimuth_deg(n_cup),
                                      spilled=bool(sim.spilled))
            if i == 0 and cup is not None:
                R_cup = quat_wxyz_to_rotation(cup.quaternion)
                if water is not None:
                    n_cup = R_cup.T @ np.asarray(water.surface_normal, float)
                    wf = ObjectWaterFrame(slosh_deg=water.slosh_deg,
                                          spill_margin=water.spill_margin,
                                          wall_rise_m=water.wall_rise_m,
                                          normal=list(water.surface_normal),
                                          rise_azimuth_deg=rise_azimuth_deg(n_cup),
                                          spilled=water.spilled)
                out.append(ObjectFrame(name=o.name, shape=o.shape, position=list(cup.position),
                                       quat_wxyz=list(cup.quaternion), slip_m=cup.slip_m,
                                       tilt_deg=cup.tilt_deg, fell=cup.fell,
                                       water=wf if o.liquid else None))
                continue
            out.append(ObjectFrame(name=o.name, shape=o.shape, observed=False,
                                   position=p.tolist(), quat_wxyz=q_tray, slip_m=None,
                                   tilt_deg=None, fell=None, water=wf))
        if t0 is None or advance:
            self._prev_water_t = float(s.t)
        return out

    def _first_water(self) -> WaterFrame | None:
        """The first object's estimated water as the frame's ``water`` (None: it holds none)."""
        if not self._objects or self._objects[0].water is None:
            return None
        w = self._objects[0].water
        return WaterFrame(slosh_deg=w.slosh_deg, wall_rise_m=w.wall_rise_m,
                          spill_margin=w.spill_margin, spilled=w.spilled,
                          surface_normal=list(w.normal))


class EncodedFrame:
    """A telemetry frame with its JSON text, encoded at most once, by whichever reader asks
    first (the WebSocket fan-out, the recorder): every client and the recording get the same
    string. Thread-safe.

    Attributes:
        frame: the frame.
    """

    __slots__ = ("frame", "_text", "_lock")

    def __init__(self, frame: TelemetryFrame) -> None:
        self.frame = frame
        self._text: str | None = None
        self._lock = threading.Lock()

    @property
    def seq(self) -> int:
        return self.frame.seq

    @property
    def text(self) -> str:
        """The frame as JSON (:meth:`pydantic.BaseModel.model_dump_json`)."""
        if self._text is None:
            with self._lock:
                if self._text is None:
                    self._text = self.frame.model_dump_json()
        return self._text

    def data(self) -> bytes:
        """The JSON as UTF-8 bytes (what the recording stores)."""
        return self.text.encode()
