"""``TrajectoryReplay``: plays a precomputed whole-body trajectory as a :class:`Controller`.

The trajectory is a list of segments, one per goal (:class:`controller.nmpc.time_optimal.
Segment`: node states ``(N + 1, nx)`` of the NMPC's prediction model and the piecewise-constant
jerk of each interval). :meth:`TrajectoryReplay.set_goal` starts the next segment where the
last one ends on the trajectory's own clock (if the goal was counted reached before that end or
within ``clock_slack_s`` after it, else at the state's time), so the water, which a goal leaves
sloshing, is where the plan has it when the next segment starts. Each :meth:`step` sends the
generalized velocity the segment reaches at the end of the tick (exact: the jerk integrated), as
the NMPC does, plus light proportional feedback on the tracking error (the arm joints against
the reference angles; the base's along-track, cross-track and heading errors in its own frame:
a differential-drive base steers out the cross-track error, the term scaled by the commanded
speed as a nonholonomic base needs, an omnidirectional one drives it out sideways, a fixed one
has none), so small integration differences do not add up. Every size and slice comes from the
robot (:class:`controller.nmpc.layout.StateLayout`, :mod:`controller.base_motion`). Past a
segment's end the base holds the segment's last pose and the arm servos the tray onto the goal
itself (resolved rate: the arm's tray Jacobian's pseudo-inverse on the position and
level-and-heading error, ``ReplayGains.goal``), for an optimum that ends on the edge of the
goal's tolerance, where the twin's last tenth of a millimetre would decide (the servo takes
about 0.7 s to come to rest, and the next segment then starts off the trajectory's clock). It
never plans: it is open loop but for that feedback; a
stall's re-plan (:func:`sims.loop.replan`) changes nothing.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sloshless.controller.angles import rot_z, wrap_angle
from sloshless.controller.interface import Command, ControllerInfo, Goal, RobotState
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.controller.nmpc.dynamics import integrate_jerk
from sloshless.controller.nmpc.layout import StateLayout
from sloshless.controller.nmpc.time_optimal import Segment

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(6)


@dataclass(frozen=True)
class ReplayGains:
    """Feedback gains of the replay, 1/s (0: open loop).

    Attributes:
        joints: on the joint angle errors.
        along: on the base's along-track error.
        heading: on the base's heading error.
        cross: a differential-drive base's, on the cross-track error times the reference speed
            (rad/s per m and m/s); an omnidirectional base takes ``along`` on it too.
        goal: on the tray's error to the goal past a segment's end.
    """

    joints: float = 2.0
    along: float = 2.0
    heading: float = 2.0
    cross: float = 3.0
    goal: float = 5.0


class TrajectoryReplay:
    """Plays ``segments`` one per goal (module docstring).

    Args:
        robot: the robot's kinematics.
        segments: the trajectory, one segment per goal.
        control_period_s: the control tick, s.
        gains: the feedback gains.
        clock_slack_s: how long after a segment's end, s, the next goal may be given and the
            next segment still start on the trajectory's clock (default two control ticks).
    """

    name = "replay"

    def __init__(self, robot: RobotModel, segments: Sequence[Segment],
                 control_period_s: float = 0.01, gains: ReplayGains | None = None,
                 clock_slack_s: float | None = None) -> None:
        if not segments:
            raise ValueError("segments: at least one")
        self.robot = robot
        self.layout = StateLayout.for_robot(robot)
        self.goal: Goal | None = None
        self.segments = tuple(segments)
        self.tau = float(control_period_s)
        self.gains = gains or ReplayGains()
        self.clock_slack_s = 2.0 * self.tau if clock_slack_s is None else float(clock_slack_s)
        self._index = -1
        self._t0 = 0.0
        self._info = ControllerInfo()

    @property
    def info(self) -> ControllerInfo:
        return self._info

    def set_goal(self, goal: Goal | None, state: RobotState) -> None:
        """Start the next segment (``goal`` itself is in the trajectory already); ``None``: hold
        where the current segment ends.

        The next segment starts on the trajectory's own clock, where the last one ends, when the
        goal was counted reached before that end or within ``clock_slack_s`` after it
        (:meth:`segment_start`):
        the water then is in the state the plan left it in. Later (the arm servoed onto the goal
        first), it starts now, and the water no longer matches the plan's.
        """
        t = float(state.t)
        if goal is not None and self._index + 1 < len(self.segments):
            if self._index >= 0:
                t = self.segment_start(t)
            self._index += 1
        elif goal is None:
            t = self._t0
        self.goal = goal
        self._t0 = t

    @property
    def segment_t0(self) -> float:
        """When the current segment started, s (the state's clock)."""
        return self._t0

    def segment_start(self, t: float) -> float:
        """When the segment after the current one starts if its goal is given at ``t`` (s): the
        current one's end on the trajectory's clock, if ``t`` is before it or at most
        ``clock_slack_s`` after it (the tray comes to rest inside the tolerance in the segment's
        last ticks, or a tick after), else ``t``. Before it the replay holds the end until then."""
        end = self._t0 + self.segments[self._index].T
        return end if t <= end + self.clock_slack_s + 1e-9 else t

    def replan(self, goal: Goal, state: RobotState) -> None:
        """A stall (:func:`sims.loop.replan`): a replay has nothing to re-plan; it plays on."""

    def reference(self, s: float) -> np.ndarray:
        """The current segment's state ``s`` s into it (``nx``; held past its end).

        ``nu``, ``acc``, ``q`` and the heading exactly (the jerk integrated), ``(x, y)`` by
        quadrature of the base's speed along that heading (plus the linear blend of what it
        misses at the next node, so the nodes are met), the water linearly between the nodes.
        """
        seg = self.segments[max(self._index, 0)]
        h = seg.h
        if s >= seg.T:
            return seg.X[-1].copy()
        k = min(int(max(s, 0.0) / h), seg.N - 1)
        t = max(s, 0.0) - k * h
        x, u = seg.X[k], seg.U[k]
        L = self.layout
        xy = L.pose.start + np.arange(2)
        out = x + (seg.X[k + 1] - x) * (t / h)
        out[L.nu], out[L.acc], out[L.arm], out[L.pose.start + 2] = integrate_jerk(x, u, t, L)
        miss = seg.X[k + 1][xy] - x[xy] - self._travel(x, u, h)
        out[xy] = x[xy] + self._travel(x, u, t) + miss * (t / h)
        return out

    def _travel(self, x: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        """The base's ``(dx, dy)`` (m, world) over ``t`` s from the node state ``x`` under the
        jerk ``u`` (Gauss-Legendre quadrature of its pose rate, :meth:`BaseMotion.pose_rate`)."""
        L = self.layout
        b, w_idx = L.n_base, L.base.yaw_rate
        tau = 0.5 * t * (_GL_NODES + 1.0)
        nu, acc = x[L.nu][:b], x[L.acc][:b]
        nu_t = [nu[i] + acc[i] * tau + u[i] * tau**2 / 2 for i in range(b)]
        yaw = x[L.pose.start + 2] + (0.0 if w_idx is None else nu[w_idx] * tau
                                     + acc[w_idx] * tau**2 / 2 + u[w_idx] * tau**3 / 6)
        dx, dy, _ = L.base.pose_rate(yaw, nu_t)
        w = 0.5 * t * _GL_WEIGHTS
        return np.array([np.sum(w * dx), np.sum(w * dy)])

    def step(self, state: RobotState) -> Command:
        """The velocity the reference reaches at the end of this tick, plus the feedback."""
        t0 = time.perf_counter()
        L = self.layout
        if self._index < 0:
            self._info = ControllerInfo(status="idle", solve_ms=0.0)
            return Command.zero(L.n_arm)
        s = float(state.t) - self._t0
        ref_now = self.reference(s)
        nu = self.reference(s + self.tau)[L.nu].copy()
        pose = np.asarray(state.base_pose, float)
        b = L.n_base
        nu[:b] += self._base_feedback(ref_now[L.pose], pose, nu[:b])
        q = np.asarray(state.q, float)
        seg = self.segments[self._index]
        if s >= seg.T and self.goal is not None:
            nu[b:] = self._servo(pose, q)
        else:
            dq_err = np.array([wrap_angle(float(e)) for e in ref_now[L.arm] - q])
            nu[b:] += self.gains.joints * dq_err
        self._info = ControllerInfo(status="ok", solve_ms=(time.perf_counter() - t0) * 1e3)
        return Command.of_inputs(L.base, nu[:b], nu[b:].copy())

    def _base_feedback(self, ref_pose: np.ndarray, pose: np.ndarray,
                       nu_ref: np.ndarray) -> np.ndarray:
        """What the feedback adds to the base's inputs (module docstring), from the reference
        pose and the pose now (``(x, y, yaw)``, world) and the reference inputs."""
        base, g = self.layout.base, self.gains
        add = np.zeros(base.n)
        if not base.moves:
            return add
        dx, dy = ref_pose[0] - pose[0], ref_pose[1] - pose[1]
        c, sn = math.cos(pose[2]), math.sin(pose[2])
        e_along, e_cross = c * dx + sn * dy, -sn * dx + c * dy
        e_head = wrap_angle(float(ref_pose[2] - pose[2]))
        w = base.yaw_rate
        add[0] = g.along * e_along
        if base.holonomic:
            add[1] = g.along * e_cross
            add[w] = g.heading * e_head
        else:
            add[w] = g.heading * e_head + g.cross * (nu_ref[0] + add[0]) * e_cross
        return add

    def _servo(self, pose: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Joint rates (``n_arm``, rad/s) that move the tray onto the goal, level, at the goal's
        yaw."""
        p, R = self.robot.frame_pose(pose, q, TRAY_FRAME)
        R_goal = rot_z(self.goal.yaw)
        E = R_goal @ R.T
        rot = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
        err = np.concatenate([np.asarray(self.goal.position, float) - p, rot])
        J = self.robot.whole_body_jacobian(pose, q, TRAY_FRAME)[:, self.layout.n_base:]
        return self.gains.goal * (np.linalg.pinv(J, rcond=1e-3) @ err)
