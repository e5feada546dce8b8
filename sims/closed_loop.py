"""The one control tick: :class:`ClosedLoop`, run by the headless runner, the service and the
benches alike.

``tick(state)`` takes the measured robot state and returns the command to send for one control
period. In order, every tick:

1. **E-stop.** While one is engaged (:meth:`ClosedLoop.estop`), the robot brakes
   (:class:`sims.braking.Brakes`: the NMPC's stopping MPC, else cup-safe braking) and nothing
   else runs; ``braked`` is set once the command is zero.
2. **Goals.** The goal queue (:class:`sims.goal_queue.GoalQueue`) is followed: a goal finished
   from outside (canceled, preempted) leaves the controller holding still; the oldest pending goal
   becomes active, its controller (from ``controllers``, never built here) told the obstacles and
   the goal. A goal its controller refuses fails (``unreachable`` for a ``ValueError``, else
   ``solver``). Where the source plans goals beside the loop (the service), the goal waits
   pending until its plan is made and starts with it; otherwise (the runner) it is planned as
   it starts. :attr:`ClosedLoop.preparing` says what the next goal waits for.
3. **Supervision.** :class:`sims.loop.GoalSupervisor` judges the active goal on the kinematics of
   the state: reached, timed out (the goal ends and the next pending one starts at once, else
   the controller holds) or stalled (re-planned, :func:`sims.loop.replan`).
4. **Obstacles.** The controller is told the obstacles as a tracker sees them; a static one that
   comes to block the base path re-plans the goal (:func:`sims.loop.feed_obstacles`).
5. **Step.** The controller's command. A controller that raises, reports ``failed`` on an active
   goal, or returns a broken command (not finite, or not one rate per arm joint) fails the goal
   (``solver``) and the robot brakes this tick: one behaviour, wherever the loop runs.

Once the command is sent, the caller calls :meth:`ClosedLoop.prepare`: the controller's work for
the next tick that needs no measurement (the NMPC's preparation phase), off the path from the
measurement to the command.

What each tick did is kept for the caller: ``info`` (the controller's report), ``source`` (who
gave the command: the controller's name, ``hold``, ``zero`` or ``brake``) and counters
(``stalls``, ``replans``, ``fallbacks``). The loop never builds a controller or waits:
:class:`ControllerSource` hands it built ones, and the goals' plans where it makes them (a goal's
start is then well under a millisecond of the loop's time; re-plans after a stall or a blocking
obstacle are still made on the loop's thread).
"""

from __future__ import annotations

import logging
import threading
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any, Literal, Protocol

import numpy as np

from sloshless.controller.interface import Command, Controller, ControllerInfo, RobotState
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.obstacles import Obstacle
from sloshless.sims.braking import Brakes, command_nu, nmpc_config
from sloshless.sims.goal_queue import FailReason, GoalQueue, GoalRecord
from sloshless.sims.loop import (
    BrakeLimits,
    GoalCheck,
    GoalSupervisor,
    ReachCriteria,
    Scene,
    feed_obstacles,
    observe,
    replan,
    tell_tolerance,
)

log = logging.getLogger(__name__)


class ControllerSource(Protocol):
    """Where the loop gets built controllers by name (never building one itself). A source that
    builds them beside the loop may also have ``failure(name) -> str | None``: why ``name``
    could not be built (None: built, or still being built); a goal waits, pending, while its
    controller is neither built nor failed.

    A source may also plan goals beside the loop: ``plan(name, controller, inputs) ->
    Future | None`` makes the plan of a controller that has ``plan_inputs(goal, state)``
    (the NMPC: its guidance) from those inputs elsewhere (None: it does not, and the goal is
    planned when it starts, on the loop's thread). The goal then waits, pending, until its plan
    is made; it starts with it (``set_goal(goal, state, plan=...)``) when the robot is still
    where the plan starts (``inputs.close_to``), else it is planned again from there."""

    def cached(self, name: str) -> Controller | None:
        """The built controller ``name``, or None."""
        ...


PreparingStep = Literal["build", "plan"]


@dataclass(frozen=True)
class Preparing:
    """What the next goal waits for, pending.

    Attributes:
        controller: its controller's name.
        step: ``build`` (the controller is being built) or ``plan`` (the goal's path is being
            planned beside the loop).
        since_t: when it began waiting for this step, s (the robot's clock).
    """

    controller: str
    step: PreparingStep
    since_t: float


#: The longest a goal waits for its plan from beside the loop (s, the robot's clock, from its
#: first ask): then it is planned on the loop's thread as it starts (a stall of a tick or ten,
#: not a goal that never starts because the planning process hangs or starves, or because each
#: plan comes back from a robot or a scene that has moved on since it was asked for).
PLAN_WAIT_S = 5.0


@dataclass
class _Plan:
    """A goal's plan being made beside the loop (``ControllerSource.plan``); ``asked_t``: when
    the goal first asked for a plan (s: it may have asked again since, from where the robot
    then was)."""

    goal_id: str
    controller: Controller
    inputs: Any
    future: Future
    asked_t: float


class OneController:
    """A :class:`ControllerSource` of one built controller (the runner's)."""

    def __init__(self, name: str, controller: Controller) -> None:
        self.name = name
        self.controller = controller

    def cached(self, name: str) -> Controller | None:
        return self.controller if name == self.name else None


class ClosedLoop:
    """The one control tick (module docstring).

    Args:
        robot: the kinematic model (the loop's own: supervision and braking).
        scene: the payload and obstacles (the controllers plan with ``scene.model``).
        controllers: the built controllers.
        goals: the goal queue this loop activates and finishes.
        criteria: when a goal counts as reached.
        control_dt: the control period, s.
        brake: the deployment's braking decelerations (None: the NMPC's acceleration limits).
    """

    def __init__(self, robot: RobotModel, scene: Scene, controllers: ControllerSource,
                 goals: GoalQueue, *, criteria: ReachCriteria | None = None,
                 control_dt: float = 0.01, brake: BrakeLimits | None = None) -> None:
        self.robot = robot
        self.controllers = controllers
        self.goals = goals
        self.supervisor = GoalSupervisor(criteria)
        self.control_dt = float(control_dt)
        self.brake_limits = brake
        self.scene = scene
        self.brakes = self._brakes(scene)
        self.braked = threading.Event()
        self.info = ControllerInfo()
        self.source = "zero"
        self.controller: Controller | None = None
        self.controller_name: str | None = None
        self.active_id: str | None = None
        #: the controller the next goal waits for (being built, or the goal planned, beside
        #: the loop), or None
        self.waiting_for: str | None = None
        #: what the next goal waits for, or None
        self.preparing: Preparing | None = None
        self._plan: _Plan | None = None
        self.t = 0.0
        #: the last check of each goal supervised (by id)
        self.checks: dict[str, GoalCheck] = {}
        self.stalls = 0
        self.replans = 0
        self.fallbacks = 0
        self._estop = False
        self._estop_lock = threading.Lock()
        self._n_arm = robot.n_arm
        self._rest()

    def _rest(self) -> None:
        """The last command is standing still, and it is not changing."""
        self.last_cmd = Command.zero(self._n_arm)
        self._last_acc = np.zeros_like(self._nu(self.last_cmd))

    def _nu(self, cmd: Command) -> np.ndarray:
        """The generalized velocity of ``cmd`` (:func:`sims.braking.command_nu`)."""
        return command_nu(cmd, self.robot.base_motion)

    def _brakes(self, scene: Scene) -> Brakes:
        return Brakes(self.robot, scene.model, nmpc_config(scene.config_for("nmpc")),
                      self.brake_limits)

    # ----------------------------------------------------------------- from outside
    @property
    def estopped(self) -> bool:
        return self._estop

    def estop(self, why: str = "e-stop") -> list[str]:
        """Engage the e-stop: brake from the next tick, abort every goal; their ids."""
        with self._estop_lock:
            self._estop = True
            self.braked.clear()
        return self.goals.end_all("aborted", why, self.t)

    def release(self) -> bool:
        """Release the e-stop; whether it was engaged."""
        with self._estop_lock:
            was, self._estop = self._estop, False
        return was

    def abort(self, message: str) -> list[str]:
        """The robot cannot be driven (the bridge holds it stopped itself, or the tick itself
        failed): abort every goal and drop the controller; their ids. The caller sends zero."""
        ids = self.goals.end_all("aborted", message, self.t)
        self.drop_controller()
        self.braked.set()
        self._rest()
        return ids

    def set_scene(self, scene: Scene) -> None:
        """Carry another payload (the controllers are rebuilt for it by their source) or see
        other obstacles from now on; a new payload drops the controller."""
        if scene.model != self.scene.model:
            self.brakes = self._brakes(scene)
            self.drop_controller()
        self.scene = scene

    def set_obstacles(self, obstacles: tuple[Obstacle, ...]) -> None:
        """See these obstacles from the next tick on."""
        self.scene = self.scene.with_obstacles(obstacles)

    def restart(self, t: float) -> None:
        """The robot was put back at its start (the twin's reset): no controller, at rest."""
        self.drop_controller()
        self.t = float(t)
        self._rest()

    def drop_controller(self) -> None:
        self.controller = None
        self.controller_name = None
        self.active_id = None
        self.info = ControllerInfo()

    # ----------------------------------------------------------------- the tick
    def tick(self, state: RobotState) -> Command:
        """The command for the next control period from the measured ``state`` (module
        docstring); never raises for a controller's failure."""
        self.t = float(state.t)
        cmd = self._command(state)
        nu, last = self._nu(cmd), self._nu(self.last_cmd)
        self._last_acc = (nu - last) / self.control_dt
        self.last_cmd = cmd
        return cmd

    def prepare(self) -> None:
        """Let the controller prepare the next tick now that this tick's command is out (the
        NMPC's preparation phase, ``solver.rti_phases: split``: work that needs no
        measurement); a no-op for controllers without one, while e-stopped, and never raises (a
        failed preparation leaves the next tick to do all its work)."""
        ctrl = self.controller
        prepare = getattr(ctrl, "prepare", None)
        if self._estop or prepare is None:
            return
        try:
            prepare()
        except Exception:
            log.exception("controller %s prepare", self.controller_name)

    def _command(self, state: RobotState) -> Command:
        self.source = "zero"
        if self._estop:
            self._wait(None)  # every goal was aborted
            self.brakes.start(state, self.controller, self.controllers.cached("nmpc"),
                              self._nu(self.last_cmd), self._last_acc)
            self.drop_controller()
            cmd = self._brake(state)
            if not (cmd.v or cmd.omega or np.any(cmd.dq)):
                self.braked.set()
            return cmd
        self.brakes.reset()
        rec = self._sync_active(state)
        if rec is not None:
            rec = self._supervise(rec, state)
        ctrl = self.controller
        if ctrl is None:
            self.info = ControllerInfo()
            return Command.zero(self._n_arm)
        self.source = self.controller_name if self.active_id is not None else "hold"
        try:
            goal = rec.goal if rec is not None else None
            if self.scene.obstacles and feed_obstacles(
                    ctrl, self.scene.observed_obstacles(self.t), goal, state):
                self.replans += 1
                log.info("goal %s: a static obstacle blocks the base path: re-planned", rec.id)
            cmd = ctrl.step(state)
            self.info = ctrl.info
        except Exception as exc:
            log.exception("controller %s step", self.controller_name)
            self.fallbacks += 1
            self._fail_active("solver", f"{type(exc).__name__}: {exc}", state)
            self.drop_controller()
            return self._brake(state)
        if self.info.status in ("fallback", "failed"):
            self.fallbacks += 1
        if self.active_id is not None and self.info.status == "failed":
            self._fail_active("solver", self.info.message or "the controller failed", state)
            return self._brake(state)
        if not self._valid(cmd):
            self.fallbacks += 1
            self._fail_active("solver", "the controller returned a broken command "
                              "(not finite, or not one rate per arm joint)", state)
            return self._brake(state)
        return cmd

    def _valid(self, cmd: Command) -> bool:
        return np.shape(cmd.dq) == (self._n_arm,) and cmd.is_finite()

    def _brake(self, state: RobotState) -> Command:
        self.source = "brake"
        return self.brakes.command(state, self._nu(self.last_cmd), self._last_acc,
                                   self.control_dt)

    def _sync_active(self, state: RobotState) -> GoalRecord | None:
        """Follow the goal queue: notice goals finished from outside, start the next one."""
        rec = self.goals.active()
        if self.active_id is not None and (rec is None or rec.id != self.active_id):
            self._hold(state)  # canceled or preempted: hold still
        if rec is None:
            return self._start_next(state)
        if rec.id == self.active_id:
            return rec
        return self._start(rec, state)

    def _failure(self, name: str) -> str | None:
        fn = getattr(self.controllers, "failure", None)
        return fn(name) if fn is not None else f"controller {name} is not built"

    def _ready(self, rec: GoalRecord, state: RobotState) -> bool:
        """The goal's controller is built, or it failed to be (the goal then fails at once), and
        its plan is made where the source plans beside the loop (:meth:`_planned`)."""
        ctrl = self.controllers.cached(rec.controller)
        if ctrl is None:
            return self._failure(rec.controller) is not None
        return self._planned(rec, ctrl, state)

    def _planned(self, rec: GoalRecord, ctrl: Controller, state: RobotState) -> bool:
        """Whether ``rec`` may start now as far as its plan goes: its source does not plan
        beside the loop (it is planned as it starts), or its plan is made (or failed: the goal
        then fails as it starts) from where the robot still is; otherwise its plan is asked for
        (again, from here: the robot moved) and it waits."""
        plan_fn = getattr(self.controllers, "plan", None)
        inputs_fn = getattr(ctrl, "plan_inputs", None)
        if plan_fn is None or inputs_fn is None:
            return True
        p = self._plan
        if p is not None and (p.goal_id != rec.id or p.controller is not ctrl):
            p = self._plan = None  # another goal's, or a controller since dropped
        if p is not None and self.t - p.asked_t >= PLAN_WAIT_S:
            log.warning("goal %s: no plan from beside the loop that fits after %.1f s: planned "
                        "as it starts", rec.id, self.t - p.asked_t)
            p.future.cancel()
            self._plan = None
            return True
        if p is not None and not p.future.done():
            return False
        try:
            tell_tolerance(ctrl, self.supervisor.criteria)
            feed_obstacles(ctrl, self.scene.observed_obstacles(self.t))
            inputs = inputs_fn(rec.goal, state)
        except Exception:
            return True  # it fails as it starts, for the same reason
        if p is not None and (p.future.exception() is not None or p.inputs.close_to(inputs)):
            return True
        future = plan_fn(rec.controller, ctrl, inputs)
        if future is None:
            return True
        self._plan = _Plan(rec.id, ctrl, inputs, future, self.t if p is None else p.asked_t)
        return future.done()

    def _take_plan(self, rec: GoalRecord, ctrl: Controller) -> Any:
        """The plan made beside the loop for ``rec`` (``_planned`` saw it fit), or None (plan it
        as it starts). Raises what planning raised."""
        p, self._plan = self._plan, None
        if p is None or p.goal_id != rec.id or p.controller is not ctrl or not p.future.done():
            return None
        return p.future.result()

    def _wait(self, rec: GoalRecord | None) -> None:
        """Say what ``rec`` (the next goal, pending; None: none) waits for."""
        if rec is None:
            self.waiting_for, self.preparing, self._plan = None, None, None
            return
        step: PreparingStep = ("build" if self.controllers.cached(rec.controller) is None
                               else "plan")
        was = self.preparing
        if was is None or was.controller != rec.controller or was.step != step:
            self.preparing = Preparing(rec.controller, step, self.t)
        self.waiting_for = rec.controller

    def _start_next(self, state: RobotState) -> GoalRecord | None:
        rec = self.goals.activate_next(self.t, lambda r: self._ready(r, state))
        if rec is None:
            self._wait(self.goals.next_pending())
            return None
        self.waiting_for, self.preparing = None, None
        return self._start(rec, state)

    def _start(self, rec: GoalRecord, state: RobotState) -> GoalRecord | None:
        ctrl = self.controllers.cached(rec.controller)
        if ctrl is None:
            self._plan = None
            self.goals.finish(rec.id, "failed", "solver",
                              self._failure(rec.controller) or
                              f"controller {rec.controller} is not built", self.t)
            return None
        try:
            plan = self._take_plan(rec, ctrl)
            tell_tolerance(ctrl, self.supervisor.criteria)
            feed_obstacles(ctrl, self.scene.observed_obstacles(self.t))
            if plan is None:
                ctrl.set_goal(rec.goal, state)
            else:
                ctrl.set_goal(rec.goal, state, plan=plan)
        except Exception as exc:
            reason: FailReason = "unreachable" if isinstance(exc, ValueError) else "solver"
            self.goals.finish(rec.id, "failed", reason, f"{type(exc).__name__}: {exc}", self.t)
            return None
        self.controller, self.controller_name, self.active_id = ctrl, rec.controller, rec.id
        self.supervisor.start(rec.goal, rec.started_t if rec.started_t is not None else self.t,
                              rec.timeout_s, bool(getattr(ctrl, "controls_yaw", True)))
        return rec

    def _supervise(self, rec: GoalRecord, state: RobotState) -> GoalRecord | None:
        """Judge the active goal; the goal active after it (the next one when it ended)."""
        check = self.supervisor.check(observe(self.robot, state))
        self.checks[rec.id] = check
        self.goals.set_distance(rec.id, check.pos_err_m)
        if check.verdict == "stalled":
            self.stalls += 1
            log.warning("goal %s stalled %.3f m away (tilt %.1f deg): re-planning", rec.id,
                        check.pos_err_m, check.tilt_deg)
            try:
                replan(self.controller, rec.goal, state)
            except Exception as exc:
                self._fail_active("solver", f"re-plan after a stall: {type(exc).__name__}: "
                                  f"{exc}", state)
                return None
            return rec
        if check.verdict is None:
            return rec
        note_fn = getattr(self.controller, "goal_note", None)  # e.g. a trajectory's tracking
        note = f"; {note_fn()}" if note_fn is not None else ""
        if check.verdict == "reached":
            self.goals.finish(rec.id, "reached", None,
                              f"within {check.pos_err_m * 100:.1f} cm and "
                              f"{check.yaw_err_deg:.1f} deg, at rest{note}", self.t)
        else:
            self.goals.finish(rec.id, "failed", "timeout",
                              f"not reached within {rec.timeout_s:g} s "
                              f"({check.pos_err_m:.3f} m away){note}", self.t)
        self.supervisor.clear()
        self.active_id = None
        nxt = self._start_next(state)
        if nxt is None:
            self._hold(state)
        return nxt

    def _fail_active(self, reason: FailReason, message: str, state: RobotState) -> None:
        if self.active_id is not None:
            self.goals.finish(self.active_id, "failed", reason, message, self.t)
            self.supervisor.clear()
            self._hold(state)

    def _hold(self, state: RobotState) -> None:
        """Keep the controller but give it no goal (it holds still)."""
        self.active_id = None
        if self.controller is not None:
            try:
                self.controller.set_goal(None, state)
            except Exception:
                log.exception("controller %s hold", self.controller_name)
                self.drop_controller()
