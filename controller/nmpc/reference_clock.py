"""The reference clock: the guidance's reference in time (seed section 2.2).

Given the planned base path and the arm's turn of the tray along it
(:mod:`controller.nmpc.placement`), the reference handed to the MPC at each node is the tray
where the nominal posture would carry it along that path (the arm's offset at the goal, its
height and a lateral offset, blending in from rest to rest along a raised cosine of the path's
time: :meth:`ReferenceClock.blend`), the path's base pose and its base speed and yaw rate
(:meth:`ReferenceClock.base_velocities`), and a phase per node (0 while transporting, rising over
the path's last ``settle_time`` to 1 at its end, by the reference clock alone; for a direct goal,
by the tray's distance to it) that blends the cost weights, and how far each node's reference
has arrived (:meth:`ReferenceClock.arrival`, where the arrival weights act). The clock slows
down when the tray lags behind the reference (:meth:`ReferenceClock.advance`), so the MPC is
never asked to chase a point running away. Units: m, rad, s; world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sloshless.controller.angles import wrap_angles
from sloshless.controller.base_motion import BaseMotion
from sloshless.controller.interface import Goal
from sloshless.controller.nmpc.arm_turn import TurnPostures
from sloshless.controller.nmpc.base_path import BasePath
from sloshless.controller.nmpc.config import GuidanceConfig
from sloshless.controller.nmpc.smooth_path import SmoothPath

#: How far ahead (s) the reference looks to tell a tray ahead of it from one lagging behind.
AHEAD_S = 0.25
#: Half-width of the central differences of the path's velocity, s.
VELOCITY_STEP_S = 0.005


@dataclass(frozen=True)
class Reference:
    """The reference of one shooting node.

    Attributes:
        p_world_tray: tray origin, m (world).
        yaw: tray heading about world z, rad (tray level).
        base_pose: base pose, m, m, rad.
        phase: 0 transporting ... 1 at the goal.
    """

    p_world_tray: np.ndarray
    yaw: float
    base_pose: np.ndarray
    phase: float



class HorizonReferences(NamedTuple):
    """Everything the NMPC's stage parameters take from the reference at its nodes
    (:meth:`ReferenceClock.horizon_references`), ``n`` nodes.

    Attributes:
        p_world_tray: tray origins ``(n, 3)``, m (world).
        yaw: tray headings ``(n,)``, rad.
        base_pose: base poses ``(n, 3)``, m, m, rad.
        phase: ``(n,)``, 0 transporting ... 1 at the goal.
        posture: nominal postures ``(n, n_arm)``, rad (:meth:`ReferenceClock.posture`).
        base_velocities: the base's velocity inputs ``(n, n_base)``, m/s, rad/s
            (:meth:`ReferenceClock.base_velocities`).
        arrival: ``(n,)`` in [0, 1] (:meth:`ReferenceClock.arrival`).
    """

    p_world_tray: np.ndarray
    yaw: np.ndarray
    base_pose: np.ndarray
    phase: np.ndarray
    posture: np.ndarray
    base_velocities: np.ndarray
    arrival: np.ndarray


class ReferenceClock:
    """The moving reference along one goal's planned path, and its clock.

    Args:
        config: guidance settings (``lag_start``, ``lag_stop``, ``settle_time``,
            ``arrive_time``, ``near_goal``, ``far_goal``).
        base: how the base moves (its velocity inputs, :mod:`controller.base_motion`).
        goal: the tray goal.
        path: the base path to the placement.
        placement: the base pose at the path's end (m, m, rad).
        start_tray: the tray position when the goal was set, m.
        arm_offset: what the arm adds to the nominal posture's tray at the path's end, m.
        postures: the family of postures the arm turns the tray with.
        arm_yaw_start: how far the arm turns the tray from the nominal posture's at the
            start, rad.
        arm_yaw: the same at the path's end, rad.
        direct: a goal within reach without a base path: the reference is the goal itself.
        goal_posture: a direct goal's posture reference, the arm holding the tray level on it
            (rad; a fixed base's, :attr:`PlacementPlan.goal_posture`); None: the start's
            posture of :attr:`postures`.
    """

    def __init__(
        self,
        config: GuidanceConfig,
        base: BaseMotion,
        goal: Goal,
        path: BasePath | SmoothPath,
        placement: np.ndarray,
        start_tray: np.ndarray,
        arm_offset: np.ndarray,
        postures: TurnPostures,
        arm_yaw_start: float = 0.0,
        arm_yaw: float = 0.0,
        direct: bool = False,
        goal_posture: np.ndarray | None = None,
    ) -> None:
        self.config = config
        self.base = base
        self.goal = goal
        self.goal_position = np.asarray(goal.position, dtype=float)
        self.path = path
        self.placement = placement
        self.start_tray = np.asarray(start_tray, dtype=float)
        self.arm_offset = arm_offset
        self.postures = postures
        self.arm_yaw_start = arm_yaw_start
        self.arm_yaw = arm_yaw
        self.direct = direct
        self._direct_posture = (postures.q(arm_yaw_start)[0] if goal_posture is None
                                else np.asarray(goal_posture, float))
        self.tau = 0.0  # the reference clock, s
        self._t_last: float | None = None
        #: ``(tau, tray reference at tau)`` of the last :meth:`horizon_references` (its first
        #: node is now): what the next :meth:`advance` compares the tray with
        self._now: tuple[float, np.ndarray] | None = None
        self.goal_distance = float(np.linalg.norm(self.start_tray - self.goal_position))

    def posture(self, offsets: np.ndarray) -> np.ndarray:
        """The nominal posture ``(n, n_arm)`` of the nodes ``offsets`` (s) after the current
        reference time: the posture of :attr:`postures` turning the tray from
        :attr:`arm_yaw_start` to :attr:`arm_yaw` as far as the path has blended it in
        (:meth:`blend`; a direct goal keeps the start's, or its ``goal_posture``), rad."""
        offsets = np.asarray(offsets, float)
        if self.direct:
            return np.tile(self._direct_posture, (offsets.size, 1))
        return self.postures.q(self._turn(self.blend(self.tau + offsets)))

    def horizon_references(self, offsets: np.ndarray) -> HorizonReferences:
        """The references of the nodes ``offsets`` (s, ``NmpcConfig.node_times_s``, 0 first)
        after the current reference time, all that the NMPC's stage parameters take: the same
        numbers as :meth:`horizon_arrays`, :meth:`posture`, :meth:`base_velocities` and
        :meth:`arrival`, computed together (the path sampled once, the arm's turn blended
        once)."""
        offsets = np.asarray(offsets, float)
        taus = self.tau + offsets
        if self.direct:
            p, yaw, base, phase = self._references(taus)
            out = HorizonReferences(p, yaw, base, phase, self.posture(offsets),
                                    np.zeros((offsets.size, self.base.n)),
                                    self.arrival(offsets))
        else:
            T, h, n = self.path.duration, VELOCITY_STEP_S, taus.size
            t_ahead, t_behind = np.minimum(taus + h, T), np.clip(taus - h, 0.0, T)
            poses = self.path.sample_many(
                np.concatenate([taus, t_ahead, t_behind, np.clip(taus, 0.0, T)]))
            base, ahead, behind, mid = poses[:n], poses[n:2 * n], poses[2 * n:3 * n], poses[3 * n:]
            progress = self.blend(taus)
            turn = self._turn(progress)
            p, yaw, base, phase = self._references(taus, base, progress, turn)
            out = HorizonReferences(
                p, yaw, base, phase, self.postures.q(turn),
                self._velocities(taus, t_ahead, t_behind, ahead, behind, mid),
                np.clip(1.0 - (T - taus) / self.config.arrive_time, 0.0, 1.0))
        if offsets.size and offsets[0] == 0.0:
            self._now = (self.tau, p[0].copy())
        return out

    def _turn(self, progress: np.ndarray) -> np.ndarray:
        """The arm's turn of the tray (rad) where the path has blended in ``progress`` of it
        (:meth:`blend`): from :attr:`arm_yaw_start` to :attr:`arm_yaw`."""
        s0 = self.arm_yaw_start
        return s0 + (self.arm_yaw - s0) * progress

    @property
    def duration(self) -> float:
        """Duration of the base path, s (0 for a direct goal)."""
        return 0.0 if self.direct else self.path.duration

    def advance(self, t: float, p_world_tray: np.ndarray) -> None:
        """Move the reference clock to time ``t`` (s), slower while the tray lags behind."""
        if self._t_last is None:
            self._t_last = t
        dt = max(0.0, t - self._t_last)
        self._t_last = t
        self.goal_distance = float(np.linalg.norm(np.asarray(p_world_tray) - self.goal_position))
        p = np.asarray(p_world_tray)
        now = self._now
        ref = now[1] if now is not None and now[0] == self.tau else self.at(self.tau).p_world_tray
        err = float(np.linalg.norm(p - ref))
        c = self.config
        rate = float(np.clip((c.lag_stop - err) / (c.lag_stop - c.lag_start), 0.0, 1.0))
        # a tray *ahead* of the reference (it hurried past a moving obstacle) never stops it
        if rate < 1.0 and np.linalg.norm(p - self.at(self.tau + AHEAD_S).p_world_tray) < err:
            rate = 1.0
        self.tau = min(self.tau + rate * dt, self.duration)

    def _distance_phase(self) -> float:
        """1 once the tray is within ``near_goal`` of the goal, 0 beyond ``far_goal``."""
        c = self.config
        return float(np.clip((c.far_goal - self.goal_distance) / (c.far_goal - c.near_goal), 0, 1))

    def at(self, tau: float) -> Reference:
        """The reference at reference-clock time ``tau`` (s)."""
        p, yaw, base, phase = self._references(np.array([tau], float))
        return Reference(p[0], float(yaw[0]), base[0], float(phase[0]))

    def horizon(self, offsets: np.ndarray) -> list[Reference]:
        """References of the nodes ``offsets`` (s) after the current reference time."""
        p, yaw, base, phase = self.horizon_arrays(offsets)
        return [Reference(p[i], float(yaw[i]), base[i], float(phase[i]))
                for i in range(len(yaw))]

    def horizon_arrays(
        self, offsets: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The references of the nodes ``offsets`` (s, ``NmpcConfig.node_times_s``) after the
        current reference time as arrays ``(p_world_tray (n, 3), yaw (n,), base_pose (n, 3),
        phase (n,))`` (the same numbers as :meth:`horizon`)."""
        return self._references(self.tau + np.asarray(offsets, float))

    def base_velocities(self, offsets: np.ndarray) -> np.ndarray:
        """The base path's velocity inputs ``(n, base.n)`` (forward speed and yaw rate of a
        diff-drive base; m/s, rad/s) at the nodes ``offsets`` (s) after the current reference
        time (central differences of the path over :data:`VELOCITY_STEP_S`; zero for a direct
        goal and once the path has ended)."""
        offsets = np.asarray(offsets, float)
        if self.direct:
            return np.zeros((offsets.size, self.base.n))
        taus = self.tau + offsets
        h = VELOCITY_STEP_S
        T = self.path.duration
        t_ahead, t_behind = np.minimum(taus + h, T), np.clip(taus - h, 0.0, T)
        # one call for the three samples (the path is sampled point by point)
        ahead, behind, mid = np.split(
            self.path.sample_many(np.concatenate([t_ahead, t_behind, np.clip(taus, 0.0, T)])), 3)
        return self._velocities(taus, t_ahead, t_behind, ahead, behind, mid)

    def _velocities(self, taus: np.ndarray, t_ahead: np.ndarray, t_behind: np.ndarray,
                    ahead: np.ndarray, behind: np.ndarray, mid: np.ndarray) -> np.ndarray:
        """:meth:`base_velocities` at the clock times ``taus`` (s) from the path's poses
        ``ahead``, ``behind`` and ``mid`` (``(n, 3)``) at ``t_ahead``, ``t_behind`` and ``taus``
        (clamped to the path)."""
        span = np.maximum(t_ahead - t_behind, 1e-12)
        dx, dy = ahead[:, 0] - behind[:, 0], ahead[:, 1] - behind[:, 1]
        w = wrap_angles(ahead[:, 2] - behind[:, 2])
        out = self.base.inputs_of_rate(mid[:, 2], dx / span, dy / span, w / span)
        out[taus >= self.path.duration] = 0.0
        return out

    def arrival(self, offsets: np.ndarray) -> np.ndarray:
        """How far the reference has arrived at the nodes ``offsets`` (s) after the current
        reference time, in [0, 1]: for a base path 0 until ``arrive_time`` before its end,
        rising linearly to 1 at the end; for a direct goal the distance phase (1 within
        ``near_goal``). The arrival weights act there
        (:func:`controller.nmpc.costs.horizon_params`).
        """
        offsets = np.asarray(offsets, float)
        if self.direct:
            return np.full(offsets.size, self._distance_phase())
        T = self.path.duration
        return np.clip(1.0 - (T - (self.tau + offsets)) / self.config.arrive_time, 0.0, 1.0)

    def blend(self, taus: np.ndarray) -> np.ndarray:
        """How much of the arm's offset (height, lateral, :attr:`arm_offset`) the reference has
        taken up at reference-clock times ``taus`` (s): 0 at the start, 1 at the path's end,
        rising along a raised cosine so that the tray's reference starts and ends that motion
        at rest."""
        T = self.path.duration
        if T <= 0:
            return np.ones(np.shape(taus))
        x = np.clip(np.asarray(taus, float) / T, 0.0, 1.0)
        return 0.5 * (1.0 - np.cos(math.pi * x))

    def _references(
        self, taus: np.ndarray, base: np.ndarray | None = None,
        progress: np.ndarray | None = None, turn: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The references at reference-clock times ``taus`` (s), as :meth:`horizon_arrays`
        (``base``, ``progress``, ``turn``: the path's poses, :meth:`blend` and the arm's turn at
        ``taus`` where the caller has them)."""
        n = taus.size
        if self.direct:
            return (
                np.tile(self.goal_position, (n, 1)),
                np.full(n, self.goal.yaw),
                np.tile(self.placement, (n, 1)),
                np.full(n, self._distance_phase()),
            )
        T = self.path.duration
        if base is None:
            base = self.path.sample_many(taus)
        c, s = np.cos(base[:, 2]), np.sin(base[:, 2])
        if progress is None:
            progress = self.blend(taus)
        p_b, yaw_bt = self.postures.tray(self._turn(progress) if turn is None else turn)
        px, py = p_b[:, 0], p_b[:, 1]
        z = (1 - progress) * self.start_tray[2] + progress * self.goal_position[2]
        p = np.column_stack([
            base[:, 0] + c * px - s * py + progress * self.arm_offset[0],
            base[:, 1] + s * px + c * py + progress * self.arm_offset[1],
            z,
        ])
        done = taus >= T
        p[done] = self.goal_position
        phase = np.clip(1.0 - (T - taus) / self.config.settle_time, 0.0, 1.0)
        return p, base[:, 2] + yaw_bt, base, phase
