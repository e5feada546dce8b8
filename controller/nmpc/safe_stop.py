"""The safe stop: jerk-limited braking that keeps every object of the payload in place.

Used when the NMPC cannot give a trustworthy command (solver failure, a late tick, a bad state).
Every generalized velocity ``(v, omega, dq1..dq6)`` is braked in proportion, so that all stop
together and the tray decelerates along its own velocity at ``|v_tray| / T``, with ``T`` the least
stopping time for which that stays within what friction and tipping allow the cup on the tray as
it is tilted now (with the configured margins) for EVERY support contact of the payload (each
object with what is stacked on it, on its support: its friction and its tipping) and every axis
within its acceleration limit.

The NMPC tilts the tray into its acceleration like a waiter; braking reverses the acceleration,
so that tilt turns adverse, and at rest a tilt steeper than the friction angle slides the cup by
itself (10 degrees with friction 0.15). So, with ``level=True`` (the NMPC's fallback), the arm
joints brake towards a *levelling* velocity instead of zero: the joint rates that rotate the tray
about its own origin towards level (no translation of the tray, so the proportional braking of
the translation is unchanged), at most :data:`LEVEL_RATE_MAX`; it vanishes once the tray is
level, and as the tray levels the braking budget grows.

Each axis follows its braking acceleration through a jerk-limited servo towards
``-sign(e) min(|e| / T, sqrt(2 J |e|))``, ``e`` the velocity still to remove; the square-root
branch lands speed and acceleration on the target together. The result never contains NaN:
non-finite inputs brake from zero acceleration.
"""

from __future__ import annotations

import math

import numpy as np

from sloshless.controller.angles import tilt_of
from sloshless.controller.cup import GRAVITY, CupConfig
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel, damped_least_squares
from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.payload import Payload, as_payload

#: Least braking acceleration, as a fraction of each axis's acceleration limit.
MIN_RATE_FRACTION = 0.02
#: Levelling: tray rotation rate per radian of tilt (1/s), its cap (rad/s) and the tilt below
#: which the tray counts as level (rad).
LEVEL_GAIN = 3.0
LEVEL_RATE_MAX = 0.6
LEVEL_TOL = math.radians(0.3)
#: Damping of the levelling's least-squares inverse of the tray Jacobian (m, rad).
LEVEL_DAMPING = 0.01
#: Least rate (rad/s^2) at which an arm joint moves towards its levelling velocity.
LEVEL_ACC = 1.0
#: A tray at rest needs levelling beyond this tilt (rad), or beyond the tilt whose tangent is
#: this fraction of the payload's least tangential-to-normal ratio
#: (:meth:`SafeStop.needs_leveling`).
LEVEL_HOLD_MAX = math.radians(10.0)
LEVEL_HOLD_FRACTION = 0.5


class SafeStop:
    """Jerk-limited braking for one robot, payload and configuration.

    Args:
        robot: the kinematic model.
        payload: the objects on the tray (a :class:`CupConfig` is a one-cup payload); their
            friction coefficients are the contacts'.
        config: the NMPC configuration (margins and limits).
    """

    def __init__(self, robot: RobotModel, payload: Payload | CupConfig,
                 config: NmpcConfig) -> None:
        self.robot = robot
        self.payload = as_payload(payload)
        self.config = config
        self.limit_ratio = self._limit_ratio()
        self.acc_limit = np.asarray(config.limits.acceleration, dtype=float)
        self.jerk_limit = np.asarray(config.limits.jerk, dtype=float)

    def _limit_ratio(self) -> float:
        """Least tangential-to-normal specific force ratio over every contact: friction
        ``mu (1 - friction_margin)`` and tipping ``((1 - tip_margin) a - |d_xy|) / h`` (``a`` the
        footprint's radius or smaller half extent, ``d`` the assembly's centre of mass from its
        base centre, ``h`` its height), dimensionless."""
        m = self.config.margins
        keep = 1.0 - m.tip_margin
        out = math.inf
        for c in self.payload.contacts():
            d = np.asarray(c.com, float) - np.asarray(c.base, float)
            a = min(c.footprint[1:])
            tip = max(0.0, keep * a - float(np.hypot(d[0], d[1]))) / max(float(d[2]), 1e-6)
            out = min(out, c.friction * (1.0 - m.friction_margin), tip)
        return out

    def tray_acceleration_budget(self, base_pose: np.ndarray, q: np.ndarray) -> float:
        """Tangential acceleration (m/s^2) every object can take on the tray as it is tilted
        now (the least over the payload's contacts)."""
        _, R = self.robot.frame_pose(base_pose, q, TRAY_FRAME)
        cos_tilt = float(np.clip(R[2, 2], -1.0, 1.0))
        sin_tilt = math.sqrt(max(0.0, 1.0 - cos_tilt**2))
        limit = self.limit_ratio
        # tangential load g sin(tilt) + a must stay below limit * (g cos(tilt) - a sin(tilt))
        budget = (limit * GRAVITY * cos_tilt - GRAVITY * sin_tilt) / (1.0 + limit * sin_tilt)
        return max(0.2, 0.5 * budget)

    def tray_tilt(self, base_pose: np.ndarray, q: np.ndarray) -> float:
        """Angle between the tray's normal and world z, rad."""
        _, R = self.robot.frame_pose(base_pose, q, TRAY_FRAME)
        return tilt_of(R)

    def needs_leveling(self, base_pose: np.ndarray, q: np.ndarray) -> bool:
        """Whether the tray, held still as it is, should be levelled: tilted beyond
        ``LEVEL_HOLD_MAX`` or beyond ``atan(LEVEL_HOLD_FRACTION * limit_ratio)`` (at rest, the
        tangential-to-normal load of every contact is ``tan(tilt)``; half of what friction and
        tipping allow, with the configured margins, is kept in hand). True when the pose cannot
        be evaluated."""
        try:
            tilt = self.tray_tilt(np.asarray(base_pose, float), np.asarray(q, float))
        except (ValueError, np.linalg.LinAlgError):
            return True
        if not math.isfinite(tilt):
            return True
        return tilt > min(LEVEL_HOLD_MAX, math.atan(LEVEL_HOLD_FRACTION * self.limit_ratio))

    def leveling_velocity(self, base_pose: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Generalized velocity (n_nu) that rotates the tray about its origin towards level.

        Base still; the arm's rates from the damped inverse of its 6 x n_arm tray Jacobian for the
        twist ``(0, omega)``, ``omega`` about ``z_tray x e_z`` at ``LEVEL_GAIN`` times the tilt
        (capped at ``LEVEL_RATE_MAX``), within each joint's velocity limit. Zero when level.
        """
        nb = self.robot.n_base_inputs
        out = np.zeros(nb + self.robot.n_arm)
        try:
            _, R = self.robot.frame_pose(base_pose, q, TRAY_FRAME)
            z = np.asarray(R)[:, 2]
            axis = np.cross(z, [0.0, 0.0, 1.0])
            s = float(np.linalg.norm(axis))
            tilt = math.atan2(s, float(z[2]))
            if tilt < LEVEL_TOL or s < 1e-12:
                return out
            omega = axis / s * min(LEVEL_GAIN * tilt, LEVEL_RATE_MAX)
            J = self.robot.whole_body_jacobian(base_pose, q, TRAY_FRAME)[:, nb:]
            twist = np.concatenate([np.zeros(3), omega])
            dq = damped_least_squares(J, twist, LEVEL_DAMPING)
        except (ValueError, np.linalg.LinAlgError):
            return out
        if not np.all(np.isfinite(dq)):
            return out
        vmax = np.asarray(self.config.limits.velocity, dtype=float)[nb:]
        scale = float(np.max(np.abs(dq) / vmax))
        out[nb:] = dq / max(1.0, scale)
        return out

    def braking_rates(
        self, base_pose: np.ndarray, q: np.ndarray, nu: np.ndarray,
        remaining: np.ndarray | None = None,
    ) -> np.ndarray:
        """Per-axis braking accelerations (8): every axis stops at the same time ``T``.

        Braking every generalized velocity in proportion decelerates the tray along its own
        velocity, at ``|v_tray| / T``; ``T`` is the least time for which that stays within the
        payload's budget and each axis within its acceleration limit. ``remaining`` is the velocity
        each axis still has to lose (default ``nu``; with levelling, ``nu`` minus the levelling
        velocity, which does not move the tray's origin).
        """
        e = np.abs(nu if remaining is None else remaining)
        try:
            J = self.robot.whole_body_jacobian(base_pose, q, TRAY_FRAME)[:3]
            tray_speed = float(np.linalg.norm(J @ nu))
            budget = self.tray_acceleration_budget(base_pose, q)
        except (ValueError, np.linalg.LinAlgError):
            tray_speed, budget = 0.0, 0.2
        T = max(tray_speed / budget, float(np.max(e / self.acc_limit)), 1e-3)
        # a floor keeps the last millimetres per second from decaying exponentially
        return np.maximum(e / T, MIN_RATE_FRACTION * self.acc_limit)

    def jerk(
        self, nu: np.ndarray, acc: np.ndarray, dt: float, rates: np.ndarray
    ) -> np.ndarray:
        """Jerk (8) of the braking servo for one control period ``dt`` (s); ``nu`` is the
        velocity still to remove (the velocity minus its target)."""
        J = self.jerk_limit
        # where the speed will be once the current acceleration has been ramped out
        nu_ahead = nu + acc * np.abs(acc) / (2 * J)
        target = -np.sign(nu_ahead) * np.minimum(rates, np.sqrt(2 * J * np.abs(nu_ahead)))
        # what one period can finish: aim straight at rest (no chattering about zero)
        small = (np.abs(nu) <= np.abs(acc) * dt + 0.5 * J * dt * dt) & (np.abs(acc) <= J * dt)
        target = np.where(small, -nu / max(dt, 1e-6), target)
        target = np.clip(target, -self.acc_limit, self.acc_limit)
        return np.clip((target - acc) / dt, -J, J)

    def step(
        self,
        base_pose: np.ndarray,
        q: np.ndarray,
        nu: np.ndarray,
        acc: np.ndarray,
        dt: float,
        level: bool = False,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Brake for one period.

        Args:
            base_pose: base pose (x, y, yaw), m, m, rad.
            q: arm joint angles, rad.
            nu: current commanded generalized velocity (8).
            acc: its current acceleration (8).
            dt: control period, s.
            level: level the tray while braking (:meth:`leveling_velocity`); the arm's rates
                may then change sign.

        Returns:
            ``(nu_next, acc_next, jerk)``: the velocity to command, the new acceleration and the
            jerk applied (all finite).
        """
        nu = np.where(np.isfinite(nu), nu, 0.0)
        acc = np.where(np.isfinite(acc), acc, 0.0)
        base_pose, q = np.asarray(base_pose, float), np.asarray(q, float)
        target = (self.leveling_velocity(base_pose, q) if level
                  else np.zeros(self.robot.n_base_inputs + self.robot.n_arm))
        e = nu - target
        rates = self.braking_rates(base_pose, q, nu, e)
        if level:  # the levelling itself is not held back by a slow translational stop
            rates = np.where(target != 0.0, np.maximum(rates, LEVEL_ACC), rates)
        j = self.jerk(e, acc, dt, rates)
        acc_next = acc + j * dt
        nu_next = nu + acc * dt + 0.5 * j * dt * dt
        # deadband: what is left is below one period's jerk, so land on the target exactly
        J = self.jerk_limit
        land = (np.abs(e) <= 0.25 * J * dt * dt) & (np.abs(acc) <= 0.25 * J * dt)
        j = np.where(land, -acc / dt, j)
        acc_next = np.where(land, 0.0, acc_next)
        nu_next = np.where(land, target, nu_next)
        return nu_next, acc_next, j

    @staticmethod
    def at_rest(nu: np.ndarray, tol: float = 1e-4) -> bool:
        """Whether the velocity is (practically) zero."""
        return bool(np.all(np.abs(nu) < tol))
