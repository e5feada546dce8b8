"""Guidance: a moving reference for goals beyond the horizon (seed section 2.2).

The seed's task has two parts: first bring the base to a placement from which the goal is within
the arm's comfortable reach, then stabilise the tray pose. The placement puts the tray, held in
the nominal arm posture, exactly on the goal (position in the plane and heading), or in a
posture of the arm turning the tray where that makes the base path quicker (the arm takes up part
of the goal's heading change and the base turns less: the shoulder alone or the whole arm,
:mod:`controller.nmpc.arm_turn`, ``GuidanceConfig.shoulder_turn`` and ``arm_turn``; the
reference's tray, heading and nominal posture follow the turn as it blends in); when the goal
lies nearly on the base's current heading line, the base stays on that line and the arm takes up
the small lateral offset (``lateral_reach``), so the base need not turn twice for a few
centimetres. A nonholonomic path takes the base there: turn towards the placement, drive
straight, turn to the final heading; each segment has a trapezoidal speed profile whose ramps
keep speed and acceleration continuous: jerk-limited (the time-optimal ramp within the guidance's
speed, acceleration and jerk; ``GuidanceConfig.jerk``, ``turn_jerk``) or raised-cosine ramps.
The segments overlap by ``GuidanceConfig.overlap`` (the drive starts while the first turn ends,
the last turn starts while the drive ends), so the corners become arcs; the position is
integrated along the path's heading, so the reference stays a unicycle's.
Around static obstacles the base path is one smooth path through the detour's corners
(:mod:`controller.nmpc.smooth_path`), driven without stopping; a static obstacle that later comes
to lie across the rest of it makes the loop re-plan (:meth:`Guidance.blocked`).

The reference handed to the MPC is the tray where the nominal posture would carry it along that
path (the arm's offset at the goal, its height and a lateral offset, blending in from rest to rest
along a raised cosine of the path's time: :meth:`Guidance.blend`), the path's base pose and its
base speed and yaw rate (:meth:`Guidance.base_velocities`), and a phase per
node (0 while transporting, rising over the path's last ``settle_time`` to 1 at its end, by the
reference clock alone; for a direct goal, by the tray's distance to it) that blends the cost
weights, and how far each node's reference has arrived (:meth:`Guidance.arrival`, where the
arrival weights act): the level-tray error is weighted lightly while transporting (so the
tray may tilt into the acceleration when the cup and water constraints ask for it) and
heavily at the goal. The MPC still moves base and arm together, under its own limits and the
cup and water constraints; the reference's clock slows down when the tray lags behind it, so the
MPC is never asked to chase a point running away.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from controller.angles import wrap_angle, yaw_of
from controller.interface import Goal
from controller.kinematics import TRAY_FRAME, RobotModel
from controller.nmpc.arm_turn import ShoulderCircle, TurnPostures, turn_postures
from controller.nmpc.config import GuidanceConfig, LimitsConfig, ObstacleAvoidanceConfig
from controller.nmpc.detour import detour, inflated_discs, points_clear
from controller.nmpc.smooth_path import MOVING_MPS, SmoothPath
from controller.obstacles import Obstacle
from controller.robot_spheres import robot_spheres, sphere_centres


@dataclass(frozen=True)
class SmoothRamp:
    """Distance ``d`` covered with a trapezoidal speed profile whose ramps keep speed and
    acceleration continuous: raised-cosine ramps, or (``jerk_time`` > 0) jerk-limited ramps
    (jerk ``+j`` for ``jerk_time``, constant acceleration, jerk ``-j`` for ``jerk_time``: the
    time-optimal ramp of a triple integrator under speed, acceleration and jerk bounds).

    Attributes:
        distance: signed distance (m or rad).
        cruise: cruise speed (>0), units/s.
        ramp: duration of each ramp, s.
        duration: total duration, s.
        jerk_time: duration of each jerk phase of a jerk-limited ramp, s (0: raised cosine).
    """

    distance: float
    cruise: float
    ramp: float
    duration: float
    jerk_time: float = 0.0

    @classmethod
    def plan(cls, distance: float, speed: float, accel: float,
             jerk: float | None = None) -> SmoothRamp:
        """The fastest such profile with peak speed ``speed`` and peak acceleration ``accel``;
        with ``jerk`` (units/s^3) the jerk-limited one, else raised-cosine ramps."""
        d = abs(distance)
        if d < 1e-9:
            return cls(distance, speed, 0.0, 0.0)
        if jerk is None:
            # ramp of duration T_a reaching v_c: peak accel = pi v_c / (2 T_a), covers v_c T_a/2
            v_c = min(speed, math.sqrt(2.0 * accel * d / math.pi))
            T_a = math.pi * v_c / (2.0 * accel)
            T_j = 0.0
        else:
            # a ramp to v_c covers v_c T_a / 2 (its speed is point-symmetric about its middle);
            # the largest v_c <= speed whose two ramps fit in d
            v_c = min(speed, (0.5 * d * math.sqrt(jerk)) ** (2.0 / 3.0))  # accel never peaks
            if v_c > accel**2 / jerk:  # the ramp reaches accel: T_a = v_c / accel + accel / jerk
                k = accel / jerk
                v_c = min(speed, 0.5 * accel * (-k + math.sqrt(k * k + 4.0 * d / accel)))
            T_j = min(accel / jerk, math.sqrt(v_c / jerk))
            T_a = v_c / (jerk * T_j) + T_j
        cruise_time = (d - v_c * T_a) / v_c
        return cls(distance, v_c, T_a, 2 * T_a + max(cruise_time, 0.0), T_j)

    def _ramp(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance and speed ``tau`` (s, 0..ramp) into the ramp up, unsigned."""
        v_c, T_a, T_j = self.cruise, self.ramp, self.jerk_time
        if T_j <= 0.0:  # raised cosine: v_c (1 - cos(pi tau / T_a)) / 2 and its integral
            return (v_c / 2 * (tau - T_a / math.pi * np.sin(math.pi * tau / T_a)),
                    v_c / 2 * (1 - np.cos(math.pi * tau / T_a)))
        j = v_c / (T_j * (T_a - T_j))  # the jerk; accel j T_j between the jerk phases

        def up(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # tau <= T_a / 2
            u1 = np.minimum(u, T_j)
            u2 = np.maximum(u - T_j, 0.0)
            v1 = j * u1**2 / 2
            s1 = j * u1**3 / 6
            a = j * T_j
            return s1 + v1 * u2 + a * u2**2 / 2, v1 + a * u2

        first = tau <= T_a / 2
        s_up, v_up = up(np.where(first, tau, 0.0))
        s_mirror, v_mirror = up(np.where(first, 0.0, T_a - tau))  # v(T_a - u) = v_c - v(u)
        s = np.where(first, s_up, v_c * T_a / 2 - v_c * (T_a - tau) + s_mirror)
        return s, np.where(first, v_up, v_c - v_mirror)

    def sample(self, t: float) -> tuple[float, float]:
        """``(s, ds/dt)`` at time ``t`` (clamped to the profile), signed like ``distance``."""
        sign = 1.0 if self.distance >= 0 else -1.0
        if self.duration <= 0.0:
            return self.distance, 0.0
        t = min(max(t, 0.0), self.duration)
        d, v_c, T_a, T = abs(self.distance), self.cruise, self.ramp, self.duration
        if t < T_a:
            s, v = self._ramp(np.array(t))
        elif t <= T - T_a:
            s, v = v_c * T_a / 2 + v_c * (t - T_a), v_c
        else:
            s, v = self._ramp(np.array(T - t))
            s = d - s
        return sign * float(s), sign * float(v)

    def sample_many(self, t: np.ndarray) -> np.ndarray:
        """``s`` at each time of ``t`` (the first output of :meth:`sample`, vectorised)."""
        t = np.asarray(t, dtype=float)
        if self.duration <= 0.0:
            return np.full(t.shape, self.distance)
        sign = 1.0 if self.distance >= 0 else -1.0
        d, v_c, T_a, T = abs(self.distance), self.cruise, self.ramp, self.duration
        t = np.clip(t, 0.0, T)
        tr = T - t
        ramp, _ = self._ramp(np.clip(np.where(t < T_a, t, tr), 0.0, T_a))
        s = np.where(
            t < T_a, ramp, np.where(t <= T - T_a, v_c * T_a / 2 + v_c * (t - T_a), d - ramp)
        )
        return sign * s


#: How far ahead (s) the reference looks to tell a tray ahead of it from one lagging behind.
AHEAD_S = 0.25
#: Time step (s) of the unicycle integration of an overlapped path.
TRACK_STEP = 0.002
#: Time step (s) at which the rest of a path is checked against new static obstacles.
BLOCKED_STEP_S = 0.05
#: Fraction of ``path_margin_m`` a detour's blended corners may cut into.
CORNER_CUT = 0.5
#: A smooth path (lead-in, blended corner, lead-out) replaces turn-drive-turn where it is at
#: least this much quicker, s.
SMOOTH_GAIN_S = 0.05
#: Half-width of the central differences of the path's velocity, s.
VELOCITY_STEP_S = 0.005
#: A base path drives in reverse only where that is at least this much quicker, s (forward is
#: the base's usual direction, and the NMPC tracks it more readily: a reverse path 0.02 s
#: quicker in multi-goal's last goal was left for a forward one half-way through the turn).
REVERSE_GAIN_S = 0.3
#: Re-aims of an overlapped path at its placement (each cuts the miss by about 10x).
TRACK_ITERATIONS = 6
#: Step (rad) of the arm's turns of the tray :meth:`Guidance._turn_arm` compares.
SHOULDER_STEP = 0.2
#: The same round static obstacles (each candidate is a detour plan).
SHOULDER_STEP_OBSTACLES = 0.4
#: A tray turned less than this from the nominal posture's at a goal's start counts as not
#: turned, rad.
START_TURN_MIN = 0.1


@dataclass(frozen=True)
class BasePath:
    """Turn, drive, turn from ``start`` (x, y, yaw) to ``end``; nonholonomic throughout.

    Without overlap the three segments follow each other: turn in place, drive straight along
    ``heading`` (forward, or in reverse where that is quicker: :meth:`plan`), turn in place.
    With ``GuidanceConfig.overlap`` the drive starts before the first turn ends and the last
    turn before the drive ends: the heading still turns while the base drives, so those
    stretches are arcs. The position is then the unicycle's, integrated along
    the path's own heading (``track``), and the straight segment is re-aimed until the path ends
    on the placement (within 1e-6 m).

    Attributes:
        start: initial base pose, m, m, rad.
        end: final base pose (the placement).
        heading: the base's heading along the straight segment, rad (it drives in reverse
            where the drive's distance is negative).
        segments: the three profiles (turn, drive, turn).
        starts: when each segment starts, s.
        track: ``(t, x, y)`` of the integrated position where segments overlap, else ``None``.
    """

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    heading: float
    segments: tuple[SmoothRamp, SmoothRamp, SmoothRamp]
    starts: tuple[float, float, float] = (0.0, 0.0, 0.0)
    track: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @classmethod
    def plan(cls, start: np.ndarray, end: np.ndarray, cfg: GuidanceConfig,
             speed: float = 0.0) -> BasePath:
        """The path between two base poses: driving forward or, where ``cfg.reverse`` allows
        and it is :data:`REVERSE_GAIN_S` quicker, in reverse (a goal behind the base whose
        placement faces away from the way there: two turns of nearly half a revolution each
        become two small ones).
        A base already driving faster than ``MOVING_MPS`` (``speed``, m/s) keeps its
        direction of travel."""
        start, end = np.asarray(start, float), np.asarray(end, float)
        if not cfg.reverse:
            return cls._converged(start, end, cfg, 1.0)
        if abs(speed) > MOVING_MPS:
            return cls._converged(start, end, cfg, math.copysign(1.0, speed))
        forward = cls._converged(start, end, cfg, 1.0)
        reverse = cls._converged(start, end, cfg, -1.0)
        return reverse if reverse.duration <= forward.duration - REVERSE_GAIN_S else forward

    @classmethod
    def _converged(cls, start: np.ndarray, end: np.ndarray, cfg: GuidanceConfig,
                   direction: float) -> BasePath:
        aim = end[:2].copy()
        path = cls._aimed(start, end, aim, cfg, direction)
        for _ in range(TRACK_ITERATIONS):
            if path.track is None:
                break
            miss = end[:2] - path.sample(path.duration)[:2]
            if np.hypot(*miss) < 1e-6:
                break
            aim = aim + miss
            path = cls._aimed(start, end, aim, cfg, direction)
        return path

    @classmethod
    def estimate(cls, start: np.ndarray, end: np.ndarray, cfg: GuidanceConfig) -> float:
        """The duration (s) of :meth:`plan`'s path from ``start`` to ``end`` as planned without
        re-aiming it (the straight segment aimed at ``end`` itself): cheap (no integration),
        within a few hundredths of a second of the real one, for comparing placements."""
        start, end = np.asarray(start, float), np.asarray(end, float)
        forward = cls._timing(start, end, end[:2], cfg, 1.0)[3]
        if not cfg.reverse:
            return forward
        return min(forward, cls._timing(start, end, end[:2], cfg, -1.0)[3] + REVERSE_GAIN_S)

    @staticmethod
    def _timing(start: np.ndarray, end: np.ndarray, aim: np.ndarray, cfg: GuidanceConfig,
                direction: float) -> tuple[float, tuple[SmoothRamp, SmoothRamp, SmoothRamp],
                                           tuple[float, float, float], float]:
        """``(heading, (turn, drive, turn), starts, duration)`` of the path whose straight
        segment heads for ``aim`` (as :meth:`_aimed`)."""
        dx, dy = aim[0] - start[0], aim[1] - start[1]
        dist = math.hypot(dx, dy)
        if dist > 1e-6:
            heading = math.atan2(dy, dx) if direction > 0 else math.atan2(-dy, -dx)
        else:
            heading = float(start[2])
        rate, acc, jerk = cfg.turn_rate, cfg.turn_acceleration, cfg.turn_jerk
        turn1 = SmoothRamp.plan(wrap_angle(heading - start[2]), rate, acc, jerk)
        drive = SmoothRamp.plan(direction * dist, cfg.speed, cfg.acceleration, cfg.jerk)
        turn2 = SmoothRamp.plan(wrap_angle(end[2] - heading), rate, acc, jerk)
        f = cfg.overlap_fraction
        o1 = min(cfg.overlap, f * min(turn1.duration, drive.duration))
        o2 = min(cfg.overlap, f * min(turn2.duration, drive.duration))
        t_drive = turn1.duration - o1
        starts = (0.0, t_drive, max(t_drive, t_drive + drive.duration - o2))
        return heading, (turn1, drive, turn2), starts, starts[2] + turn2.duration

    @classmethod
    def _aimed(cls, start: np.ndarray, end: np.ndarray, aim: np.ndarray, cfg: GuidanceConfig,
               direction: float = 1.0) -> BasePath:
        """The path whose straight segment heads for ``aim`` (x, y), driving forward
        (``direction`` 1) or in reverse (-1: the base faces away from ``aim``), and ends at
        ``end``'s yaw."""
        heading, (turn1, drive, turn2), starts, _ = cls._timing(start, end, aim, cfg, direction)
        o1 = starts[0] + turn1.duration - starts[1]
        o2 = starts[1] + drive.duration - starts[2]
        path = cls(tuple(start), tuple(end), heading, (turn1, drive, turn2), starts)
        if o1 <= 0.0 and o2 <= 0.0:
            return path
        # integrate the unicycle: each step moves ds along the heading at the step's midpoint
        t = np.arange(0.0, path.duration + TRACK_STEP, TRACK_STEP)
        ds = np.diff(drive.sample_many(t - starts[1]))
        yaw_mid = path._yaw(0.5 * (t[:-1] + t[1:]))
        x = start[0] + np.concatenate([[0.0], np.cumsum(ds * np.cos(yaw_mid))])
        y = start[1] + np.concatenate([[0.0], np.cumsum(ds * np.sin(yaw_mid))])
        return cls(tuple(start), tuple(end), heading, (turn1, drive, turn2), starts, (t, x, y))

    @property
    def duration(self) -> float:
        """Total time, s."""
        return self.starts[2] + self.segments[2].duration

    def _yaw(self, t: np.ndarray) -> np.ndarray:
        turn1, _, turn2 = self.segments
        return (self.start[2] + turn1.sample_many(np.asarray(t) - self.starts[0])
                + turn2.sample_many(np.asarray(t) - self.starts[2]))

    def sample(self, t: float) -> np.ndarray:
        """Base pose ``(x, y, yaw)`` at time ``t`` (s, clamped to the path)."""
        return self.sample_many(np.array([t]))[0]

    def sample_many(self, t: np.ndarray) -> np.ndarray:
        """Base poses ``(len(t), 3)`` at the times ``t`` (s, clamped to the path)."""
        t = np.asarray(t, dtype=float)
        yaw = self._yaw(t)
        if self.track is not None:
            tt, xx, yy = self.track
            return np.column_stack([np.interp(t, tt, xx), np.interp(t, tt, yy), yaw])
        s = self.segments[1].sample_many(t - self.starts[1])
        x0, y0, _ = self.start
        return np.column_stack(
            [x0 + s * math.cos(self.heading), y0 + s * math.sin(self.heading), yaw]
        )


def plan_base_path(start: np.ndarray, end: np.ndarray, cfg: GuidanceConfig,
                   discs: list[tuple[float, float, float]] | None = None, lever_m: float = 0.0,
                   slack_m: float = 0.0, speed: float = 0.0) -> BasePath | SmoothPath:
    """The base path from ``start`` to ``end`` (poses, m, m, rad): where the line between them
    is clear of the ``discs``, turn, drive, turn, or the smooth path (leaving along the start's
    heading, one blended corner, arriving along the end's) where that is at least
    :data:`SMOOTH_GAIN_S` quicker; else one smooth path round them without stopping
    (:mod:`controller.nmpc.smooth_path`; ``lever_m``, the tray's distance from the
    base's centre, m, counts in its lateral acceleration; its corners may cut ``slack_m`` m into
    the discs; it starts at the base's forward ``speed``, m/s). Where no detour exists the
    plain path is planned and the NMPC is left to keep clear on its own."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    if discs and detour(start[:2], end[:2], discs):
        path = SmoothPath.plan(start, end, discs, cfg, lever_m, slack_m, speed)
        if path is not None:
            return path
    plain = BasePath.plan(start, end, cfg, speed)
    smooth = SmoothPath.plan(start, end, discs or [], cfg, lever_m, slack_m, speed)
    if smooth is not None and smooth.duration < plain.duration - SMOOTH_GAIN_S:
        return smooth
    return plain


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


class Guidance:
    """The moving reference towards one goal.

    Args:
        robot: kinematics.
        goal: the tray goal.
        base_pose: the base pose when the goal was set.
        p_world_tray: the tray position when the goal was set, m.
        q_nominal: the arm posture the placement assumes, rad.
        config: guidance settings.
        obstacles: static obstacles the base path goes around (m, world).
        obstacle_config: their inflation (``path_margin_m``).
        base_speed: the base's forward speed when the goal was set, m/s (a detour re-planned
            while driving starts at it).
        postures: the families of postures that may turn the tray
            (:func:`controller.nmpc.arm_turn.turn_postures`); None: those of ``config``, the
            tray's workspace the default :class:`LimitsConfig`'s.
        q_start: the arm's posture when the goal was set, rad: where it turns the tray (the
            last goal left it turned), the turn goes on from there, in the family whose
            posture is nearest (:meth:`_start_turn`); None: from the nominal posture.
    """

    def __init__(
        self,
        robot: RobotModel,
        goal: Goal,
        base_pose: np.ndarray,
        p_world_tray: np.ndarray,
        q_nominal: np.ndarray,
        config: GuidanceConfig,
        obstacles: list[Obstacle] | tuple[Obstacle, ...] = (),
        obstacle_config: ObstacleAvoidanceConfig | None = None,
        base_speed: float = 0.0,
        postures: Sequence[TurnPostures] | None = None,
        q_start: np.ndarray | None = None,
    ) -> None:
        self.goal = goal
        self.config = config
        self.q_nominal = np.asarray(q_nominal, dtype=float)
        if postures is None:
            limits = LimitsConfig()
            postures = turn_postures(robot, self.q_nominal, config.shoulder_turn,
                                     config.shoulder_rate, config.arm_turn, config.arm_turn_rate,
                                     (limits.workspace_lower, limits.workspace_upper))
        self.families = tuple(postures)
        #: the family of postures the arm turns the tray with (the nominal posture at 0)
        self.postures: TurnPostures = ShoulderCircle.fit(robot, self.q_nominal, 0.0, 0.0)
        self.p_base_tray_nominal, self.yaw_base_tray = self.postures.tray(0.0)
        self._robot = robot
        #: how far the arm turns the tray from the nominal posture's at the start, rad
        self.arm_yaw_start = 0.0
        if q_start is not None:
            self.postures, self.arm_yaw_start = self._start_turn(np.asarray(q_start, float))
        #: how far the arm turns the tray from the nominal posture's at the path's end, rad
        self.arm_yaw = self.arm_yaw_start
        self.goal_position = np.asarray(goal.position, dtype=float)
        base_pose = np.asarray(base_pose, dtype=float)
        self.placement = self._on_heading_line(self.placement_for(goal, self.arm_yaw),
                                               base_pose)
        self.start_tray = np.asarray(p_world_tray, dtype=float)
        d = np.hypot(*(self.placement[:2] - base_pose[:2]))
        dyaw = abs(wrap_angle(self.placement[2] - base_pose[2]))
        oc = obstacle_config or ObstacleAvoidanceConfig()
        self._spheres, self._oc = robot_spheres(robot), oc
        self._half_width_nominal = self._half_width(0.0)
        discs = self._keep_clear_of(self.arm_yaw, obstacles)
        slack = CORNER_CUT * oc.path_margin_m
        lever = float(np.hypot(*self.p_base_tray_nominal[:2]))
        self.path = plan_base_path(base_pose, self.placement, config, discs,
                                   lever, slack, base_speed)
        around = bool(discs) and bool(detour(base_pose[:2], self.placement[:2], discs))
        self.direct = d <= config.direct_radius and dyaw <= config.direct_yaw and not around
        if not self.direct:
            self._turn_arm(base_pose, list(obstacles), lever, slack, base_speed)
        # what the arm adds to the posture at the path's end (height, a lateral offset; a smooth
        # path ends a little off the placement, its drift while turning and driving at once)
        end = np.asarray(self.path.end) if isinstance(self.path, SmoothPath) else self.placement
        self.arm_offset = self.goal_position - self._nominal_tray(end, self.arm_yaw)
        self.tau = 0.0  # the reference clock, s
        self._t_last: float | None = None
        self.goal_distance = float(np.linalg.norm(self.start_tray - self.goal_position))

    def _start_turn(self, q: np.ndarray) -> tuple[TurnPostures, float]:
        """The family and turn (rad) the arm in posture ``q`` starts from: the tray's heading
        relative to the base's minus the nominal posture's, in the family (of those whose
        range holds it) whose posture there is nearest ``q`` (largest joint difference; the
        arm may hold the tray higher or to one side as well); the nominal posture (turn 0)
        where the turn is under :data:`START_TURN_MIN` or outside every family's range."""
        _, R = self._robot.frame_pose([0.0, 0.0, 0.0], q, TRAY_FRAME)
        turn = wrap_angle(yaw_of(R) - self.yaw_base_tray)
        near: tuple[float, TurnPostures] | None = None
        if abs(turn) >= START_TURN_MIN:
            for family in self.families:
                if family.holds(turn):
                    err = float(np.max(np.abs(family.q(turn)[0] - q)))
                    if near is None or err < near[0]:
                        near = (err, family)
        return (self.postures, 0.0) if near is None else (near[1], turn)

    def _half_width(self, turn: float, postures: TurnPostures | None = None) -> float:
        """How far the robot reaches to either side of the base's centre line (m) in the
        posture of ``postures`` (default :attr:`postures`) turning the tray by ``turn`` rad (its
        covering spheres)."""
        q = (postures or self.postures).q(turn)[0]
        centres = sphere_centres(self._robot, self._spheres, (0.0, 0.0, 0.0), q)
        return max(abs(c[1]) + sp.radius for sp, c in zip(self._spheres, centres, strict=True))

    def _clearances(self, turn: float, postures: TurnPostures | None = None
                    ) -> tuple[float, float, float]:
        """``(clearance, inflate, blocking)`` (m, as :attr:`clearance`, :attr:`inflate`,
        :attr:`blocking`) for the postures of ``postures`` (default :attr:`postures`) turning
        the tray anywhere between :attr:`arm_yaw_start` and ``turn`` rad (the widest of the two
        ends and the nominal posture)."""
        half_width = self._half_width_nominal
        for s in {turn, self.arm_yaw_start} - {0.0}:
            half_width = max(half_width, self._half_width(s, postures))
        oc = self._oc
        clearance = half_width + oc.margin_m
        return clearance, clearance + oc.path_margin_m, max(clearance - oc.path_margin_m, 0.0)

    def _keep_clear_of(self, turn: float, obstacles: list[Obstacle] | tuple[Obstacle, ...]
                       ) -> list[tuple[float, float, float]] | None:
        """Set the clearances of the base path for the postures turning the tray up to ``turn``
        rad (:attr:`postures`), and the footprints of ``obstacles`` it is planned round;
        returns those (None without obstacles)."""
        #: how far the base must keep from an obstacle's footprint for the NMPC's margin (m);
        #: how far the base path keeps each static one (m); a new static obstacle's footprint
        #: grown by ``blocking`` (m) blocks the path (:meth:`blocked`)
        self.clearance, self.inflate, self.blocking = self._clearances(turn)
        discs = inflated_discs(obstacles, self.inflate) if obstacles else None
        #: the footprints ``(n, 3)`` the base path was planned round (x, y, radius; m)
        self.planned_discs = np.array(discs or [], float).reshape(-1, 3)
        return discs

    def _turn_arm(self, base_pose: np.ndarray, obstacles: list[Obstacle], lever: float,
                  slack: float, base_speed: float) -> None:
        """Let the arm take up part of the goal's heading change where that makes the base path
        quicker: each family of :attr:`families` (the shoulder alone, ``GuidanceConfig.
        shoulder_turn``; the whole arm, ``arm_turn``: :mod:`controller.nmpc.arm_turn`) offers
        turns of the tray in steps of :data:`SHOULDER_STEP`. Without static obstacles the
        paths to the candidate placements are timed (turn-drive-turn estimated by
        :meth:`BasePath.estimate`, the smooth path planned; about 6 ms each on the 2-core VM)
        and the quickest is planned; with them each candidate (steps of
        :data:`SHOULDER_STEP_OBSTACLES`) is planned round them, the discs grown for the turned
        posture's width (about 15 ms each). The quickest whose turn the family's joints make
        over its duration (:meth:`TurnPostures.offers`) is kept where it is
        :data:`SMOOTH_GAIN_S` quicker than the path without it (pillar: the base no longer turns
        50 degrees in place at the end; two-cups: the whole arm turns the tray 0.8 rad)."""
        c = self.config
        step = SHOULDER_STEP_OBSTACLES if obstacles else SHOULDER_STEP
        best: tuple[TurnPostures, float] | None = None
        best_t, path = self.path.duration - SMOOTH_GAIN_S, None
        s0 = self.arm_yaw_start
        # a tray already turned turns on in its family (the path without a change keeps it)
        for family in self.families if s0 == 0.0 else (self.postures,):
            n = int(math.floor(max(-family.lower, family.upper) / step + 1e-9))
            for s in step * np.arange(-n, n + 1):
                if abs(s - s0) < 1e-9 or not family.offers(float(s), best_t, s0):
                    continue  # (a turn its joints do not make within best_t cannot win)
                placement = self.placement_for(self.goal, s, family)
                if obstacles:
                    discs = inflated_discs(obstacles, self._clearances(float(s), family)[1])
                    candidate = plan_base_path(base_pose, placement, c, discs, lever, slack,
                                               base_speed)
                    t = candidate.duration
                else:
                    candidate = None
                    t = BasePath.estimate(base_pose, placement, c)
                    smooth = SmoothPath.plan(base_pose, placement, [], c, lever, slack,
                                             base_speed)
                    if smooth is not None:
                        t = min(t, smooth.duration)
                if t < best_t and family.offers(float(s), t, s0):
                    best, best_t, path = (family, float(s)), t, candidate
        if best is None:
            return
        family, turn = best
        placement = self.placement_for(self.goal, turn, family)
        if path is None:  # the quickest was timed, not planned
            path = plan_base_path(base_pose, placement, c, None, lever, slack, base_speed)
        if (path.duration < self.path.duration - SMOOTH_GAIN_S
                and family.offers(turn, path.duration, s0)):
            self.placement, self.path = placement, path
            self.postures, self.arm_yaw = family, turn
            self._keep_clear_of(turn, obstacles)

    def placement_for(self, goal: Goal, turn: float = 0.0,
                      postures: TurnPostures | None = None) -> np.ndarray:
        """Base pose that puts the tray, in the posture of ``postures`` (default
        :attr:`postures`) turning it by ``turn`` rad, on ``goal`` (x, y and heading)."""
        p_b, yaw_bt = (postures or self.postures).tray(turn)
        yaw_b = wrap_angle(goal.yaw - yaw_bt)
        c, s = math.cos(yaw_b), math.sin(yaw_b)
        px, py = p_b[:2]
        gx, gy = goal.position[:2]
        return np.array([gx - (c * px - s * py), gy - (s * px + c * py), yaw_b])

    def _nominal_tray(self, base: np.ndarray, turn: float = 0.0) -> np.ndarray:
        c, s = math.cos(base[2]), math.sin(base[2])
        (px, py, pz), _ = self.postures.tray(turn)
        return np.array([base[0] + c * px - s * py, base[1] + s * px + c * py, pz])

    def posture(self, offsets: np.ndarray) -> np.ndarray:
        """The nominal posture ``(n, 6)`` of the nodes ``offsets`` (s) after the current
        reference time: the posture of :attr:`postures` turning the tray from
        :attr:`arm_yaw_start` to :attr:`arm_yaw` as far as the path has blended it in
        (:meth:`blend`; a direct goal keeps the start's), rad."""
        offsets = np.asarray(offsets, float)
        if self.direct:
            return np.tile(self.postures.q(self.arm_yaw_start)[0], (offsets.size, 1))
        return self.postures.q(self._turn(self.blend(self.tau + offsets)))

    def _turn(self, progress: np.ndarray) -> np.ndarray:
        """The arm's turn of the tray (rad) where the path has blended in ``progress`` of it
        (:meth:`blend`): from :attr:`arm_yaw_start` to :attr:`arm_yaw`."""
        s0 = self.arm_yaw_start
        return s0 + (self.arm_yaw - s0) * progress

    def _on_heading_line(self, placement: np.ndarray, base: np.ndarray) -> np.ndarray:
        """Slide the placement onto the base's current heading line when the arm can absorb the
        lateral difference (``lateral_reach``) and the heading barely changes: no turning."""
        c, s = math.cos(base[2]), math.sin(base[2])
        dx, dy = placement[0] - base[0], placement[1] - base[1]
        along, lateral = c * dx + s * dy, -s * dx + c * dy
        dyaw = abs(wrap_angle(placement[2] - base[2]))
        if along > 0 and abs(lateral) <= self.config.lateral_reach and dyaw <= 1e-3 + 0.1:
            return np.array([base[0] + along * c, base[1] + along * s, placement[2]])
        return placement

    def blocked(self, obstacles: list[Obstacle] | tuple[Obstacle, ...]) -> bool:
        """Whether a static obstacle of ``obstacles`` that the base path was not planned round
        (new, or moved or grown by 1 cm or more) blocks the rest of the path: keeping the NMPC's
        clearance from it would take the base more than ``path_margin_m`` (the margin the path
        itself keeps) off the path from the reference clock on, i.e. the path passes within
        :attr:`blocking` of its footprint. A smaller deviation (past a ball that landed beside
        the path) is the NMPC's to make, as for every moving obstacle."""
        if self.direct:
            return False
        static = [o for o in obstacles if not o.moving]
        discs = np.array(inflated_discs(static, self.inflate), float).reshape(-1, 3)
        # (compared with the planned footprints as planned, then shrunk to the blocking ones)
        if discs.size and self.planned_discs.size:
            known = np.all(np.abs(discs[:, None, :] - self.planned_discs[None, :, :]) < 0.01,
                           axis=2).any(axis=1)
            discs = discs[~known]
        if not discs.size:
            return False
        discs[:, 2] -= self.inflate - self.blocking
        taus = np.append(np.arange(self.tau, self.path.duration, BLOCKED_STEP_S),
                         self.path.duration)
        return not points_clear(self.path.sample_many(taus)[:, :2], discs)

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
        err = float(np.linalg.norm(p - self.at(self.tau).p_world_tray))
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
        """The base path's forward speed and yaw rate ``(n, 2)`` (m/s, rad/s) at the nodes
        ``offsets`` (s) after the current reference time (central differences of the path over
        :data:`VELOCITY_STEP_S`; zero for a direct goal and once the path has ended)."""
        offsets = np.asarray(offsets, float)
        if self.direct:
            return np.zeros((offsets.size, 2))
        taus = self.tau + offsets
        h = VELOCITY_STEP_S
        T = self.path.duration
        t_ahead, t_behind = np.minimum(taus + h, T), np.clip(taus - h, 0.0, T)
        # one call for the three samples (the path is sampled point by point)
        ahead, behind, mid = np.split(
            self.path.sample_many(np.concatenate([t_ahead, t_behind, np.clip(taus, 0.0, T)])), 3)
        mid = mid[:, 2]
        span = np.maximum(t_ahead - t_behind, 1e-12)
        dx, dy = ahead[:, 0] - behind[:, 0], ahead[:, 1] - behind[:, 1]
        v = (np.cos(mid) * dx + np.sin(mid) * dy) / span
        dyaw = ahead[:, 2] - behind[:, 2]
        w = np.arctan2(np.sin(dyaw), np.cos(dyaw)) / span
        out = np.column_stack([v, w])
        out[taus >= T] = 0.0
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
        self, taus: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The references at reference-clock times ``taus`` (s), as :meth:`horizon_arrays`."""
        n = taus.size
        if self.direct:
            return (
                np.tile(self.goal_position, (n, 1)),
                np.full(n, self.goal.yaw),
                np.tile(self.placement, (n, 1)),
                np.full(n, self._distance_phase()),
            )
        T = self.path.duration
        base = self.path.sample_many(taus)
        c, s = np.cos(base[:, 2]), np.sin(base[:, 2])
        progress = self.blend(taus)
        p_b, yaw_bt = self.postures.tray(self._turn(progress))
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
