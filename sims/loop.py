"""The one closed loop: controllers built from the scene, goal supervision, what "reached" means.

The headless runner (:mod:`sims.runner`), the fault bench (:mod:`sims.fault_injection`) and the
service's runtime (``app.runtime``) all build their controllers with :func:`build_controller`
from a :class:`Scene` and judge goals with :class:`GoalSupervisor` on the measured robot state, so
a figure measured headless holds in the service: it is the same code.

A goal is *reached* when the tray frame origin is within ``position_tol_m`` of it, its yaw within
``yaw_tol_deg`` (only for controllers that control the tray's yaw: one whose ``controls_yaw`` is
False, like ``rl``, is judged on position), and the robot is nearly at rest: tray speed and base
speed below ``rest_speed_mps``, yaw rate and every joint rate below ``rest_rate_radps``, all of it
for ``settle_s`` (:class:`ReachCriteria`), and the tray is level (within ``level_tol_deg``): a
goal finishes with the tray level. The tray's pose and speed come from the kinematics of the
measured state (:func:`observe`), the same for the twin and a real robot.

A goal *stalls* when none of its errors (position, yaw, tilt from level) has improved for
``stall_s`` (by ``stall_progress_m``, or half a degree): stopped short, or arrived with the tray
tilted; never while the tray is on the goal (within its position, yaw and level tolerances)
and the robot only settles. The supervisor says so once per stall (verdict ``stalled``) and the
loop re-plans the goal (:func:`replan`); the goal still ends as reached or at its timeout. The
loop also re-plans a goal whose base path a static obstacle comes to block
(:func:`feed_obstacles`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, ValidationError

from sloshless.controller.angles import tilt_of, yaw_of
from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Controller, Goal, GoalTolerance, RobotState
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.controller.obstacles import Obstacle
from sloshless.controller.payload import Payload, as_payload
from sloshless.controller.registry import make_controller
from sloshless.controller.validation import format_validation_error


class ReachCriteria(BaseModel):
    """When a goal counts as reached (module docstring). Settings of the runner and the service."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    position_tol_m: PositiveFloat = Field(0.01, le=1.0, description="tray origin to goal, m")
    yaw_tol_deg: PositiveFloat = Field(2.0, le=180.0, description="tray heading error, deg")
    rest_speed_mps: PositiveFloat = Field(
        0.01, le=1.0, description="tray and base speed below which the robot is at rest, m/s")
    rest_rate_radps: PositiveFloat = Field(
        0.02, le=1.0, description="base yaw rate and joint rates below which it is at rest, rad/s")
    settle_s: float = Field(
        0.0, ge=0.0, le=10.0, description="how long all of it must hold before it counts, s")
    level_tol_deg: PositiveFloat = Field(
        2.0, le=90.0, description="tray tilt from level below which the goal counts, deg")
    stall_s: PositiveFloat = Field(
        3.0, le=600.0, description="no error improving for this long is a stall, s")
    stall_progress_m: PositiveFloat = Field(
        0.002, le=1.0, description="least decrease of the position error that is progress, m "
        "(yaw and tilt: half a degree)")


class BrakeLimits(BaseModel):
    """Decelerations of the e-stop's braking (:mod:`sims.braking`), inside the NMPC's
    acceleration limits. Settings of the runner and the service."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    base_linear_mps2: PositiveFloat = Field(1.5, description="m/s^2")
    base_angular_radps2: PositiveFloat = Field(3.0, description="rad/s^2")
    arm_radps2: PositiveFloat = Field(2.0, description="rad/s^2, each joint")

    def vector(self, robot: RobotModel) -> np.ndarray:
        """Per axis of ``robot``'s generalized velocity (its base's inputs, linear or angular,
        then one per arm joint)."""
        base = {"linear": self.base_linear_mps2, "angular": self.base_angular_radps2}
        return np.array([*(base[a] for a in robot.base_motion.axes),
                         *([self.arm_radps2] * robot.n_arm)], dtype=float)


#: Controllers whose ``solve_ms`` is an optimiser's solve time.
MPC_CONTROLLERS = frozenset({"nmpc"})


@dataclass(frozen=True)
class Scene:
    """What the loop takes from a scenario: the payload on the tray (the truth, which the twin
    simulates), the payload the controllers plan with, and the scenario's own controller config.

    Attributes:
        payload: the objects on the tray.
        model: the controllers' payload (friction of tray contacts scaled by ``tray_friction``,
            or the scenario's explicit ``model.payload``).
        tray_friction: the scene's tray friction scale (``twin.tray_friction``).
        controller: the scenario's controller; ``controller_config`` belongs to it only.
        controller_config: passed to ``controller`` as its config.
        model_override: the explicit model payload, if the scenario gave one.
        obstacles: the obstacles (:mod:`controller.obstacles`): the twin moves them; the
            controllers see them as a tracker would (:meth:`Scene.observed_obstacles`).
        obstacles_seen: the controllers are told of the obstacles (false: a blind run).
    """

    payload: Payload
    model: Payload
    tray_friction: float = 1.0
    controller: str | None = None
    controller_config: dict[str, Any] | None = None
    model_override: Payload | None = None
    obstacles: tuple[Obstacle, ...] = ()
    obstacles_seen: bool = True

    @classmethod
    def from_scenario(cls, scenario: Any) -> Scene:
        """The scene of a :class:`sims.scenario.Scenario`."""
        return cls(payload=scenario.payload, model=scenario.model_payload(),
                   tray_friction=float(scenario.twin.tray_friction),
                   controller=scenario.controller,
                   controller_config=scenario.controller_config,
                   model_override=scenario.model.payload,
                   obstacles=tuple(scenario.obstacles),
                   obstacles_seen=scenario.model.obstacles_seen)

    @classmethod
    def of(cls, payload: Payload | CupConfig | None = None, tray_friction: float = 1.0) -> Scene:
        """A scene of just a payload (a cup, or the default cup) on a tray."""
        payload = as_payload(CupConfig() if payload is None else payload)
        return cls(payload=payload, model=payload.with_tray_friction(tray_friction),
                   tray_friction=tray_friction)

    def with_payload(self, payload: Payload) -> Scene:
        """The same scene with another payload on the tray (truth and model alike)."""
        return replace(self, payload=payload,
                       model=payload.with_tray_friction(self.tray_friction), model_override=None)

    def with_obstacles(self, obstacles: tuple[Obstacle, ...]) -> Scene:
        """The same scene with other obstacles."""
        return replace(self, obstacles=tuple(obstacles))

    def observed_obstacles(self, t: float) -> tuple[Obstacle, ...]:
        """The obstacles as a tracker reports them at ``t`` (s): where each is and how it moves
        now (:meth:`Obstacle.observed`; a ball at rest is not known to be thrown); none when
        the scene's controllers run blind (``obstacles_seen`` false)."""
        if not self.obstacles_seen:
            return ()
        return tuple(o.observed(t) for o in self.obstacles)

    def config_for(self, name: str) -> Any | None:
        """The config of controller ``name``: the scenario's ``controller_config`` goes to the
        scenario's own controller only (a ``--controller`` override, the baseline beside the
        NMPC in a bench, get the defaults)."""
        return self.controller_config if name == self.controller else None


def feed_obstacles(controller: Controller, obstacles: tuple[Obstacle, ...],
                   goal: Goal | None = None, state: RobotState | None = None) -> bool:
    """Tell ``controller`` the obstacles now (observed), if it avoids obstacles (has
    ``set_obstacles``); others ignore them. With the current ``goal`` and ``state``: when a
    static obstacle now blocks the goal's base path (the controller's ``path_blocked()``), the
    goal is re-planned (:func:`replan`, keeping the plan as the warm start). Returns whether it
    was."""
    setter = getattr(controller, "set_obstacles", None)
    if setter is None:
        return False
    setter(obstacles)
    blocked = getattr(controller, "path_blocked", None)
    if goal is None or state is None or blocked is None or not blocked():
        return False
    replan(controller, goal, state, keep_plan=True)
    return True


def one_line(exc: ValueError) -> str:
    """A controller's refusal as one line (a pydantic error: its first field and message)."""
    if isinstance(exc, ValidationError):
        return format_validation_error(exc, unknown_field=True)
    return str(exc)


def build_controller(name: str, robot: RobotModel, scene: Scene,
                     config: Any | None = None) -> Controller:
    """The controller ``name`` for ``scene``: planned with ``scene.model``, configured with
    ``config`` or :meth:`Scene.config_for`.

    Raises:
        ValueError: unknown name or bad config; the message starts ``controller 'name':``.
        ImportError: the controller's module is not available.
    """
    try:
        return make_controller(name, robot, scene.model,
                               config if config is not None else scene.config_for(name))
    except ValueError as exc:
        raise ValueError(f"controller {name!r}: {one_line(exc)}") from None


@dataclass(frozen=True)
class TrayObservation:
    """The tray and the robot's motion at one instant, from the measured state (world frame).

    Attributes:
        t: time, s.
        p_world_tray: tray frame origin, m.
        R_world_tray: tray orientation.
        v_world_tray: velocity of the tray origin, m/s.
        omega_world_tray: angular velocity of the tray, rad/s.
        base_v: the base's speed, m/s (forward; in any direction for an omni base).
        base_omega: yaw rate, rad/s.
        dq: joint rates, rad/s.
    """

    t: float
    p_world_tray: np.ndarray
    R_world_tray: np.ndarray
    v_world_tray: np.ndarray
    omega_world_tray: np.ndarray
    base_v: float
    base_omega: float
    dq: np.ndarray

    @property
    def tray_speed(self) -> float:
        """m/s."""
        return float(np.linalg.norm(self.v_world_tray))

    @property
    def tray_tilt_deg(self) -> float:
        """Angle between the tray's normal and world z, deg."""
        return math.degrees(tilt_of(self.R_world_tray))

    @property
    def tray_yaw(self) -> float:
        """Heading of the tray's x axis about world z, rad."""
        return yaw_of(self.R_world_tray)


def observe(robot: RobotModel, state: RobotState) -> TrayObservation:
    """The tray's pose and motion from the kinematics of ``state``."""
    base = np.asarray(state.base_pose, float)
    q = np.asarray(state.q, float)
    p, R = robot.frame_pose(base, q, TRAY_FRAME)
    J = robot.whole_body_jacobian(base, q, TRAY_FRAME)
    nu_base = np.asarray(state.base_twist, float)
    nu = np.concatenate([nu_base, np.asarray(state.dq, float)])
    twist = J @ nu
    v, vy, omega = robot.base_motion.to_command(nu_base)
    return TrayObservation(t=float(state.t), p_world_tray=p, R_world_tray=R,
                           v_world_tray=twist[:3], omega_world_tray=twist[3:],
                           base_v=float(np.hypot(v, vy)), base_omega=omega,
                           dq=np.asarray(state.dq, float))


def at_rest(obs: TrayObservation, criteria: ReachCriteria) -> bool:
    """The robot is nearly at rest (tray, base and joints; :class:`ReachCriteria`)."""
    return (obs.tray_speed < criteria.rest_speed_mps
            and abs(obs.base_v) < criteria.rest_speed_mps
            and abs(obs.base_omega) < criteria.rest_rate_radps
            and float(np.max(np.abs(obs.dq), initial=0.0)) < criteria.rest_rate_radps)


def goal_errors(obs: TrayObservation, goal: Goal) -> tuple[float, float]:
    """``(position error m, yaw error deg)`` of the tray against ``goal`` (:meth:`Goal.errors`)."""
    return goal.errors(obs.p_world_tray, obs.tray_yaw)


Verdict = Literal["reached", "timeout", "stalled"]

#: Least decrease of the yaw or tilt error that counts as progress, deg.
STALL_PROGRESS_DEG = 0.5


def tell_tolerance(controller: Controller, criteria: ReachCriteria) -> None:
    """Tell ``controller`` when a goal counts as reached, where it takes that
    (``set_reach_tolerance``: the NMPC keeps its hold at the goal inside it)."""
    fn = getattr(controller, "set_reach_tolerance", None)
    if fn is not None:
        fn(GoalTolerance(criteria.position_tol_m, criteria.yaw_tol_deg, criteria.level_tol_deg))


def replan(controller: Controller, goal: Goal, state: RobotState, keep_plan: bool = False
           ) -> None:
    """Get a goal going again: the controller's ``replan(goal, state, keep_plan)`` where it has
    one (the NMPC re-plans its placement and guidance from where the robot is; after a stall it
    drops its plan, with ``keep_plan`` it keeps it as the warm start), else ``set_goal`` anew."""
    fn = getattr(controller, "replan", None)
    if fn is not None:
        fn(goal, state, keep_plan=True) if keep_plan else fn(goal, state)
    else:
        controller.set_goal(goal, state)


@dataclass
class GoalCheck:
    """One supervision step.

    Attributes:
        verdict: ``reached``, ``timeout``, ``stalled`` (once per stall; the goal goes on) or
            ``None`` (still going).
        pos_err_m: tray distance to the goal, m.
        yaw_err_deg: tray yaw error, deg.
        elapsed_s: time since the goal was given, s.
        tilt_deg: tray tilt from level, deg.
        stalls: stalls of this goal so far.
    """

    verdict: Verdict | None
    pos_err_m: float
    yaw_err_deg: float
    elapsed_s: float
    tilt_deg: float = 0.0
    stalls: int = 0


class GoalSupervisor:
    """Judges one goal at a time: reached (:class:`ReachCriteria`), stalled or timed out.

    Args:
        criteria: the thresholds.
    """

    def __init__(self, criteria: ReachCriteria | None = None) -> None:
        self.criteria = criteria or ReachCriteria()
        self.goal: Goal | None = None
        self._given_t = 0.0
        self._timeout = math.inf
        self._yaw_checked = True
        self._settled_since: float | None = None
        self._best = (math.inf, math.inf, math.inf)
        self._progress_t = 0.0
        self.stalls = 0

    def start(self, goal: Goal, t: float, timeout_s: float, controls_yaw: bool = True) -> None:
        """Judge ``goal`` from time ``t`` (s), for at most ``timeout_s`` s; its yaw only if the
        controller controls it."""
        self.goal = goal
        self._given_t = float(t)
        self._timeout = float(timeout_s)
        self._yaw_checked = bool(controls_yaw)
        self._settled_since = None
        self._best = (math.inf, math.inf, math.inf)
        self._progress_t = float(t)
        self.stalls = 0

    def clear(self) -> None:
        """No goal."""
        self.goal = None
        self._settled_since = None

    def check(self, obs: TrayObservation) -> GoalCheck:
        """The verdict on the current goal at ``obs`` (call once per tick).

        Raises:
            RuntimeError: no goal was started.
        """
        if self.goal is None:
            raise RuntimeError("no goal to supervise")
        c = self.criteria
        pos_err, yaw_err = goal_errors(obs, self.goal)
        tilt = obs.tray_tilt_deg
        elapsed = obs.t - self._given_t
        yaw_ok = yaw_err < c.yaw_tol_deg or not self._yaw_checked
        posed = pos_err < c.position_tol_m and yaw_ok and tilt < c.level_tol_deg
        within = posed and at_rest(obs, c)

        def verdict(v: Verdict | None) -> GoalCheck:
            return GoalCheck(v, pos_err, yaw_err, elapsed, tilt, self.stalls)

        if within:
            if self._settled_since is None:
                self._settled_since = obs.t
            if obs.t - self._settled_since >= c.settle_s - 1e-9:
                return verdict("reached")
        else:
            self._settled_since = None
        if elapsed >= self._timeout - 1e-9:
            return verdict("timeout")
        # the tray on the goal and level, the robot still settling: not a stall (re-planning
        # there would take the tray off the goal again)
        if self._progressed(pos_err, yaw_err if self._yaw_checked else 0.0, tilt) or posed:
            self._progress_t = obs.t
        elif obs.t - self._progress_t >= c.stall_s - 1e-9:
            self.stalls += 1
            self._progress_t = obs.t
            self._best = (math.inf, math.inf, math.inf)
            return verdict("stalled")
        return verdict(None)

    def _progressed(self, pos_err: float, yaw_err: float, tilt: float) -> bool:
        """Whether an error improved by a step of progress on its value at the last progress
        (which then becomes the new reference)."""
        ref_p, ref_y, ref_t = self._best
        step_p, step_d = self.criteria.stall_progress_m, STALL_PROGRESS_DEG
        better = pos_err < ref_p - step_p or yaw_err < ref_y - step_d or tilt < ref_t - step_d
        if better:
            self._best = (pos_err, yaw_err, tilt)
        return better
