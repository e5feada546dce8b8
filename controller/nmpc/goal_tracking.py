"""The NMPC's goals and obstacles: the guidance towards a goal, re-plans, the obstacles it avoids
and the stage parameters of a tick.

A mixin of :class:`controller.nmpc.controller.NmpcController`.
"""

from __future__ import annotations

import math

import numpy as np

from sloshless.controller.interface import Goal, RobotState
from sloshless.controller.kinematics import TRAY_FRAME
from sloshless.controller.nmpc.costs import HorizonParams
from sloshless.controller.nmpc.errors import InfeasibleGoalError
from sloshless.controller.nmpc.guidance import Guidance, PlanInputs
from sloshless.controller.nmpc.reference_clock import HorizonReferences
from sloshless.controller.obstacles import MAX_OBSTACLES, Obstacle
from sloshless.controller.validation import finite_vector


class GoalTracking:
    """Goals, re-plans and obstacles of :class:`~controller.nmpc.controller.NmpcController`."""

    def set_obstacles(self, obstacles: tuple[Obstacle, ...] | list[Obstacle]) -> None:
        """The obstacles as a tracker sees them now (:meth:`Obstacle.observed`): each is
        predicted over the horizon by :meth:`Obstacle.position_at`. With more than
        :data:`MAX_OBSTACLES`, the nearest to the base are avoided. The base path of the current
        goal is planned around the static ones when the goal is set, and again when a static
        one comes to block it (:meth:`path_blocked`)."""
        obstacles = tuple(obstacles)
        if len(obstacles) > MAX_OBSTACLES:
            base = np.zeros(3) if self._yaw_prev is None else self._last_base
            obstacles = tuple(sorted(
                obstacles, key=lambda o: float(np.hypot(*(o.position_at(0.0)[:2] - base[:2]))))
                [:MAX_OBSTACLES])
        self.obstacles = obstacles

    def path_blocked(self) -> bool:
        """Whether a static obstacle the current goal's base path was not planned round (added
        or moved since) now lies across the rest of it (:meth:`Guidance.blocked`): the loop
        then re-plans the goal (``sims.loop.feed_obstacles`` → :meth:`replan`)."""
        return self._guidance is not None and self._guidance.blocked(self.obstacles)

    def plan_inputs(self, goal: Goal, state: RobotState) -> PlanInputs:
        """What the plan of ``goal`` from ``state`` is made from (:class:`PlanInputs`: the goal,
        the robot's pose, posture and speed, the static obstacles as last observed); cheap.

        Raises:
            InfeasibleGoalError: the goal's position or yaw is not finite, or a fixed base's
                arm cannot reach it (:meth:`_within_reach`).
        """
        try:
            p = finite_vector(goal.position, 3, "goal.position")
            if not math.isfinite(float(goal.yaw)):
                raise ValueError("goal.yaw must be finite")
            base = finite_vector(state.base_pose, 3, "state.base_pose")
            q = finite_vector(state.q, self.layout.n_arm, "state.q")
        except (TypeError, ValueError) as exc:
            raise InfeasibleGoalError(str(exc)) from None
        if not self.layout.base.moves:
            self._within_reach(p, base)
        p_tray, _ = self.robot.frame_pose(base, q, TRAY_FRAME)
        twist = np.asarray(state.base_twist, float)  # (a fixed base has none)
        speed = float(twist[0]) if twist.size and np.isfinite(twist[0]) else 0.0
        return PlanInputs(Goal(tuple(p), float(goal.yaw)), base, np.asarray(p_tray, float), q,
                          speed, tuple(o for o in self.obstacles if not o.moving),
                          self._reach_tolerance)

    def _within_reach(self, p: np.ndarray, base: np.ndarray) -> None:
        """Refuse a goal whose tray position ``p`` (m, world) lies outside the box the NMPC
        keeps the tray in (``limits.workspace_lower``, ``workspace_upper``, in ``base_link``)
        around a base fixed at ``base`` (x, y, yaw): the arm alone cannot bring it there.

        Raises:
            InfeasibleGoalError: out of reach (names the goal in ``base_link`` and the box).
        """
        c, s = math.cos(base[2]), math.sin(base[2])
        dx, dy = p[0] - base[0], p[1] - base[1]
        p_b = np.array([c * dx + s * dy, -s * dx + c * dy, p[2]])
        lim = self.config.limits
        lo, hi = np.asarray(lim.workspace_lower, float), np.asarray(lim.workspace_upper, float)
        if np.any(p_b < lo) or np.any(p_b > hi):
            raise InfeasibleGoalError(
                f"goal.position: out of reach of the arm on its fixed base: the tray would be "
                f"at ({p_b[0]:.3f}, {p_b[1]:.3f}, {p_b[2]:.3f}) m in base_link, outside the "
                f"workspace box {lim.workspace_lower} to {lim.workspace_upper} m "
                f"(limits.workspace_lower, workspace_upper)")

    def set_goal(self, goal: Goal | None, state: RobotState, plan: Guidance | None = None
                 ) -> None:
        """Track ``goal`` from ``state``; ``None`` brakes to a stop and holds.

        ``plan`` is the goal's guidance made beforehand (:attr:`planner` from
        :meth:`plan_inputs`, perhaps in another process: the caller checks it still fits the
        robot, :meth:`PlanInputs.close_to`); without it the goal is planned here (tens of ms).

        Raises:
            InfeasibleGoalError: the goal's position or yaw is not finite (nothing changes).
        """
        if goal is None:  # stop (the stopping MPC) and hold; the plan stays as its warm start
            self._goal, self._guidance = None, None
            self._begin_stop()
            return
        if plan is None:
            plan = self.planner.plan(self.plan_inputs(goal, state))
        self._guidance = plan
        self._goal = goal  # the current plan stays as the warm start: it is dynamically consistent
        self._end_stop()

    def replan(self, goal: Goal, state: RobotState, keep_plan: bool = False) -> None:
        """Re-plan ``goal`` from ``state``: a new placement and guidance from where the robot
        is now. After a stall (:class:`sims.loop.GoalSupervisor`) the plan starts afresh from
        the measurement (the old plan, the local minimum it settled in, is dropped); with
        ``keep_plan`` (a static obstacle came to block the base path, :meth:`path_blocked`,
        while the robot moves) the current plan stays as the warm start, as for a new goal.

        Raises:
            InfeasibleGoalError: as :meth:`set_goal`.
        """
        self.set_goal(goal, state)
        if not keep_plan:
            self._w = None

    def _params(self, t: float, hold: float = 0.0,
                refs: HorizonReferences | None = None) -> np.ndarray:
        """The stage parameters of the tick at time ``t`` (s) towards the current goal, the
        plan held at the goal by ``hold`` (:meth:`_hold`), from the guidance's ``refs`` at the
        nodes (:meth:`Guidance.horizon_references`; taken from the guidance when None)."""
        times = self._node_times
        if refs is None:
            refs = self._guidance.horizon_references(times)
        L = self.layout
        nu_ref = np.zeros((times.size, L.n_nu))  # (base inputs, dq): the arm's at rest
        nu_ref[:, :L.n_base] = refs.base_velocities
        hp = self._horizon_params
        if hp.friction_scale != self.friction_scale or hp.frictions != tuple(self.frictions):
            # the friction was changed on the built controller: set up for the new one
            hp = self._horizon_params = HorizonParams(
                self.config, self.friction_scale, self.frictions, params=self.solver.params)
        P = hp(refs.p_world_tray, refs.yaw, refs.base_pose, refs.posture, refs.phase,
               nu_ref=nu_ref, arrival=refs.arrival, hold=hold)
        if self.obstacles:  # stage k constrains the motion one tick into its interval
            P[self.solver.params.obstacles] = self._obstacle_params(
                self.obstacles, t + self.config.control_period_s + times)
        return P
