"""Guidance: a moving reference for goals beyond the horizon (seed section 2.2).

The seed's task has two parts: first bring the base to a placement from which the goal is within
the arm's comfortable reach, then stabilise the tray pose. :class:`Guidance` composes the three
parts that make the reference the NMPC tracks:

- **placement** (:mod:`controller.nmpc.placement`): where the base stops so the tray, in the
  nominal posture or one of the arm turning the tray (:mod:`controller.nmpc.arm_turn`), lies on
  the goal; the base stays on its heading line where the arm can take up a small lateral offset;
- **base path** (:mod:`controller.nmpc.base_path`): turn, drive, turn with overlapping,
  speed-, acceleration- and jerk-limited segments (:mod:`controller.nmpc.profiles`), or one
  smooth path through a detour's corners (:mod:`controller.nmpc.smooth_path`), nonholonomic
  throughout; a static obstacle that later comes to lie across the rest of it makes the loop
  re-plan (:meth:`Guidance.blocked`);
- **reference clock** (:mod:`controller.nmpc.reference_clock`): the reference of each node in
  time (tray, heading, base pose, base speed and yaw rate, phase, arrival, the nominal
  posture), the arm's offset blending in along the path, the clock slowing down while the tray
  lags behind.

The names other modules used from here (``SmoothRamp``, ``BasePath``, ``plan_base_path``,
``Reference``, ``TRACK_STEP``) are re-exported.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sloshless.controller.angles import wrap_angle
from sloshless.controller.interface import Goal, GoalTolerance
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.nmpc.arm_turn import TurnPostures
from sloshless.controller.nmpc.base_path import BasePath, plan_base_path
from sloshless.controller.nmpc.config import (
    MANIPULABILITY_MIN,
    GuidanceConfig,
    ObstacleAvoidanceConfig,
)
from sloshless.controller.nmpc.detour import inflated_discs, points_clear
from sloshless.controller.nmpc.placement import PlacementPlan
from sloshless.controller.nmpc.profiles import TRACK_STEP, SmoothRamp
from sloshless.controller.nmpc.reference_clock import Reference, ReferenceClock
from sloshless.controller.obstacles import Obstacle

__all__ = [
    "BLOCKED_STEP_S",
    "TRACK_STEP",
    "BasePath",
    "GoalPlanner",
    "Guidance",
    "PlacementPlan",
    "PlanInputs",
    "Reference",
    "ReferenceClock",
    "SmoothRamp",
    "plan_base_path",
]

#: Time step (s) at which the rest of a path is checked against new static obstacles.
BLOCKED_STEP_S = 0.05


class Guidance(ReferenceClock):
    """The moving reference towards one goal: the placement, the arm's turn and the base path
    planned when the goal is set (:class:`~controller.nmpc.placement.PlacementPlan`, kept as
    :attr:`plan`), then the reference along it in time
    (:class:`~controller.nmpc.reference_clock.ReferenceClock`).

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
            (:func:`controller.nmpc.arm_turn.turn_postures`); None: those of ``config``.
        q_start: the arm's posture when the goal was set, rad (the turn goes on from there);
            None: from the nominal posture.
        manipulability_min, tolerance: a fixed base's reach of the goal
            (:class:`~controller.nmpc.placement.PlacementPlan`).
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
        plan = PlacementPlan(robot, goal, base_pose, p_world_tray, q_nominal, config, obstacles,
                             obstacle_config, base_speed, postures, q_start,
                             manipulability_min, tolerance)
        #: the placement, the arm's turn and the base path, as planned
        self.plan = plan
        super().__init__(config, robot.base_motion, goal, plan.path, plan.placement,
                         plan.start_tray, plan.arm_offset, plan.postures, plan.arm_yaw_start,
                         plan.arm_yaw, plan.direct, plan.goal_posture)

    @property
    def families(self) -> tuple[TurnPostures, ...]:
        """The families of postures the arm may turn the tray with."""
        return self.plan.families

    @property
    def q_nominal(self) -> np.ndarray:
        """The arm posture the placement assumes, rad."""
        return self.plan.q_nominal

    @property
    def clearance(self) -> float:
        """How far the base must keep from an obstacle's footprint for the NMPC's margin, m."""
        return self.plan.clearance

    @property
    def inflate(self) -> float:
        """How far the base path keeps from each static obstacle's footprint, m."""
        return self.plan.inflate

    @property
    def blocking(self) -> float:
        """A new static obstacle's footprint grown by this much blocks the path, m."""
        return self.plan.blocking

    @property
    def planned_discs(self) -> np.ndarray:
        """The footprints ``(n, 3)`` the base path was planned round (x, y, radius; m)."""
        return self.plan.planned_discs

    def placement_for(self, goal: Goal, turn: float = 0.0,
                      postures: TurnPostures | None = None) -> np.ndarray:
        """Base pose that puts the tray on ``goal``
        (:meth:`~controller.nmpc.placement.PlacementPlan.placement_for`)."""
        return self.plan.placement_for(goal, turn, postures)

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


#: How far the robot may have moved since a goal's plan was made for it to start from the
#: plan as made (:meth:`PlanInputs.close_to`): base position m, base heading rad, arm joints
#: rad, forward speed m/s. The NMPC tracks the reference from where the robot is; these keep
#: the start within a fraction of its hold radius (8 mm).
PLAN_FIT_M = 0.002
PLAN_FIT_RAD = 0.005
PLAN_FIT_SPEED = 0.01
#: How far a static obstacle may have moved since the plan (m): as :meth:`Guidance.blocked`
#: tells an obstacle planned round from a new one (motion capture's tracks jitter).
PLAN_FIT_OBSTACLE_M = 0.01


@dataclass(frozen=True, eq=False)
class PlanInputs:
    """What a goal's plan (:class:`Guidance`) is made from: the goal and the robot when it was
    set (:meth:`GoalPlanner.plan`).

    Attributes:
        goal: the tray goal (position m, world; yaw rad).
        base_pose: the base pose, m, m, rad (world).
        p_world_tray: the tray's position, m (world).
        q: the arm's posture, rad.
        base_speed: the base's forward speed, m/s.
        obstacles: the static obstacles the base path goes around (m, world).
        tolerance: when the loop counts the tray at the goal (a fixed base's arm must reach
            it within that, :func:`controller.level_reach.level_reach`).
    """

    goal: Goal
    base_pose: np.ndarray
    p_world_tray: np.ndarray
    q: np.ndarray
    base_speed: float
    obstacles: tuple[Obstacle, ...] = ()
    tolerance: GoalTolerance = GoalTolerance()

    def close_to(self, other: PlanInputs) -> bool:
        """Whether ``other`` (the robot now) is within :data:`PLAN_FIT_M`, :data:`PLAN_FIT_RAD`
        and :data:`PLAN_FIT_SPEED` of these, for the same goal and static obstacles (each
        within :data:`PLAN_FIT_OBSTACLE_M`): a plan made from these may start from ``other``."""
        a, b = self.base_pose, other.base_pose
        return (self.goal == other.goal and _same_obstacles(self.obstacles, other.obstacles)
                and math.hypot(a[0] - b[0], a[1] - b[1]) <= PLAN_FIT_M
                and abs(wrap_angle(a[2] - b[2])) <= PLAN_FIT_RAD
                and float(np.max(np.abs(self.q - other.q), initial=0.0)) <= PLAN_FIT_RAD
                and abs(self.base_speed - other.base_speed) <= PLAN_FIT_SPEED)


def _same_obstacles(a: tuple[Obstacle, ...], b: tuple[Obstacle, ...]) -> bool:
    """Whether ``a`` and ``b`` are the same static obstacles (by name, shape and size), each
    within :data:`PLAN_FIT_OBSTACLE_M` of where it was. ``launch_t`` is not compared: a static
    obstacle has no motion to start, and an observation stamps it with the time it was made
    (:meth:`Obstacle.observed`)."""
    if len(a) != len(b):
        return False
    by_name = {o.name: o for o in b}
    for o in a:
        p = by_name.get(o.name)
        if p is None or p.model_copy(update={"position": o.position,
                                              "launch_t": o.launch_t}) != o:
            return False
        if math.dist(o.position, p.position) > PLAN_FIT_OBSTACLE_M:
            return False
    return True


class GoalPlanner:
    """Plans a goal (:class:`Guidance`: the placement, the arm's turn and the base path) from
    :class:`PlanInputs`: the part of setting a goal that takes time (tens of milliseconds,
    ``PlacementPlan._turn_arm``). It can be pickled, so a plan can be made in another process
    and sent back: :meth:`shared` names the objects a plan refers to, which the two sides hold
    alike and a pickle of a plan refers to by name (``app.controllers.PlanWorker``).

    Args:
        robot: kinematics.
        q_nominal: the arm posture the placement assumes, rad.
        config: guidance settings.
        obstacle_config: the obstacles' inflation.
        postures: the families of postures that may turn the tray.
        manipulability_min: the NMPC's bound on det J J^T (``limits.manipulability_min``): a
            fixed base's posture at the goal keeps it.
    """

    def __init__(self, robot: RobotModel, q_nominal: np.ndarray, config: GuidanceConfig,
                 obstacle_config: ObstacleAvoidanceConfig,
                 postures: Sequence[TurnPostures],
                 manipulability_min: float = MANIPULABILITY_MIN) -> None:
        self.robot = robot
        self.q_nominal = q_nominal
        self.config = config
        self.obstacle_config = obstacle_config
        self.postures = tuple(postures)
        self.manipulability_min = float(manipulability_min)

    def plan(self, inputs: PlanInputs) -> Guidance:
        """The goal's guidance from ``inputs``."""
        return Guidance(
            self.robot, inputs.goal, inputs.base_pose, inputs.p_world_tray, self.q_nominal,
            self.config, obstacles=list(inputs.obstacles), obstacle_config=self.obstacle_config,
            base_speed=inputs.base_speed, postures=self.postures, q_start=inputs.q,
            manipulability_min=self.manipulability_min, tolerance=inputs.tolerance)

    def shared(self) -> dict[str, object]:
        """The objects a plan refers to that both sides of a process boundary hold, by name."""
        out: dict[str, object] = {"robot": self.robot, "config": self.config,
                                  "obstacle_config": self.obstacle_config}
        out.update({f"postures{i}": p for i, p in enumerate(self.postures)})
        return out
