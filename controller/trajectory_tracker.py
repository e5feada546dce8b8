"""``JointTrajectoryTracker``: follows a trajectory file's joint-space curve as a
:class:`controller.interface.Controller` (velocity commands with feedback).

The file's curve is what check-trajectory replays (:func:`controller.trajectory_check.
_interpolant`: quintic, cubic Hermite or clamped cubic through the points). Each
:meth:`JointTrajectoryTracker.step` sends the reference velocity at the end of the control
period (a twin or a velocity loop that ramps to a command over the period then travels the
trapezoid of the reference's velocities) plus proportional feedback on the tracking error
(:class:`controller.replay.ReplayGains`: the arm joints against the reference angles; the base's
along-track, cross-track and heading errors in its own frame, the cross-track term scaled by the
speed as a nonholonomic base needs). The base's forward speed and yaw rate come from the file's
``base_x``, ``base_y``, ``base_yaw`` (world, m, rad): the velocity along the reference heading
(a sideways component is what check-trajectory calls ``nonholonomic``: a diff-drive base cannot
follow it; an omni base follows it and closes its cross-track error sideways; a fixed base none
of it). Without base joints the base holds where it stands. Past the file's end it holds the last
point (the feedback alone). The file's clock starts at :meth:`set_goal` (the goal itself is
where the file ends: :meth:`JointTrajectoryTracker.final_goal`).

What ``POST /api/trajectories/execute`` would run through the loop; ``sloshless sim replay``
(:mod:`sims.trajectory_replay`) drives the twin with it directly.
"""

from __future__ import annotations

import math
import time

import numpy as np

from sloshless.controller.angles import wrap_angle
from sloshless.controller.interface import Command, ControllerInfo, Goal, RobotState
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.controller.replay import ReplayGains
from sloshless.controller.trajectory_check import _interpolant
from sloshless.controller.trajectory_schema import JointTrajectory

#: How far the robot may stand from a file's first point for it to start: rad (each arm
#: joint, the base's heading) and m (the base's position).
START_TOLERANCE_RAD = 0.05
START_TOLERANCE_M = 0.05


class JointTrajectoryTracker:
    """Follows ``traj`` (module docstring).

    Args:
        robot: the robot's kinematics (the goal's tray pose).
        traj: the validated trajectory (its arm joints, optionally the base joints).
        control_period_s: the control tick, s.
        gains: the feedback gains.
    """

    name = "trajectory"

    def __init__(self, robot: RobotModel, traj: JointTrajectory, control_period_s: float = 0.01,
                 gains: ReplayGains | None = None) -> None:
        self.robot = robot
        self.traj = traj
        self.tau = float(control_period_s)
        self.gains = gains or ReplayGains()
        self._evaluate = _interpolant(traj)
        self._t_first = traj.points[0].t
        self.duration_s = traj.points[-1].t - self._t_first
        self._base_cols = tuple(traj.base_column(c) for c in range(3))
        self.has_base = any(c is not None for c in self._base_cols)
        self._arm_cols = [traj.require_arm(robot.joint_names).joint_names.index(n)
                          for n in robot.joint_names]
        self._t0: float | None = None
        self._hold_pose: np.ndarray | None = None
        self._info = ControllerInfo()
        #: largest tracking errors seen: arm joint (rad), base position (m)
        self.max_joint_error_rad = 0.0
        self.max_base_error_m = 0.0

    @property
    def info(self) -> ControllerInfo:
        return self._info

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(base pose, base pose rate, q, dq)`` ``t`` s into the file (world m, rad and their
        rates; held at the ends: zero rates outside ``[0, duration_s]``)."""
        tc = min(max(t, 0.0), self.duration_s)
        pos, vel, _ = self._evaluate(np.array([self._t_first + tc]))
        pos, vel = pos[0], vel[0]
        if not 0.0 <= t <= self.duration_s:
            vel = np.zeros_like(vel)
        base, dbase = np.zeros(3), np.zeros(3)
        for c, col in enumerate(self._base_cols):
            if col is not None:
                base[c], dbase[c] = pos[col], vel[col]
        return base, dbase, pos[self._arm_cols], vel[self._arm_cols]

    def start_state(self) -> tuple[np.ndarray, np.ndarray]:
        """``(base pose, q)`` at the file's first point (the base at the origin without base
        joints)."""
        base, _, q, _ = self.reference(0.0)
        return base, q

    def final_goal(self, base_pose: np.ndarray | None = None) -> Goal:
        """The tray's pose at the file's last point, as a goal (position m, yaw rad, world);
        ``base_pose``: where the base stands (x, y, yaw; m, rad), for a file without base joints
        (the base holds; default the origin)."""
        base, _, q, _ = self.reference(self.duration_s)
        if not self.has_base and base_pose is not None:
            base = np.asarray(base_pose, float)
        p, R = self.robot.frame_pose(base, q, TRAY_FRAME)
        return Goal(position=tuple(float(v) for v in p), yaw=math.atan2(R[1, 0], R[0, 0]))

    def start_error(self, state: RobotState) -> str | None:
        """Why the file cannot start from ``state`` (one line naming the joint), or None: the
        robot must stand within :data:`START_TOLERANCE_RAD` of the first point's arm joints
        and, where the file has base joints, within :data:`START_TOLERANCE_M` and
        :data:`START_TOLERANCE_RAD` of its base pose."""
        base, q = self.start_state()
        err = np.array([wrap_angle(float(e)) for e in np.asarray(state.q, float) - q])
        worst = int(np.argmax(np.abs(err)))
        if abs(err[worst]) > START_TOLERANCE_RAD:
            return (f"the trajectory starts with {self.robot.joint_names[worst]} at "
                    f"{q[worst]:.3f} rad, the robot's is at {state.q[worst]:.3f} rad (more than "
                    f"{START_TOLERANCE_RAD:g} rad apart): plan it from where the robot stands")
        if self.has_base:
            pose = np.asarray(state.base_pose, float)
            dist = math.hypot(pose[0] - base[0], pose[1] - base[1])
            dyaw = abs(wrap_angle(float(pose[2] - base[2])))
            if dist > START_TOLERANCE_M or dyaw > START_TOLERANCE_RAD:
                return (f"the trajectory's base starts at ({base[0]:.3f}, {base[1]:.3f}, "
                        f"{base[2]:.3f}), the robot's stands at ({pose[0]:.3f}, {pose[1]:.3f}, "
                        f"{pose[2]:.3f}) (m, m, rad): plan it from where the robot stands")
        return None

    def goal_note(self) -> str:
        """How closely the file was followed (the finished goal's message)."""
        note = (f"followed the {self.duration_s:.2f} s trajectory within "
                f"{math.degrees(self.max_joint_error_rad):.3g} deg (arm)")
        if self.has_base:
            note += f" and {self.max_base_error_m * 100:.1f} cm (base)"
        return note

    def set_goal(self, goal: Goal | None, state: RobotState) -> None:
        """Start the file now (``goal``: where it ends, informational); ``None``: hold still
        where the robot stands."""
        if goal is None:
            self._t0 = None
            self._hold_pose = np.asarray(state.base_pose, float).copy()
            return
        self._t0 = float(state.t)
        self._hold_pose = None

    def replan(self, goal: Goal, state: RobotState) -> None:
        """A stall: the file is the plan; it plays on."""

    def step(self, state: RobotState) -> Command:
        """The reference velocity at the end of this tick, plus the feedback."""
        started = time.perf_counter()
        if self._t0 is None:
            self._info = ControllerInfo(status="idle", solve_ms=0.0)
            return Command.zero()
        t = float(state.t) - self._t0
        base_now, _, q_now, _ = self.reference(t)
        base_next, dbase_next, _, dq_next = self.reference(t + self.tau)
        pose = np.asarray(state.base_pose, float)
        g = self.gains
        c, s = math.cos(pose[2]), math.sin(pose[2])
        motion = self.robot.base_motion
        c_ref, s_ref = math.cos(base_next[2]), math.sin(base_next[2])
        v = c_ref * dbase_next[0] + s_ref * dbase_next[1]
        vy = -s_ref * dbase_next[0] + c_ref * dbase_next[1]
        omega = float(dbase_next[2])
        if self.has_base:
            dx, dy = base_now[0] - pose[0], base_now[1] - pose[1]
            e_along, e_cross = c * dx + s * dy, -s * dx + c * dy
            e_head = wrap_angle(float(base_now[2] - pose[2]))
            v += g.along * e_along
            if motion.holonomic:  # it closes the cross-track error sideways
                vy += g.along * e_cross
                omega += g.heading * e_head
            else:
                omega += g.heading * e_head + g.cross * v * e_cross
            self.max_base_error_m = max(self.max_base_error_m, math.hypot(dx, dy))
        v, vy, omega = motion.to_command(motion.of_command(v, vy, omega))  # what it can take
        q = np.asarray(state.q, float)
        e_q = np.array([wrap_angle(float(e)) for e in q_now - q])
        self.max_joint_error_rad = max(self.max_joint_error_rad, float(np.abs(e_q).max()))
        self._info = ControllerInfo(status="ok", solve_ms=(time.perf_counter() - started) * 1e3)
        return Command(float(v), float(omega), dq_next + g.joints * e_q, float(vy))
