"""The one object that runs the robot: bridge, controllers, goals, e-stop, the fixed-rate control
loop thread and the latest telemetry frame.

The loop ticks at ``control_hz`` (100 Hz) on the wall clock. Each tick: run requests that must
touch the bridge (reset, cup), read the bridge, supervise the active goal (reached / timeout /
solver failure), compute the command (controller, e-stop braking, or hold), send it, let the
bridge advance one period (the twin steps its physics: real-time paced), publish the frame. The
loop never waits on a client: routes, the WebSocket and the viewer only read the latest frame or
queue a request. Lateness of every tick is measured (:class:`LoopStats`).

Thread model: only the loop thread touches the bridge and the controller instances after start;
routes call the public methods from any thread.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from queue import Empty, SimpleQueue
from typing import Any, TypeVar

import numpy as np

from app.bridges.base import BridgeReading, BridgeStatus, RobotBridge
from app.controllers import ControllerPool
from app.errors import ConflictError, InvalidInputError, UnavailableError
from app.goals import GoalBook, GoalRecord
from app.loop_stats import LoopStats
from app.schemas import (
    BridgeHealth,
    ControllerAvailability,
    CupResponse,
    EstopResponse,
    FailReason,
    GoalRef,
    GoalRequest,
    HealthResponse,
    LoopHealth,
    ResetResponse,
    TelemetryFrame,
    TrayFrame,
    ViewerHealth,
    WaterFrame,
)
from app.settings import Settings
from app.telemetry import TelemetryBuilder, yaw_of
from app.workspace import Workspace
from controller.cup import CupConfig
from controller.interface import Command, Controller, ControllerInfo, Goal, RobotState
from controller.kinematics import RobotModel
from controller.nmpc.config import LimitsConfig, NmpcConfig
from controller.nmpc.safe_stop import SafeStop
from controller.robot_config import RobotConfig, default_robot_config
from controller.trajectory_check import check_trajectory
from controller.trajectory_schema import CheckResult, TrajectoryCheckRequest

log = logging.getLogger(__name__)
T = TypeVar("T")

REQUEST_TIMEOUT_S = 10.0
RELEASE_WAIT_S = 3.0
STOP_JOIN_S = 5.0


def _nu(cmd: Command) -> np.ndarray:
    """The generalized velocity ``(v, omega, dq1..dq6)`` of a command."""
    return np.array([cmd.v, cmd.omega, *np.asarray(cmd.dq, float)], dtype=float)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class Runtime:
    """Owns the bridge and the control loop.

    Args:
        settings: deployment settings.
        bridge: the robot (not yet connected).
        cup: the cup the robot carries at start.
        robot_config: the robot's description (default: the shipped one).
    """

    def __init__(self, settings: Settings, bridge: RobotBridge, cup: CupConfig | None = None,
                 robot_config: RobotConfig | None = None) -> None:
        self.settings = settings
        self.bridge = bridge
        self.cup = cup or CupConfig()
        self.robot = RobotModel(robot_config or default_robot_config())
        self.workspace = Workspace.for_robot(self.robot, settings.arena)
        self.goals = GoalBook(settings.goals.history)
        self.controllers = ControllerPool(self.robot.config, self.cup)
        self.stats = LoopStats(settings.control_period_s)
        self.viewer_health: Callable[[], ViewerHealth] | None = None
        self._telemetry = TelemetryBuilder(self.robot, self.cup)
        self._lock = threading.Lock()
        self._requests: SimpleQueue[tuple[Callable[[], Any], Future]] = SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._frame: TelemetryFrame | None = None
        self._estop = False
        self._braked = threading.Event()
        self._t = 0.0
        self._last_cmd = Command.zero()
        self._last_acc = np.zeros(8)  # rate of change of the commanded (v, omega, dq), per s
        self._safe_stop = self._make_safe_stop(self.cup)
        self._ctrl: Controller | None = None
        self._ctrl_name: str | None = None
        self._active_id: str | None = None
        self._settled_since: float | None = None
        self._info = ControllerInfo()
        self._fault = ""
        self._check_lock = threading.Lock()
        self._check_model: RobotModel | None = None

    # ----------------------------------------------------------------- lifecycle
    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, warm_controller: bool = True) -> None:
        """Connect the bridge and start the loop (and, optionally, build the default controller
        in the background so the first goal starts at once)."""
        self.bridge.connect()
        self._t = float(self.bridge.read().state.t)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)
        self._thread.start()
        if warm_controller:
            threading.Thread(target=self._warm, name="controller-warmup", daemon=True).start()

    def _warm(self) -> None:
        self.controllers.availability()  # imports each controller once (torch for rl)
        try:
            self.controllers.get(self.settings.controller)
        except Exception as exc:  # reported through health and on the first goal
            log.warning("default controller %s not ready: %s", self.settings.controller, exc)

    def stop(self, brake_timeout_s: float = 2.0) -> None:
        """Brake the robot to rest, stop the loop, join it and close the bridge. Idempotent."""
        if self.running:
            self._engage_estop("service stopping")
            self._braked.wait(brake_timeout_s)
            self._stop.set()
            self._thread.join(STOP_JOIN_S)
            if self._thread.is_alive():
                log.error("control loop did not stop within %.1f s", STOP_JOIN_S)
        self._thread = None
        try:
            self.bridge.stop()
        finally:
            self.bridge.close()
        log.info("robot stopped, control loop joined, %s bridge closed", self.bridge.name)

    def emergency_stop_now(self) -> None:
        """Start braking at once (signal handlers call this before the orderly shutdown)."""
        self._engage_estop("service stopping")

    # ----------------------------------------------------------------- route API
    def latest_frame(self) -> TelemetryFrame | None:
        with self._lock:
            return self._frame

    @property
    def estopped(self) -> bool:
        with self._lock:
            return self._estop

    def submit_goal(self, req: GoalRequest) -> GoalRecord:
        """Validate and add a goal (preempting unless queued). Nothing changes on an error.

        Raises:
            ConflictError: e-stop engaged.
            InfeasibleGoalError: outside the workspace.
            ControllerUnavailableError / UnavailableError: the controller cannot be used.
        """
        self._require_running()
        if self.estopped:
            raise ConflictError("e-stop engaged: POST /api/estop/release first")
        self.workspace.check(req.position)
        name = req.controller or self.settings.controller
        self.controllers.get(name)  # builds it here, outside the loop
        if self.estopped:
            raise ConflictError("e-stop engaged: POST /api/estop/release first")
        goal = Goal(position=(req.position[0], req.position[1], req.position[2]), yaw=req.yaw)
        timeout = req.timeout_s or self.settings.goals.timeout_s
        rec, _ = self.goals.add(goal, name, req.queue, timeout, self._t)
        return rec

    def cancel_goal(self, goal_id: str) -> GoalRecord:
        return self.goals.cancel(goal_id, self._t)

    def estop(self) -> EstopResponse:
        """Engage the e-stop: brake safely, then hold; abort every goal."""
        aborted = self._engage_estop("e-stop")
        return EstopResponse(estop=True, aborted=aborted)

    def release_estop(self) -> EstopResponse:
        """Release the e-stop once the robot is at rest.

        A release while the braking ramp is still running waits for it (up to
        ``RELEASE_WAIT_S``): releasing mid-ramp would cut the ramp short and command zero at
        once, a step in velocity the ramp exists to avoid.

        Raises:
            ConflictError: the robot is still braking after ``RELEASE_WAIT_S``.
        """
        if self.estopped and self.running and not self._braked.wait(RELEASE_WAIT_S):
            raise ConflictError("the robot is still braking: release once it is at rest")
        with self._lock:
            self._estop = False
        return EstopResponse(estop=False)

    def _engage_estop(self, why: str) -> list[str]:
        with self._lock:
            self._estop = True
            self._braked.clear()
        return self.goals.end_all("aborted", why, self._t)

    def reset(self) -> ResetResponse:
        """Put the twin back at the scenario's start; cancels every goal.

        Raises:
            ConflictError: the bridge is a real robot.
        """
        if not self.bridge.simulated:
            raise ConflictError(f"reset needs the sim bridge; this service drives the "
                                f"{self.bridge.name} bridge")
        return self._in_loop(self._do_reset)

    def _do_reset(self) -> ResetResponse:
        state = self.bridge.reset()
        canceled = self.goals.end_all("canceled", "reset", self._t)
        self._drop_controller()
        self._last_cmd = Command.zero()
        self._last_acc = np.zeros(8)
        self._telemetry.reset()
        self._t = float(state.t)
        return ResetResponse(t=self._t, base_pose=[float(v) for v in state.base_pose],
                             q=[float(v) for v in state.q], canceled=canceled)

    def set_cup(self, cup: CupConfig) -> CupResponse:
        """Use a new cup in the twin and the controllers.

        Raises:
            ConflictError: a goal is pending or active.
        """
        self._require_running()
        if self.goals.has_unfinished():
            raise ConflictError("cannot change the cup while a goal is pending or active")
        applied = self._in_loop(lambda: self._do_set_cup(cup))
        return CupResponse(cup=cup, water_mass_kg=cup.water_mass, freeboard_m=cup.freeboard,
                           applied_to=applied)

    def _do_set_cup(self, cup: CupConfig) -> list[str]:
        self.bridge.set_cup(cup)
        self.controllers.set_cup(cup)
        self._safe_stop = self._make_safe_stop(cup)
        self._telemetry.set_cup(cup)
        self._drop_controller()
        self.cup = cup
        return (["bridge"] if self.bridge.simulated else []) + ["controllers", "telemetry"]

    def check_trajectory(self, req: TrajectoryCheckRequest) -> CheckResult:
        """The spill check of ``req`` with its cup, else the cup carried now. One check at a
        time, on a robot model of its own (never the control loop's).

        Raises:
            InvalidInputError: the check refuses the input (e.g. a cup without water).
        """
        with self._check_lock:
            if self._check_model is None:
                self._check_model = RobotModel(self.robot.config)
            try:
                return check_trajectory(req, robot=self._check_model, cup=req.cup or self.cup)
            except ValueError as exc:
                raise InvalidInputError(str(exc), field="cup" if "cup" in str(exc) else "body") \
                    from None

    def controller_availability(self) -> list[ControllerAvailability]:
        return self.controllers.availability()

    def health(self) -> HealthResponse:
        now = time.perf_counter()
        s = self.stats.summary(now)
        loop = LoopHealth(running=self.running, on_time=bool(s["on_time"]) and self.running,
                          rate_hz=self.settings.control_hz, measured_hz=s["measured_hz"],
                          late_ms_p95=s["late_ms_p95"], late_ms_max=s["late_ms_max"],
                          overruns=self.stats.overruns, ticks=self.stats.count)
        bs = self.bridge.status()
        message = self._fault or bs.message
        bridge = BridgeHealth(name=self.bridge.name, connected=bs.connected, ok=bs.ok,
                              message=message)
        viewer = self.viewer_health() if self.viewer_health else ViewerHealth(enabled=False)
        ok = loop.running and loop.on_time and bs.ok and not self._fault
        return HealthResponse(
            status="ok" if ok else "degraded", loop=loop, bridge=bridge, viewer=viewer,
            estop=self.estopped, default_controller=self.settings.controller,
            controllers=self.controllers.availability(), auth=self.settings.token is not None)

    def _require_running(self) -> None:
        if not self.running:
            raise UnavailableError("the control loop is not running")

    def _in_loop(self, fn: Callable[[], T]) -> T:
        """Run ``fn`` on the loop thread at the start of the next tick and return its result."""
        self._require_running()
        fut: Future = Future()
        self._requests.put((fn, fut))
        try:
            return fut.result(timeout=REQUEST_TIMEOUT_S)
        except FutureTimeout:
            raise UnavailableError("the control loop did not answer in time") from None

    # ----------------------------------------------------------------- the loop
    def _run(self) -> None:
        period = self.settings.control_period_s
        deadline = time.perf_counter()
        try:
            while not self._stop.is_set():
                now = time.perf_counter()
                late = max(0.0, now - deadline)
                self.stats.record(now, late)
                if late >= period:  # skip the deadlines already missed, never burst
                    deadline += math.floor(late / period) * period
                try:
                    self._tick(late)
                except Exception as exc:
                    self._on_fault(exc)
                deadline += period
                self._stop.wait(max(0.0, deadline - time.perf_counter()))
        finally:
            try:
                self.bridge.stop()
            except Exception:
                log.exception("stopping the robot")

    def _on_fault(self, exc: Exception) -> None:
        fault = f"control loop error: {type(exc).__name__}: {exc}"
        if fault != self._fault:  # log each new fault once, not at 100 Hz
            log.exception("control tick failed")
        self._fault = fault
        try:
            self.bridge.stop()
        except Exception:
            log.exception("stopping the robot after a fault")
        self._last_cmd = Command.zero()
        self._last_acc = np.zeros(8)
        self.goals.end_all("aborted", self._fault, self._t)
        self._drop_controller()

    def _serve_requests(self) -> None:
        while True:
            try:
                fn, fut = self._requests.get_nowait()
            except Empty:
                return
            if not fut.set_running_or_notify_cancel():
                continue
            try:
                fut.set_result(fn())
            except Exception as exc:
                fut.set_exception(exc)

    def _tick(self, late_s: float) -> None:
        self._serve_requests()
        reading = self.bridge.read()
        state = reading.state
        self._t = float(state.t)
        tray, water = self._telemetry.observe(reading)
        bs = self.bridge.status()
        if self._fault and bs.ok:
            self._fault = ""
        cmd = self._command(state, bs.ok, bs.message)
        if not cmd.is_finite():
            self._fail_active("solver", "controller returned a non-finite command")
            cmd = self._brake(state)
        self.bridge.send(cmd)
        dt = self.settings.control_period_s
        self._last_acc = (_nu(cmd) - _nu(self._last_cmd)) / dt
        self._last_cmd = cmd
        self._publish(reading, tray, water, bs, late_s)
        self.bridge.advance()

    def _command(self, state: RobotState, bridge_ok: bool, bridge_msg: str) -> Command:
        if not bridge_ok:  # the bridge holds the robot stopped itself
            self.goals.end_all("aborted", bridge_msg or "robot bridge not ok", self._t)
            self._drop_controller()
            self._braked.set()
            return Command.zero()
        if self.estopped:
            self._drop_controller()
            cmd = self._brake(state)
            if not (cmd.v or cmd.omega or np.any(cmd.dq)):
                self._braked.set()
            return cmd
        rec = self._sync_active(state)
        if rec is not None:
            self._supervise(rec, state)
        ctrl = self._ctrl
        if ctrl is None:
            self._info = ControllerInfo()
            return Command.zero()
        try:
            cmd = ctrl.step(state)
            self._info = ctrl.info
        except Exception as exc:
            log.exception("controller %s step", self._ctrl_name)
            self._fail_active("solver", f"{type(exc).__name__}: {exc}")
            self._drop_controller()
            return self._brake(state)
        if self._active_id is not None and self._info.status == "failed":
            self._fail_active("solver", self._info.message or "the controller failed")
            return self._brake(state)
        return cmd

    def _sync_active(self, state: RobotState) -> GoalRecord | None:
        """Follow the goal book: notice goals finished from outside, start the next one."""
        rec = self.goals.active()
        if self._active_id is not None and (rec is None or rec.id != self._active_id):
            self._hold(state)  # canceled or preempted: hold still
        if rec is None:
            rec = self.goals.activate_next(self._t)
            if rec is None:
                return None
        if rec.id == self._active_id:
            return rec
        ctrl = self.controllers.cached(rec.controller)
        if ctrl is None:
            self.goals.finish(rec.id, "failed", "solver",
                              f"controller {rec.controller} is not built", self._t)
            return None
        try:
            ctrl.set_goal(rec.goal, state)
        except Exception as exc:
            reason: FailReason = "unreachable" if isinstance(exc, ValueError) else "solver"
            self.goals.finish(rec.id, "failed", reason, f"{type(exc).__name__}: {exc}", self._t)
            return None
        self._ctrl, self._ctrl_name, self._active_id = ctrl, rec.controller, rec.id
        self._settled_since = None
        return rec

    def _supervise(self, rec: GoalRecord, state: RobotState) -> None:
        g, tol = rec.goal, self.settings.goals
        tele = self._telemetry
        dist = float(np.linalg.norm(tele.tray_position - np.asarray(g.position)))
        self.goals.set_distance(rec.id, dist)
        yaw_err = abs(_wrap(yaw_of(tele.R_world_tray) - g.yaw))
        # a controller that does not control the tray's yaw (rl) is judged on position
        yaw_ok = yaw_err <= tol.yaw_tol_rad or not getattr(self._ctrl, "controls_yaw", True)
        if dist <= tol.position_tol_m and yaw_ok and tele.tray_speed <= tol.settle_speed_mps:
            if self._settled_since is None:
                self._settled_since = self._t
            if self._t - self._settled_since >= tol.settle_s:
                self.goals.finish(rec.id, "reached", None,
                                  f"within {dist * 100:.1f} cm and {math.degrees(yaw_err):.1f} deg",
                                  self._t)
                self._hold(state)
                return
        else:
            self._settled_since = None
        if rec.started_t is not None and self._t - rec.started_t > rec.timeout_s:
            self.goals.finish(rec.id, "failed", "timeout",
                              f"not reached within {rec.timeout_s:g} s ({dist:.3f} m away)",
                              self._t)
            self._hold(state)

    def _fail_active(self, reason: FailReason, message: str) -> None:
        if self._active_id is not None:
            self.goals.finish(self._active_id, "failed", reason, message, self._t)
            self._active_id = None
            if self._ctrl is not None:
                try:
                    self._ctrl.set_goal(None, self._last_state())
                except Exception:
                    log.exception("holding after a failure")
                    self._drop_controller()

    def _hold(self, state: RobotState) -> None:
        """Keep the controller but give it no goal (it holds still)."""
        self._active_id = None
        if self._ctrl is not None:
            try:
                self._ctrl.set_goal(None, state)
            except Exception:
                log.exception("controller %s hold", self._ctrl_name)
                self._drop_controller()

    def _drop_controller(self) -> None:
        self._ctrl = None
        self._ctrl_name = None
        self._active_id = None
        self._info = ControllerInfo()

    def _last_state(self) -> RobotState:
        return self.bridge.read().state

    def _make_safe_stop(self, cup: CupConfig) -> SafeStop:
        """The e-stop's braking: every axis stops together, the tray decelerating along its own
        velocity within what friction and tipping allow the cup (``SafeStop``), each axis also
        within the deceleration the deployment allows (``settings.brake``)."""
        b = self.settings.brake
        base = LimitsConfig()
        acc = np.minimum(base.acceleration,
                         [b.base_linear_mps2, b.base_angular_radps2, *([b.arm_radps2] * 6)])
        limits = base.model_copy(update={"acceleration": tuple(float(a) for a in acc)})
        return SafeStop(self.robot, cup, NmpcConfig(limits=limits))

    def _brake(self, state: RobotState) -> Command:
        """One period of cup-safe, jerk-limited braking from the last command toward rest."""
        nu_last = _nu(self._last_cmd)
        nu, _, _ = self._safe_stop.step(np.asarray(state.base_pose, float),
                                        np.asarray(state.q, float), nu_last,
                                        self._last_acc, self.settings.control_period_s)
        # Braking never reverses an axis nor speeds it up: the jerk-limited landing may
        # overshoot zero by a few mm/s, which an e-stop must not turn into motion.
        nu = np.where(nu * nu_last <= 0.0, 0.0, np.sign(nu_last) * np.minimum(np.abs(nu),
                                                                              np.abs(nu_last)))
        return Command(float(nu[0]), float(nu[1]), np.asarray(nu[2:], float))

    def _publish(self, reading: BridgeReading, tray: TrayFrame, water: WaterFrame | None,
                 bs: BridgeStatus, late_s: float) -> None:
        rec = self.goals.active() or self.goals.latest()
        goal = GoalRef(id=rec.id, status=rec.status) if rec is not None else None
        bridge = BridgeHealth(name=self.bridge.name, connected=bs.connected, ok=bs.ok,
                              message=self._fault or bs.message)
        frame = self._telemetry.frame(
            reading, tray, water, info=self._info, controller=self._ctrl_name, goal=goal,
            estop=self.estopped, bridge=bridge, late_ms=late_s * 1e3,
            on_time=late_s < self.settings.control_period_s)
        with self._lock:
            self._frame = frame
