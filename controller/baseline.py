"""The comparison baseline: what a user would do without this project.

A sequential planner of the kind one builds from textbook parts, with a speed and acceleration
limit chosen so that the default cup does not spill:

1. the base turns in place to face (or, when that is shorter, to back towards) the spot from
   which the arm in its home posture puts the tray on the goal; 2. it drives there in a straight
   line; 3. it turns in place to the heading that gives the tray the goal's yaw; 4. the arm moves
   the tray along a straight line to the goal, held level, by resolved-rate inverse kinematics
   (damped least squares on the pinocchio Jacobian of the tray frame) while the base stands; 5.
   it holds the goal.

Every motion follows a quintic (minimum-jerk) time scaling ``s(tau) = 10 tau^3 - 15 tau^4 +
6 tau^5`` (Lynch & Park, *Modern Robotics*, sec. 9.2.2), whose duration is the shortest that
keeps the tray's speed, acceleration and jerk within the limits (peaks 1.875 D/T, 5.7735 D/T^2
and 60 D/T^3 for a straight move of length D; sampled for the turns, where the tray swings on
an arc and also feels the centripetal acceleration). The tray's acceleration is the quantity
that makes water slosh and cups slide, so that is what is limited. Tracking is closed-loop
(proportional feedback on the reference), and when the arm would exceed a joint rate limit the
reference slows down instead of the path bending.

Units: m, rad, s. Frames: world z up; the tray frame (``tray``) as in the URDF.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from pydantic import BaseModel, ConfigDict, Field, PositiveFloat

from sloshless.controller.angles import rot_z, wrap_angle, yaw_of
from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Command, ControllerInfo, Goal, RobotState
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel, damped_least_squares
from sloshless.controller.payload import Payload, as_payload

# Peak |ds/dtau|, |d2s/dtau2|, |d3s/dtau3| of the quintic time scaling.
QUINTIC_PEAK_VEL = 1.875
QUINTIC_PEAK_ACC = 10.0 / math.sqrt(3.0)  # 5.7735
QUINTIC_PEAK_JERK = 60.0


class BaselineConfig(BaseModel):
    """Limits and gains of the baseline (tray quantities are of the tray frame origin).

    The defaults were chosen with the twin (``sloshless sim run``) so that the default cup
    (radius 0.035 m, height 0.10 m, fill 0.07 m, mu 0.5) does not spill on the shipped scenarios
    with a margin to spare; see the README for the measured numbers.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    max_tray_speed: PositiveFloat = Field(1.0, description="tray speed limit, m/s")
    max_tray_acc: PositiveFloat = Field(2.0, description="tray acceleration limit, m/s^2")
    max_tray_jerk: PositiveFloat = Field(10.0, description="tray jerk limit, m/s^3")
    max_tray_yaw_rate: PositiveFloat = Field(
        1.0, description="tray yaw rate limit during the arm move, rad/s"
    )
    max_base_omega: PositiveFloat = Field(1.5, description="base yaw rate limit, rad/s")
    allow_reverse: bool = Field(True, description="drive backwards when that needs less turning")
    min_drive: PositiveFloat = Field(
        0.03, description="shorter base moves are left to the arm, m"
    )
    min_turn: PositiveFloat = Field(
        math.radians(0.5), description="smaller base turns are left to the arm's wrist, rad"
    )
    k_pos: PositiveFloat = Field(4.0, description="tray position feedback gain, 1/s")
    k_rot: PositiveFloat = Field(4.0, description="tray orientation feedback gain, 1/s")
    k_base: PositiveFloat = Field(3.0, description="base path feedback gain, 1/s")
    damping: PositiveFloat = Field(
        0.02, description="damped-least-squares damping (Jacobian units: m, rad)"
    )


def quintic(tau: float) -> tuple[float, float, float]:
    """``(s, ds/dtau, d2s/dtau2)`` of the quintic time scaling at ``tau`` in [0, 1]."""
    t = min(max(tau, 0.0), 1.0)
    s = t**3 * (10.0 - 15.0 * t + 6.0 * t * t)
    ds = 30.0 * t * t * (1.0 - t) ** 2
    dds = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t)
    return s, ds, dds


def straight_duration(distance: float, v_max: float, a_max: float, j_max: float) -> float:
    """Shortest duration (s) of a quintic straight move of ``distance`` m within the limits."""
    d = abs(distance)
    if d == 0.0:
        return 0.0
    return max(QUINTIC_PEAK_VEL * d / v_max, math.sqrt(QUINTIC_PEAK_ACC * d / a_max),
               (QUINTIC_PEAK_JERK * d / j_max) ** (1.0 / 3.0))


def turn_duration(angle: float, radius: float, v_max: float, a_max: float, j_max: float,
                  omega_max: float) -> float:
    """Shortest duration (s) of a quintic in-place turn by ``angle`` rad that keeps a point at
    ``radius`` m from the axis within the speed, acceleration (tangential and centripetal) and
    jerk limits, and the yaw rate within ``omega_max``."""
    th = abs(angle)
    if th == 0.0:
        return 0.0
    r = max(radius, 1e-3)
    T = max(straight_duration(th * r, v_max, a_max, j_max), QUINTIC_PEAK_VEL * th / omega_max)
    taus = np.linspace(0.0, 1.0, 201)
    ds = 30.0 * taus**2 * (1.0 - taus) ** 2
    dds = 60.0 * taus * (1.0 - taus) * (1.0 - 2.0 * taus)

    def within(T: float) -> bool:  # tangential and centripetal together
        return bool(np.max(r * np.hypot(th * dds / T**2, (th * ds / T) ** 2)) <= a_max)

    if within(T):
        return T
    lo, hi = T, 2.0 * T
    while not within(hi):
        lo, hi = hi, 2.0 * hi
    for _ in range(40):  # bisection to ~1e-12 relative
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if within(mid) else (mid, hi)
    return hi


@dataclass
class _Phase:
    """One motion of the plan.

    Attributes:
        kind: ``turn``, ``drive``, ``arm`` or ``hold``.
        duration: nominal duration, s.
        start: start value (turn: heading, rad; drive: base xy, m; arm: tray position, m).
        delta: change (turn: rad; drive: base displacement, m; arm: tray displacement, m).
        yaw0: arm phase: start tray yaw, rad.
        dyaw: arm phase: tray yaw change, rad.
        direction: drive phase: +1 forwards, -1 backwards.
    """

    kind: str
    duration: float
    start: np.ndarray
    delta: np.ndarray
    yaw0: float = 0.0
    dyaw: float = 0.0
    direction: float = 1.0


class BaselineController:
    """Turn, drive, turn, then a straight level arm move: the comparison baseline.

    Args:
        robot: the robot's kinematics.
        payload: the objects on the tray (a :class:`CupConfig` is a one-cup payload); unused by
            the plan: the limits are fixed, as a user would fix them.
        config: a :class:`BaselineConfig` (or a dict of its fields); default limits otherwise.
    """

    name = "baseline"

    def __init__(self, robot: RobotModel, payload: Payload | CupConfig,
                 config: BaselineConfig | dict | None = None) -> None:
        self.robot = robot
        self.payload = as_payload(payload)
        if isinstance(config, dict):
            config = BaselineConfig.model_validate(config)
        self.config = config or BaselineConfig()
        self._home = np.array(robot.home, dtype=float)
        self._max_dq = np.array(robot.velocity_limits, dtype=float)
        p, R = robot.frame_pose((0.0, 0.0, 0.0), self._home, TRAY_FRAME)
        self._p_base_tray_home = p  # tray origin in base_link at home, m
        self._yaw_tray_home = yaw_of(R)  # tray heading relative to the base at home, rad
        self._radius = float(np.hypot(p[0], p[1]))
        self._goal: Goal | None = None
        self._phases: list[_Phase] = []
        self._tau = 0.0
        self._last_t: float | None = None
        self._info = ControllerInfo()

    # ------------------------------------------------------------------ protocol
    @property
    def info(self) -> ControllerInfo:
        """Status of the last step (``message`` names the phase)."""
        return self._info

    def set_goal(self, goal: Goal | None, state: RobotState) -> None:
        """Plan the turn-drive-turn-arm sequence to ``goal`` from ``state`` (``None``: stop).

        Raises:
            ValueError: a goal with non-finite numbers.
        """
        self._last_t = state.t
        self._tau = 0.0
        if goal is None:
            self._goal, self._phases = None, []
            self._info = ControllerInfo(status="idle", message="no goal")
            return
        if not np.all(np.isfinite([*goal.position, goal.yaw])):
            raise ValueError("goal: position and yaw must be finite")
        self._goal = goal
        self._phases = self._plan(goal, state)
        if self._phases[0].kind == "arm":
            self._plan_arm(state)
        self._info = ControllerInfo(status="ok", message=self._phases[0].kind,
                                    predicted_tray_path=self._tray_path(state))

    def step(self, state: RobotState) -> Command:
        """The command for the next control period."""
        t0 = time.perf_counter()
        dt = 0.0 if self._last_t is None else min(max(state.t - self._last_t, 0.0), 0.1)
        self._last_t = state.t
        if self._goal is None:
            self._info = ControllerInfo(status="idle", message="no goal",
                                        solve_ms=1e3 * (time.perf_counter() - t0))
            return Command.zero(self.robot.n_arm)
        try:
            cmd = self._command(state, dt)
            status = "ok"
        except (np.linalg.LinAlgError, FloatingPointError, ValueError) as exc:
            cmd, status = Command.zero(self.robot.n_arm), "fallback"
            self._info.message = f"stopped: {exc}"
        if not cmd.is_finite():
            cmd, status = Command.zero(self.robot.n_arm), "fallback"
        self._info = ControllerInfo(
            status=status, solve_ms=1e3 * (time.perf_counter() - t0),
            message=self._phases[0].kind if status == "ok" else self._info.message,
            predicted_tray_path=self._info.predicted_tray_path,
        )
        return cmd

    # ------------------------------------------------------------------ planning
    def _base_target(self, goal: Goal) -> tuple[np.ndarray, float]:
        """Base pose that puts the tray (arm at home) on the goal: ``(xy, yaw)``."""
        yaw = goal.yaw - self._yaw_tray_home
        xy = np.asarray(goal.position[:2]) - rot_z(yaw)[:2, :2] @ self._p_base_tray_home[:2]
        return xy, yaw

    def _plan(self, goal: Goal, state: RobotState) -> list[_Phase]:
        cfg = self.config
        v, a, j = cfg.max_tray_speed, cfg.max_tray_acc, cfg.max_tray_jerk
        x, y, heading = (float(c) for c in state.base_pose)
        xy_goal, yaw_goal = self._base_target(goal)
        d_xy = xy_goal - np.array([x, y])
        dist = float(np.linalg.norm(d_xy))
        phases: list[_Phase] = []

        def turn(frm: float, to: float) -> float:
            d = wrap_angle(to - frm)
            if abs(d) >= cfg.min_turn:
                T = turn_duration(d, self._radius, v, a, j, cfg.max_base_omega)
                phases.append(_Phase("turn", T, np.array([frm]), np.array([d])))
                return frm + d
            return frm

        if dist >= cfg.min_drive:
            face = math.atan2(d_xy[1], d_xy[0])
            direction = 1.0
            if cfg.allow_reverse:  # total turning forwards vs backwards
                fwd = abs(wrap_angle(face - heading)) + abs(wrap_angle(yaw_goal - face))
                back = face + math.pi
                rev = abs(wrap_angle(back - heading)) + abs(wrap_angle(yaw_goal - back))
                if rev < fwd - math.radians(1.0):  # forwards unless clearly less turning
                    face, direction = back, -1.0
            heading = turn(heading, face)
            phases.append(_Phase("drive", straight_duration(dist, v, a, j), np.array([x, y]),
                                 d_xy, direction=direction))
        turn(heading, yaw_goal)
        phases.append(_Phase("arm", 0.0, np.zeros(3), np.zeros(3)))  # planned when it starts
        phases.append(_Phase("hold", math.inf, np.zeros(3), np.zeros(3)))
        return phases

    def _plan_arm(self, state: RobotState) -> None:
        """Fill in the arm phase from where the tray is now."""
        cfg = self.config
        goal = self._goal
        p, R = self.robot.frame_pose(state.base_pose, state.q, TRAY_FRAME)
        delta = np.asarray(goal.position, dtype=float) - p
        dyaw = wrap_angle(goal.yaw - yaw_of(R))
        T = max(straight_duration(float(np.linalg.norm(delta)), cfg.max_tray_speed,
                                  cfg.max_tray_acc, cfg.max_tray_jerk),
                QUINTIC_PEAK_VEL * abs(dyaw) / cfg.max_tray_yaw_rate)
        ph = self._phases[0]
        ph.duration, ph.start, ph.delta, ph.yaw0, ph.dyaw = T, p, delta, yaw_of(R), dyaw

    def _tray_path(self, state: RobotState, n_turn: int = 12) -> np.ndarray:
        """Planned tray positions (N, 3), world, m: the base phases with the arm at its current
        posture, then the goal."""
        pose = np.array(state.base_pose, dtype=float)
        pts = [self.robot.frame_pose(pose, state.q, TRAY_FRAME)[0]]
        for ph in self._phases:
            if ph.kind == "turn":
                for s in np.linspace(0.0, 1.0, n_turn)[1:]:
                    pts.append(self.robot.frame_pose(
                        (pose[0], pose[1], ph.start[0] + s * ph.delta[0]), state.q, TRAY_FRAME)[0])
                pose[2] = ph.start[0] + ph.delta[0]
            elif ph.kind == "drive":
                pose[:2] = ph.start + ph.delta
                pts.append(self.robot.frame_pose(pose, state.q, TRAY_FRAME)[0])
        pts.append(np.asarray(self._goal.position, dtype=float))
        return np.array(pts)

    # ------------------------------------------------------------------ tracking
    def _advance(self, ph: _Phase, dt: float, rate: float = 1.0) -> tuple[float, float, float]:
        """Advance the phase clock by ``dt`` (scaled by ``rate``); ``(s, ds/dt, d2s/dt2)``."""
        if ph.duration > 0:
            self._tau = min(1.0, self._tau + rate * dt / ph.duration)
            s, ds, dds = quintic(self._tau)
            return s, ds / ph.duration, dds / ph.duration**2
        self._tau = 1.0
        return 1.0, 0.0, 0.0

    def _next_phase(self, state: RobotState) -> None:
        self._phases.pop(0)
        self._tau = 0.0
        if self._phases[0].kind == "arm":
            self._plan_arm(state)

    def _command(self, state: RobotState, dt: float) -> Command:
        while self._phases[0].kind != "hold" and self._tau >= 1.0:
            self._next_phase(state)
        ph = self._phases[0]
        cfg = self.config
        x, y, heading = (float(c) for c in state.base_pose)
        if ph.kind == "turn":
            s, ds, _ = self._advance(ph, dt)
            ref = ph.start[0] + s * ph.delta[0]
            omega = ph.delta[0] * ds + cfg.k_base * wrap_angle(ref - heading)
            return Command(0.0, omega, np.zeros(self.robot.n_arm))
        if ph.kind == "drive":
            s, ds, _ = self._advance(ph, dt)
            length = float(np.linalg.norm(ph.delta))
            u = ph.delta / length
            along = float(np.dot(np.array([x, y]) - ph.start, u))
            cross = float(u[0] * (y - ph.start[1]) - u[1] * (x - ph.start[0]))
            v_line = length * ds + cfg.k_base * (s * length - along)
            line_heading = math.atan2(u[1], u[0]) + (0.0 if ph.direction > 0 else math.pi)
            # turning left moves the robot left whichever way it drives: steer against ``cross``
            omega = cfg.k_base * (wrap_angle(line_heading - heading) - cross)
            return Command(ph.direction * v_line, omega, np.zeros(self.robot.n_arm))
        return Command(0.0, 0.0, self._arm_rates(state, ph, dt))

    def _arm_rates(self, state: RobotState, ph: _Phase, dt: float) -> np.ndarray:
        """Resolved-rate DLS: tray along the straight line (arm phase) or on the goal (hold)."""
        cfg = self.config
        goal = self._goal
        if ph.kind == "arm":
            tau_before = self._tau
            s, ds, _ = self._advance(ph, dt)
        else:
            s, ds = 1.0, 0.0
        if ph.kind == "arm":
            p_ref = ph.start + s * ph.delta
            yaw_ref = ph.yaw0 + s * ph.dyaw
            v_ff = ph.delta * ds
            w_ff = np.array([0.0, 0.0, ph.dyaw * ds])
        else:
            p_ref = np.asarray(goal.position, dtype=float)
            yaw_ref = goal.yaw
            v_ff = np.zeros(3)
            w_ff = np.zeros(3)
        p, R = self.robot.frame_pose(state.base_pose, state.q, TRAY_FRAME)
        e_rot = pin.log3(rot_z(yaw_ref) @ R.T)  # world axes
        twist = np.concatenate([v_ff + cfg.k_pos * (p_ref - p), w_ff + cfg.k_rot * e_rot])
        J = self.robot.whole_body_jacobian(state.base_pose, state.q, TRAY_FRAME)
        J = J[:, self.robot.n_base_inputs:]
        dq = damped_least_squares(J, twist, cfg.damping)
        scale = float(np.max(np.abs(dq) / self._max_dq))
        if scale > 1.0:
            dq = dq / scale
            if ph.kind == "arm":  # slow the reference instead of leaving the line
                self._tau = tau_before
                self._advance(ph, dt, rate=1.0 / scale)
        return dq
