"""Placement: where the base stops for a goal so the arm puts the tray on it, how far the arm
turns the tray there, and the base path to it (seed section 2.2).

The placement puts the tray, held in the nominal arm posture, exactly on the goal (position in
the plane and heading), or in a posture of the arm turning the tray where that makes the base
path quicker (the arm takes up part of the goal's heading change and the base turns less: the
shoulder alone or the whole arm, :mod:`controller.nmpc.arm_turn`, ``GuidanceConfig.
shoulder_turn`` and ``arm_turn``); when the goal lies nearly on the base's current heading line,
the base stays on that line and the arm takes up the small lateral offset (``lateral_reach``),
so the base need not turn twice for a few centimetres. The path there
(:func:`controller.nmpc.base_path.plan_base_path`) keeps clear of the static obstacles by the
robot's half-width in the postures it passes through (:attr:`PlacementPlan.clearance`,
``inflate``, ``blocking``). An omnidirectional base goes to the placement itself, driving and
turning at once (:class:`~controller.nmpc.base_path.OmniPath`; no arm turn to save a turn in
place); a fixed base stays where it is and the arm alone reaches the goal (a direct goal).
Units: m, rad, s; world frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sloshless.controller.angles import wrap_angle, yaw_of
from sloshless.controller.interface import Goal, GoalTolerance
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.controller.level_reach import level_reach
from sloshless.controller.nmpc.arm_turn import ShoulderCircle, TurnPostures, turn_postures
from sloshless.controller.nmpc.base_path import SMOOTH_GAIN_S, BasePath, plan_base_path
from sloshless.controller.nmpc.config import (
    MANIPULABILITY_MIN,
    GuidanceConfig,
    ObstacleAvoidanceConfig,
)
from sloshless.controller.nmpc.detour import detour, inflated_discs
from sloshless.controller.nmpc.errors import InfeasibleGoalError
from sloshless.controller.nmpc.smooth_path import SmoothPath
from sloshless.controller.obstacles import Obstacle
from sloshless.controller.robot_spheres import robot_spheres, sphere_centres
from sloshless.controller.tray_workspace import tray_workspace

#: Fraction of ``path_margin_m`` a detour's blended corners may cut into.
CORNER_CUT = 0.5
#: Step (rad) of the arm's turns of the tray :meth:`PlacementPlan._turn_arm` compares.
SHOULDER_STEP = 0.2
#: The same round static obstacles (each candidate is a detour plan).
SHOULDER_STEP_OBSTACLES = 0.4
#: A tray turned less than this from the nominal posture's at a goal's start counts as not
#: turned, rad.
START_TURN_MIN = 0.1


class PlacementPlan:
    """Where the base stops for one goal, the arm's turn of the tray there and the base path:
    planned once, when the goal is set.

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
            tray's box the robot's (:func:`controller.tray_workspace.tray_workspace`).
        q_start: the arm's posture when the goal was set, rad: where it turns the tray (the
            last goal left it turned), the turn goes on from there, in the family whose
            posture is nearest (:meth:`_start_turn`); None: from the nominal posture.
        manipulability_min: the NMPC's bound on det J J^T (``limits.manipulability_min``).
        tolerance: when the loop counts the tray at the goal (default
            :class:`~controller.interface.GoalTolerance`'s).

    A fixed base's arm must carry the tray level from where it is to the goal, within
    ``tolerance``, and hold it there clear of a singularity
    (:func:`controller.level_reach.level_reach`): that posture is :attr:`goal_posture`, the
    NMPC's posture reference for the goal. Otherwise the goal is refused.

    Raises:
        InfeasibleGoalError: a fixed base's arm cannot reach the goal so (the message says
            why and how far short).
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
        manipulability_min: float = MANIPULABILITY_MIN,
        tolerance: GoalTolerance | None = None,
    ) -> None:
        self.goal = goal
        self.config = config
        self.q_nominal = np.asarray(q_nominal, dtype=float)
        if postures is None:
            box = tray_workspace(robot.description)
            postures = turn_postures(robot, self.q_nominal, config.shoulder_turn,
                                     config.shoulder_rate, config.arm_turn, config.arm_turn_rate,
                                     (box.lower, box.upper))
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
        motion = robot.base_motion
        #: the posture holding the tray level on the goal, rad (a fixed base's; else None)
        self.goal_posture: np.ndarray | None = None
        if not motion.moves:  # an arm on a table reaches from where it stands
            self.placement = base_pose.copy()
            self.goal_posture = self._reach(base_pose, self.q_nominal if q_start is None
                                            else np.asarray(q_start, float),
                                            manipulability_min, tolerance)
        elif motion.holonomic:  # it drives sideways onto the placement itself
            self.placement = self.placement_for(goal, self.arm_yaw)
        else:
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
                                   lever, slack, base_speed, motion.holonomic)
        around = bool(discs) and bool(detour(base_pose[:2], self.placement[:2], discs))
        self.direct = (not motion.moves or d <= config.direct_radius
                       and dyaw <= config.direct_yaw and not around)
        if not self.direct and not motion.holonomic:  # (a turn in place it does not need)
            self._turn_arm(base_pose, list(obstacles), lever, slack, base_speed)
        # what the arm adds to the posture at the path's end (height, a lateral offset; a smooth
        # path ends a little off the placement, its drift while turning and driving at once)
        end = np.asarray(self.path.end) if isinstance(self.path, SmoothPath) else self.placement
        self.arm_offset = self.goal_position - self._nominal_tray(end, self.arm_yaw)

    def _reach(self, base_pose: np.ndarray, q: np.ndarray, manipulability_min: float,
               tolerance: GoalTolerance | None) -> np.ndarray:
        """The posture holding the tray level on the goal, reached from ``q`` (rad) by a
        fixed base's arm (:func:`~controller.level_reach.level_reach`).

        Raises:
            InfeasibleGoalError: the arm cannot carry the tray there level.
        """
        goal = self.goal
        r = level_reach(self._robot, base_pose, q, goal.position, goal.yaw, manipulability_min,
                        tolerance)
        if not r.reached:
            raise InfeasibleGoalError(
                f"goal: out of the reach of the arm on its fixed base with the tray level from "
                f"its posture now: {r.reason}, {100 * r.fraction:.0f} % of the way, "
                f"{r.short_m:.3f} m from the goal")
        return r.q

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
