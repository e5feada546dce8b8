"""Arm postures that turn the tray about the vertical: the arm's share of a goal's heading change.

The guidance places the base so that the tray, held in one of these postures, lands on the goal
(:class:`controller.nmpc.guidance.Guidance`); the base then turns less, and the arm turns the
tray the rest of the way as the path blends it in. Two families, each parameterised by the tray's
yaw ``s`` (rad) relative to the nominal posture's, about world z, the tray level throughout:

- :class:`ShoulderCircle`: only the arm's first joint turns (its axis is vertical), so the tray
  swings on a circle about that axis at its own height. One joint: its rate limit is the turn's.
- :class:`ArmTurn`: every joint moves, the tray kept level at the nominal height, by the
  least joint motion weighted by each joint's rate limit (inverse kinematics along ``s``,
  tabulated). Joints 1 and 5 share the turn (about 0.55 and 0.58 rad per rad at the home
  posture), so the tray turns about 1.4 times faster than the first joint alone could turn it,
  and swings on a tighter curve. Issue 11's time-optimal goal-behind turns the tray 1.5 rad this
  way (joint 1 by 0.61, joint 5 by -0.89 rad) while the base turns the rest in reverse.

Each family offers turns within its bounds (``lower``, ``upper``) and at most the turn its joints
make over a path of a given duration along the guidance's raised-cosine blend
(:meth:`TurnPostures.offers`: the blend peaks at pi / 2 times its mean rate).
Units: m, rad, s; the base frame (x forward, z up).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from sloshless.controller.angles import wrap_angle, yaw_of
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.controller.nmpc.constraints import joint_position_limits

#: Joint-1 turn (rad) of the postures :meth:`ShoulderCircle.fit` fits its circle through.
SHOULDER_FIT = 0.5
#: Tray-yaw step (rad) of :class:`ArmTurn`'s table (linearly interpolated between).
ARM_TURN_STEP = 0.1
#: Least manipulability of an :class:`ArmTurn` posture, relative to the nominal one's (the NMPC
#: keeps ``limits.manipulability_min``; well before it the arm's joint rates per tray motion grow).
MIN_MANIPULABILITY_RATIO = 0.3
#: Largest pose error (rad, m) at which an inverse-kinematics solution counts as converged.
IK_TOLERANCE = 1e-5
#: Weights of the inverse kinematics' residual: joint motion (times each joint's inverse rate
#: limit), the tray's orientation error and its height error.
IK_WEIGHTS = (0.1, 1000.0, 1000.0)


class TurnPostures:
    """A family of postures turning the tray by ``s`` rad (see the module docstring).

    Attributes:
        name: the family, for inspection (``"shoulder"``, ``"arm"``).
        lower: the largest turn offered clockwise, rad (<= 0).
        upper: the largest turn offered anticlockwise, rad (>= 0).
        rate: the largest tray turn rate its joints make, rad/s (peak of the blend).
    """

    name: str = ""
    lower: float = 0.0
    upper: float = 0.0
    rate: float = 0.0

    def tray(self, s: float | np.ndarray) -> tuple[np.ndarray, np.ndarray | float]:
        """The tray origin (m; ``(3,)``, or ``(n, 3)`` for an array ``s``) and heading (rad) in
        the base frame with the tray turned by ``s`` rad."""
        raise NotImplementedError

    def q(self, s: float | np.ndarray) -> np.ndarray:
        """The postures ``(n, n_arm)`` (rad) turning the tray by each of ``s`` (a scalar: one
        row)."""
        raise NotImplementedError

    def reach(self, duration: float) -> float:
        """The largest turn (rad) its joints make over a path of ``duration`` s: blended along a
        raised cosine, its peak rate is pi / 2 times the turn over the duration, at most
        :attr:`rate`."""
        return 2.0 * duration * self.rate / math.pi

    def holds(self, s: float) -> bool:
        """Whether a turn of the tray by ``s`` rad is within the family's range."""
        return self.lower - 1e-9 <= s <= self.upper + 1e-9

    def offers(self, s: float, duration: float, start: float = 0.0) -> bool:
        """Whether the family turns the tray to ``s`` rad from ``start`` rad over a path of
        ``duration`` s."""
        return self.holds(s) and abs(s - start) <= self.reach(duration) + 1e-12


@dataclass(frozen=True)
class ShoulderCircle(TurnPostures):
    """The nominal posture with only its first joint turned; see the module docstring.

    Attributes:
        centre: the joint's axis, x and y in the base frame, m.
        arm: the tray origin in the nominal posture minus ``centre`` (x, y), m.
        z: the tray's height in the base frame, m.
        yaw: the tray's heading in the base frame in the nominal posture, rad.
        sign: joint 1 turns by ``sign * s`` to turn the tray by ``s`` (+1 or -1; 0: the axis is
            not vertical in this posture, and no turn is offered: both bounds 0).
        q_nominal: the nominal posture, rad.
    """

    centre: np.ndarray
    arm: np.ndarray
    z: float
    yaw: float
    sign: float
    q_nominal: np.ndarray
    lower: float = 0.0
    upper: float = 0.0
    rate: float = 0.0
    name: str = "shoulder"

    @classmethod
    def fit(cls, robot: RobotModel, q_nominal: np.ndarray, limit: float,
            rate: float) -> ShoulderCircle:
        """The circle of ``q_nominal``'s tray about joint 1 (from its forward kinematics),
        offering turns up to ``limit`` rad at up to ``rate`` rad/s."""
        q = np.asarray(q_nominal, float)
        poses = []
        for s in (0.0, SHOULDER_FIT, -SHOULDER_FIT):
            qs = q.copy()
            qs[0] += s
            p, R = robot.frame_pose([0.0, 0.0, 0.0], qs, TRAY_FRAME)
            poses.append((np.asarray(p, float), yaw_of(R)))
        (p0, y0), (p1, y1), (p2, _) = poses
        turn = wrap_angle(y1 - y0)
        if abs(p1[2] - p0[2]) > 1e-6 or abs(abs(turn) - SHOULDER_FIT) > 1e-6:
            return cls(p0[:2].copy(), np.zeros(2), float(p0[2]), y0, 0.0, q, 0.0, 0.0, rate)
        # the centre: equidistant from p0, p1 and p2 (the circle through the three)
        A = 2.0 * np.array([p1[:2] - p0[:2], p2[:2] - p0[:2]])
        b = np.array([p1[:2] @ p1[:2] - p0[:2] @ p0[:2], p2[:2] @ p2[:2] - p0[:2] @ p0[:2]])
        centre = np.linalg.solve(A, b)
        return cls(centre, p0[:2] - centre, float(p0[2]), y0, math.copysign(1.0, turn), q,
                   -float(limit), float(limit), float(rate))

    def tray(self, s: float | np.ndarray) -> tuple[np.ndarray, np.ndarray | float]:
        a = np.asarray(s, float)
        c, sn = np.cos(a), np.sin(a)
        x = self.centre[0] + c * self.arm[0] - sn * self.arm[1]
        y = self.centre[1] + sn * self.arm[0] + c * self.arm[1]
        p = np.stack([x, y, np.full(np.shape(a), self.z)], axis=-1)
        yaw = self.yaw + a
        return p, (float(yaw) if np.ndim(a) == 0 else yaw)

    def q(self, s: float | np.ndarray) -> np.ndarray:
        s = np.atleast_1d(np.asarray(s, float))
        out = np.tile(self.q_nominal, (s.size, 1))
        out[:, 0] += self.sign * s
        return out


@dataclass(frozen=True)
class ArmTurn(TurnPostures):
    """The whole arm's turn of the tray, tabulated; see the module docstring.

    Attributes:
        s: the table's tray turns, rad (ascending, 0 among them).
        postures: the posture at each ``(len(s), n_arm)``, rad.
        trays: the tray origin at each ``(len(s), 3)``, m (base frame).
        yaws: the tray's heading at each, rad (base frame; unwrapped).
    """

    s: np.ndarray
    postures: np.ndarray
    trays: np.ndarray
    yaws: np.ndarray
    lower: float = 0.0
    upper: float = 0.0
    rate: float = 0.0
    name: str = "arm"

    @classmethod
    def fit(cls, robot: RobotModel, q_nominal: np.ndarray, limit: float, rate_fraction: float,
            workspace: tuple[Sequence[float], Sequence[float]],
            joint_rates: Sequence[float] | None = None) -> ArmTurn:
        """Solve the postures from ``q_nominal`` outwards in steps of :data:`ARM_TURN_STEP` up to
        ``limit`` rad each way (each from its neighbour), stopping where a solution does not
        converge, leaves the joint limits or the tray origin's ``workspace`` box (base frame,
        lower and upper corner, m), or loses manipulability (:data:`MIN_MANIPULABILITY_RATIO`).
        The turn rate is ``rate_fraction`` of the fastest the ``joint_rates`` (rad/s) allow
        anywhere in the table (default: the robot's limits)."""
        q0 = np.asarray(q_nominal, float)
        joint_rates = robot.velocity_limits if joint_rates is None else joint_rates
        p0, R0 = robot.frame_pose([0.0, 0.0, 0.0], q0, TRAY_FRAME)
        rates = np.asarray(joint_rates, float)
        lo_box, hi_box = np.asarray(workspace[0], float), np.asarray(workspace[1], float)
        q_lo, q_hi = joint_position_limits(robot)
        manip0 = robot.manipulability(q0, robot.ee_frame)
        table = {0.0: (q0, np.asarray(p0, float), yaw_of(R0))}  # turn: posture, tray, heading
        n = int(math.floor(limit / ARM_TURN_STEP + 1e-9))
        for sign in (1.0, -1.0):
            q = q0
            for k in range(1, n + 1):
                s = sign * k * ARM_TURN_STEP
                q, ok = _solve(robot, q0, q, Rotation.from_euler("z", s).as_matrix() @ R0,
                               float(p0[2]), rates)
                p, R = robot.frame_pose([0.0, 0.0, 0.0], q, TRAY_FRAME)
                if not (ok and np.all(q >= q_lo) and np.all(q <= q_hi)
                        and np.all(p >= lo_box) and np.all(p <= hi_box)
                        and robot.manipulability(q, robot.ee_frame)
                        >= MIN_MANIPULABILITY_RATIO * manip0):
                    break
                table[round(s, 9)] = (q, np.asarray(p, float), yaw_of(R))
        s = np.array(sorted(table))
        Q, trays, yaws = (np.array(column) for column in zip(*(table[v] for v in s), strict=True))
        if s.size < 2:
            return cls(s, Q, trays, yaws, 0.0, 0.0, 0.0)
        # the tray's fastest turn: each joint at its limit over its steepest stretch
        slope = np.abs(np.diff(Q, axis=0)) / np.diff(s)[:, None]
        rate = rate_fraction * float(np.min(rates[None, :] / np.maximum(slope, 1e-9)))
        return cls(s, Q, trays, np.unwrap(yaws), float(s[0]), float(s[-1]), rate)

    def tray(self, s: float | np.ndarray) -> tuple[np.ndarray, np.ndarray | float]:
        a = np.asarray(s, float)
        flat = np.atleast_1d(a)
        p = np.column_stack([np.interp(flat, self.s, self.trays[:, j]) for j in range(3)])
        yaw = np.interp(flat, self.s, self.yaws)
        return (p[0], float(yaw[0])) if np.ndim(a) == 0 else (p, yaw)

    def q(self, s: float | np.ndarray) -> np.ndarray:
        flat = np.atleast_1d(np.asarray(s, float))
        return np.column_stack([np.interp(flat, self.s, self.postures[:, j])
                                for j in range(self.postures.shape[1])])


def _solve(robot: RobotModel, q_nominal: np.ndarray, guess: np.ndarray, R_target: np.ndarray,
           z_target: float, rates: np.ndarray) -> tuple[np.ndarray, bool]:
    """The posture nearest ``q_nominal`` (joint motion over each joint's rate limit) holding the
    tray at orientation ``R_target`` and height ``z_target`` (base frame), from ``guess``;
    and whether it holds them within :data:`IK_TOLERANCE`."""
    w_q, w_r, w_z = IK_WEIGHTS
    wq = w_q / rates

    def errors(q: np.ndarray) -> tuple[np.ndarray, float]:
        p, R = robot.frame_pose([0.0, 0.0, 0.0], q, TRAY_FRAME)
        return Rotation.from_matrix(R @ R_target.T).as_rotvec(), float(p[2]) - z_target

    def residual(q: np.ndarray) -> np.ndarray:
        e_r, e_z = errors(q)
        return np.concatenate([wq * (q - q_nominal), w_r * e_r, [w_z * e_z]])

    def jacobian(q: np.ndarray) -> np.ndarray:
        J = robot.whole_body_jacobian([0.0, 0.0, 0.0], q, TRAY_FRAME)[:, robot.n_base_inputs:]
        return np.vstack([np.diag(wq), w_r * J[3:], w_z * J[2:3]])

    sol = least_squares(residual, guess, jac=jacobian, xtol=1e-10, ftol=1e-10, gtol=1e-10)
    e_r, e_z = errors(sol.x)
    return sol.x, bool(np.linalg.norm(e_r) < IK_TOLERANCE and abs(e_z) < IK_TOLERANCE)


@lru_cache(maxsize=8)
def _cached_arm_turn(robot: RobotModel, q: tuple[float, ...], limit: float, fraction: float,
                     workspace: tuple[tuple[float, ...], tuple[float, ...]],
                     rates: tuple[float, ...]) -> ArmTurn:
    return ArmTurn.fit(robot, np.array(q), limit, fraction, workspace, rates)


def turn_postures(robot: RobotModel, q_nominal: np.ndarray, shoulder_turn: float,
                  shoulder_rate: float, arm_turn: float, arm_turn_rate: float,
                  workspace: tuple[Sequence[float], Sequence[float]],
                  joint_rates: Sequence[float] | None = None) -> tuple[TurnPostures, ...]:
    """The families the guidance chooses from (those offering a turn): the shoulder's circle
    (up to ``shoulder_turn`` rad at ``shoulder_rate`` rad/s) and the whole arm's turn (up to
    ``arm_turn`` rad at ``arm_turn_rate`` of the joints' rate limits; its table is solved once
    per robot, posture and settings, about 0.35 s on the 2-core VM, and kept; the joints' rate
    limits default to the robot's)."""
    q = np.asarray(q_nominal, float)
    joint_rates = robot.velocity_limits if joint_rates is None else joint_rates
    out: list[TurnPostures] = []
    circle = ShoulderCircle.fit(robot, q, shoulder_turn, shoulder_rate)
    if circle.sign != 0.0 and shoulder_turn > 0.0:
        out.append(circle)
    if arm_turn > 0.0:
        ws = (tuple(float(v) for v in workspace[0]), tuple(float(v) for v in workspace[1]))
        arm = _cached_arm_turn(robot, tuple(float(v) for v in q), float(arm_turn),
                               float(arm_turn_rate), ws, tuple(float(v) for v in joint_rates))
        if arm.upper - arm.lower > 0.0:
            out.append(arm)
    return tuple(out)
