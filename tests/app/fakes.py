"""Test doubles: a kinematic robot bridge and a resolved-rate controller.

The product's sim bridge is the real pybullet twin; these exist so API tests run fast and
deterministically. The fake bridge integrates the velocity commands exactly (unicycle base, arm
joints), reports only joint-space state (like a real robot) and can be reset.
"""

from __future__ import annotations

import math

import numpy as np

from sloshless.app.bridges.base import BridgeReading, BridgeStatus, RobotBridge
from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Command, ControllerInfo, Goal, RobotState
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.controller.payload import Payload


class FakeBridge(RobotBridge):
    """Integrates commands over one period per :meth:`advance` (simulated time)."""

    name = "fake"
    simulated = True

    def __init__(self, period_s: float = 0.01, start_pose=(0.0, 0.0, 0.0)) -> None:
        self.period_s = period_s
        self.start_pose = np.array(start_pose, float)
        self.connected = False
        self.closed = False
        self.sent: list[Command] = []
        self.stops = 0
        self.payloads: list[Payload] = []
        self.ok = True
        self._reset_state()

    def _reset_state(self) -> None:
        self.t = 0.0
        self.pose = self.start_pose.copy()
        self.q = np.array(kin.HOME_Q)
        self.cmd = Command.zero()

    def connect(self) -> None:
        self.connected = True

    def read(self) -> BridgeReading:
        return BridgeReading(RobotState(self.t, self.pose.copy(),
                                        np.array([self.cmd.v, self.cmd.omega]), self.q.copy(),
                                        np.asarray(self.cmd.dq, float).copy()))

    def send(self, command: Command) -> None:
        self.cmd = command
        self.sent.append(command)
        del self.sent[:-1000]

    def advance(self) -> None:
        dt, c = self.period_s, self.cmd
        x, y, yaw = self.pose
        self.pose = np.array([x + c.v * math.cos(yaw) * dt, y + c.v * math.sin(yaw) * dt,
                              yaw + c.omega * dt])
        self.q = self.q + np.asarray(c.dq, float) * dt
        self.t += dt

    def stop(self) -> None:
        self.stops += 1
        self.cmd = Command.zero()

    def status(self) -> BridgeStatus:
        return BridgeStatus(self.connected and not self.closed, self.ok,
                            "" if self.ok else "fake fault")

    def close(self) -> None:
        self.closed = True

    def reset(self) -> RobotState:
        self._reset_state()
        return self.read().state

    def set_payload(self, payload: Payload) -> None:
        self.payloads.append(payload)

    @property
    def cups(self) -> list[CupConfig]:
        """The first object of each payload set, as a cup."""
        return [p.first_cup() for p in self.payloads]


class ResolvedRateController:
    """Drives the tray frame to the goal (level, heading yaw) by damped least squares on the
    whole-body Jacobian; speeds capped. A test stand-in, not a product controller."""

    name = "fake"
    gain = 2.0
    max_speed = 0.5

    def __init__(self, robot: RobotModel, payload: Payload | CupConfig, config=None) -> None:
        self.robot = robot
        self.goal: Goal | None = None
        self._info = ControllerInfo()

    def set_goal(self, goal: Goal | None, state: RobotState) -> None:
        self.goal = goal

    def step(self, state: RobotState) -> Command:
        if self.goal is None:
            self._info = ControllerInfo(status="idle")
            return Command.zero()
        p, R = self.robot.frame_pose(state.base_pose, state.q, TRAY_FRAME)
        v_des = self.gain * (np.asarray(self.goal.position) - p)
        n = np.linalg.norm(v_des)
        if n > self.max_speed:
            v_des *= self.max_speed / n
        twist = np.concatenate([v_des, self.angular_velocity(R)])
        J = self.robot.whole_body_jacobian(state.base_pose, state.q, TRAY_FRAME)
        u = J.T @ np.linalg.solve(J @ J.T + 1e-3 * np.eye(6), twist)
        path = p + np.outer(np.linspace(0, 1, 5), np.asarray(self.goal.position) - p)
        self._info = ControllerInfo(status="ok", solve_ms=0.1, predicted_tray_path=path)
        return Command(float(u[0]), float(u[1]), u[2:])

    def angular_velocity(self, R: np.ndarray) -> np.ndarray:
        """Tray angular velocity towards level with the goal's heading, rad/s."""
        c, s = math.cos(self.goal.yaw), math.sin(self.goal.yaw)
        R_des = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        E = R_des @ R.T
        e_rot = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
        return self.gain * e_rot

    @property
    def info(self) -> ControllerInfo:
        return self._info


class PositionOnlyController(ResolvedRateController):
    """Drives the tray's position and holds its orientation: the goal's yaw is not controlled
    (``controls_yaw = False``, like the rl policy)."""

    name = "fake-position"
    controls_yaw = False

    def angular_velocity(self, R: np.ndarray) -> np.ndarray:
        return np.zeros(3)  # the orientation is held as it is


class PositionOnlyClaimingYaw(PositionOnlyController):
    """The same motion, but claiming to control the yaw: its goals' yaw is judged."""

    name = "fake-position-yaw"
    controls_yaw = True
