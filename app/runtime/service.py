"""The one object that runs the robot: the bridge, the closed loop on its fixed-rate thread, and
what routes may ask of them.

The loop ticks at ``control_hz`` (100 Hz) on the wall clock. Each tick: run the requests that
must touch the bridge or the loop (reset, payload, obstacles), read the bridge, follow motion
capture's tracks, then :meth:`sims.closed_loop.ClosedLoop.tick` computes the command (the same
tick as the headless runner's: goals, supervision, re-plans, obstacles, e-stop braking, a broken
command), send it, publish the frame (:class:`app.runtime.publisher.Publisher`), let the bridge
advance one period (the twin steps its physics: real-time paced). The loop never waits on a
client: routes, the WebSocket and the viewer only read the latest frame or queue a request.
Lateness of every tick is measured (:class:`LoopStats`). Should the tick itself fail, the robot
is stopped and every goal aborted.

Thread model: only the loop thread touches the bridge and the controller instances after start;
routes call the public methods from any thread. Controllers are built outside the loop
(:class:`app.controllers.ControllerPool`), which hands the loop built ones and, with
``settings.goal_planning`` ``process``, the goals' plans (:class:`app.controllers.PlanWorker`).
The loop's thread runs at ``settings.loop_niceness`` and, with ``settings.loop_scheduling``
``fifo``, under SCHED_FIFO (:mod:`app.runtime.priority`).
"""

from __future__ import annotations

import itertools
import logging
import math
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from queue import Empty, SimpleQueue
from typing import Any, Literal, TypeVar

import numpy as np

from sloshless.app.bridges.base import BridgeReading, BridgeStatus, RobotBridge
from sloshless.app.controllers import BuildWorker, ControllerPool, PlanWorker
from sloshless.app.errors import ConflictError, UnavailableError
from sloshless.app.goal_store import GoalStore
from sloshless.app.goals import GoalBook
from sloshless.app.loop_stats import LoopStats
from sloshless.app.recordings import RecordingDirectory
from sloshless.app.runtime.cargo import CargoMixin
from sloshless.app.runtime.obstacle_book import ObstacleBook, ObstacleRoutes
from sloshless.app.runtime.priority import (
    HELPERS_BELOW_LOOP,
    promote_threads,
    run_at_niceness,
    run_realtime,
)
from sloshless.app.runtime.publisher import Publisher
from sloshless.app.runtime.trajectories import TrajectoryChecks
from sloshless.app.schemas import (
    BridgeHealth,
    ControllerAvailability,
    EstopResponse,
    GoalRef,
    GoalRequest,
    GoalResponse,
    HealthResponse,
    LoopHealth,
    TelemetryFrame,
    TrayFrame,
    ViewerHealth,
    WaterFrame,
)
from sloshless.app.settings import Settings
from sloshless.app.telemetry import EncodedFrame, TelemetryBuilder
from sloshless.app.workspace import Workspace
from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Command, Goal, RobotState
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.robot_config import RobotConfig, default_robot_config
from sloshless.controller.trajectory_schema import TrajectoryCheckRequest
from sloshless.controller.trajectory_tracker import JointTrajectoryTracker
from sloshless.sims.closed_loop import ClosedLoop
from sloshless.sims.foxglove_scene import FoxgloveScene
from sloshless.sims.goal_queue import GoalRecord
from sloshless.sims.loop import Scene
from sloshless.sims.playback import ScenarioPlay

log = logging.getLogger(__name__)
T = TypeVar("T")

REQUEST_TIMEOUT_S = 10.0
RELEASE_WAIT_S = 3.0
STOP_JOIN_S = 5.0
#: With ``loop_scheduling: fifo``, the least the loop sleeps between two ticks, even when it
#: overruns, s: a real-time thread that never sleeps would hold its CPU from every other task.
MIN_REALTIME_SLEEP_S = 0.0005
#: With :attr:`Runtime.realtime_helpers`, how often the loop makes the process's threads started
#: since real-time tasks (:func:`app.runtime.priority.promote_threads`), ticks.
PROMOTE_EVERY_TICKS = 100
#: An executed trajectory's goal times out this long after the file's end and settle time, s.
EXECUTE_MARGIN_S = 10.0


class Runtime(CargoMixin, ObstacleRoutes, TrajectoryChecks):
    """Owns the bridge and the control loop.

    Args:
        settings: deployment settings.
        bridge: the robot (not yet connected).
        scene: the payload on the tray and what the controllers plan with (default: the default
            cup on a plain tray).
        robot_config: the robot's description (default: the shipped one).
        cup: shorthand for ``Scene.of(cup)``.
        recordings: where to record this run (None: no recording).
        store: the goal and e-stop database (None: goals are kept in memory only). Goals an
            earlier run left unfinished are marked aborted (``service restart``) and the last
            ``goals.history`` are listed again.
        build_worker: where controllers are built (None: on a thread of this process); closed
            with the runtime.
    """

    def __init__(self, settings: Settings, bridge: RobotBridge, scene: Scene | None = None,
                 robot_config: RobotConfig | None = None, cup: CupConfig | None = None,
                 recordings: RecordingDirectory | None = None,
                 store: GoalStore | None = None, build_worker: BuildWorker | None = None
                 ) -> None:
        self.settings = settings
        self.bridge = bridge
        scene = scene or Scene.of(cup)
        self.robot = RobotModel(robot_config or default_robot_config())
        self.workspace = Workspace.for_robot(self.robot, settings.arena)
        self.recordings = recordings
        self.publisher = Publisher(settings.telemetry_hz, settings.control_period_s, store)
        earlier: list[GoalResponse] = []
        first_id = 1
        if store is not None:
            store.abort_unfinished()
            earlier = store.load_goals(settings.goals.history)
            first_id = store.max_seq() + 1
        self.goals = GoalBook(settings.goals.history, listener=self.publisher.goal_changed,
                              earlier=earlier, first_id=first_id)
        planner = PlanWorker(self.robot.config) if settings.goal_planning == "process" else None
        self.controllers = ControllerPool(self.robot.config, scene, build_worker, planner)
        self.loop = ClosedLoop(self.robot, scene, self.controllers, self.goals,
                               criteria=settings.goals, control_dt=settings.control_period_s,
                               brake=settings.brake)
        self.obstacles = ObstacleBook(self.robot, bridge, self.loop)
        self.stats = LoopStats(settings.control_period_s)
        self.viewer_health: Callable[[], ViewerHealth] | None = None
        self._telemetry = TelemetryBuilder(self.robot, scene.payload)
        self._requests: SimpleQueue[tuple[Callable[[], Any], Future]] = SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._fault = ""
        self._scheduling: Literal["fifo", "other"] = "other"  # the loop thread's, once it runs
        #: the loop has this process to itself (``settings.loop_process``): with fifo
        #: scheduling its other Python threads run as real-time tasks too, below the loop's
        self.realtime_helpers = False
        self._warm_enabled = True
        self._play: ScenarioPlay | None = None
        self._init_checks()
        self._trajectory_ids = itertools.count(1)

    @property
    def scene(self) -> Scene:
        """The payload and obstacles now (the closed loop's)."""
        return self.loop.scene

    @property
    def _t(self) -> float:
        """The robot's clock at the last tick, s."""
        return self.loop.t

    # ----------------------------------------------------------------- lifecycle
    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def play(self, play: ScenarioPlay) -> None:
        """Play a scenario from the start (call before :meth:`start`): its goals are queued
        before the first tick, its controller built first, and its e-stop comes on time
        (:mod:`sims.playback`; ``sloshless serve --play``)."""
        self._play = play

    def start(self, warm_controller: bool = True) -> None:
        """Connect the bridge and start the loop (and, optionally, build the default controller
        in the background so the first goal starts at once, at start and after each new
        payload).

        Raises:
            UnavailableError: a scenario to play whose controller cannot be built.
        """
        self.bridge.connect()
        self._warm_enabled = warm_controller
        self.loop.t = float(self.bridge.read().state.t)
        if self.controllers.planner is not None and (warm_controller or self._play is not None):
            self.controllers.planner.start()  # spawned now, not for the first goal
        if self._play is not None:
            self.controllers.get(self._play.controller)
            self._play.queue_goals(self.goals, self.loop.t)
        if self.recordings is not None and self.publisher.recorder is None:
            self.publisher.start_recording(self.recordings.start({
                "bridge": self.bridge.name, "controller": self.settings.controller,
                "scenario": self.settings.scenario, "clock": "log_time: Unix time, ns; "
                "t fields: the robot's clock, s"},
                FoxgloveScene(self.robot, lambda: self.scene.payload)))
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)
        self._thread.start()
        if warm_controller:
            self._warm_in_background()

    def _warm_in_background(self) -> None:
        threading.Thread(target=self._warm, name="controller-warmup", daemon=True).start()

    def foreseen_controllers(self) -> list[str]:
        """The controllers goals will need, built at start-up and for each new payload
        (:meth:`start`): the default controller and the played scenario's, where they can be
        imported here. (Not the NMPC for the e-stop's stopping MPC where another controller
        is the default: braking falls back to cup-safe braking without it, and a build costs
        minutes of CPU on a cold cache.)"""
        names = [self.settings.controller]
        if self._play is not None:
            names.append(self._play.controller)
        return [n for n in dict.fromkeys(names)
                if any(a.name == n and a.available for a in self.controllers.availability())]

    def _warm(self) -> None:
        self.controllers.availability()  # imports each controller once (torch for rl)
        for name in self.foreseen_controllers():  # in order, in the build worker
            try:
                self.controllers.get(name)
            except Exception as exc:  # reported through health and on the first goal
                if self._stop.is_set():
                    return
                log.warning("controller %s not ready: %s", name, exc)

    def stop(self, brake_timeout_s: float = 2.0) -> None:
        """Brake the robot to rest, stop the loop, join it and close the bridge. Idempotent."""
        if self.running:
            self.loop.estop("service stopping")
            self.loop.braked.wait(brake_timeout_s)
            self._stop.set()
            self._thread.join(STOP_JOIN_S)
            if self._thread.is_alive():
                log.error("control loop did not stop within %.1f s", STOP_JOIN_S)
        self._thread = None
        try:
            self.bridge.stop()
        finally:
            self.bridge.close()
            self._close_records()
            if self.controllers.worker is not None:
                self.controllers.worker.close()
            if self.controllers.planner is not None:
                self.controllers.planner.close()
        log.info("robot stopped, control loop joined, %s bridge closed", self.bridge.name)

    def _close_records(self) -> None:
        if self.recordings is not None:
            self.recordings.stop()
        self.publisher.recorder = None
        if self.publisher.store is not None:
            self.publisher.store.close()

    # ----------------------------------------------------------------- frames
    def latest_frame(self) -> TelemetryFrame | None:
        return self.publisher.latest_frame()

    def latest_packet(self) -> EncodedFrame | None:
        return self.publisher.latest_packet()

    def subscribe_telemetry(self, listener: Callable[[EncodedFrame], None]) -> Callable[[], None]:
        return self.publisher.subscribe(listener)

    # ----------------------------------------------------------------- goals and e-stop
    @property
    def estopped(self) -> bool:
        return self.loop.estopped

    def submit_goal(self, req: GoalRequest) -> GoalRecord:
        """Validate and add a goal (preempting unless queued), at once: a controller not built
        yet is built beside the loop while the goal waits ``pending`` (it starts once built, or
        fails with the reason the build failed). Nothing changes on an error.

        Raises:
            ConflictError: e-stop engaged.
            InfeasibleGoalError: outside the workspace (the arena, below the floor, above the
                arm's reach, or inside the robot's base where it stands now).
            ControllerUnavailableError: the controller is unknown or cannot be imported here.
        """
        self._require_running()
        if self.estopped:
            raise ConflictError("e-stop engaged: POST /api/estop/release first")
        frame = self.latest_frame()
        base = (frame.base.x, frame.base.y, frame.base.yaw) if frame is not None else None
        self.workspace.check(req.position, base)
        name = req.controller or self.settings.controller
        self.controllers.prepare(name)  # built beside the loop, never in it nor here
        goal = Goal(position=(req.position[0], req.position[1], req.position[2]), yaw=req.yaw)
        timeout = req.timeout_s or self.settings.goals.timeout_s
        rec, _ = self.goals.add(goal, name, req.queue, timeout, self._t)
        return rec

    def execute_trajectory(self, req: TrajectoryCheckRequest,
                           timeout_s: float | None = None) -> GoalRecord:
        """Run ``req``'s trajectory on the robot through the loop, as a goal of its own: its
        controller is a :class:`JointTrajectoryTracker` of the file (velocity commands with
        feedback; supervised, e-stopped and recorded as every goal is), the goal where the
        file ends. It starts at once; its finished message says how closely it was followed.
        Nothing changes on an error.

        Args:
            req: the trajectory (checked for spills by the caller: ``POST
                /api/trajectories/execute``).
            timeout_s: the goal's timeout (default the file's duration, its settle time and
                :data:`EXECUTE_MARGIN_S`).

        Raises:
            ConflictError: e-stop engaged, a goal active or pending, or the robot not standing
                where the trajectory starts.
            InfeasibleGoalError: where it ends is outside the workspace.
        """
        self._require_running()
        if self.estopped:
            raise ConflictError("e-stop engaged: POST /api/estop/release first")
        busy = self.goals.active() or self.goals.next_pending()
        if busy is not None:
            raise ConflictError(f"goal {busy.id} is {busy.status}: cancel it first "
                                f"(DELETE /api/goals/{busy.id})")
        frame = self.latest_frame()
        if frame is None:
            raise ConflictError("no robot state yet: try again in a moment")
        state = RobotState(frame.t, np.array([frame.base.x, frame.base.y, frame.base.yaw]),
                           np.array([frame.base.v, frame.base.omega]), np.array(frame.arm.q),
                           np.array(frame.arm.dq))
        with self.check_robot() as robot:
            tracker = JointTrajectoryTracker(robot, req.joint_trajectory,
                                             self.settings.control_period_s)
            why = tracker.start_error(state)
            goal = tracker.final_goal(state.base_pose)
        if why is not None:
            raise ConflictError(why)
        self.workspace.check(goal.position, None)
        name = f"trajectory-{next(self._trajectory_ids)}"
        self.controllers.add_goal_controller(name, tracker)
        timeout = timeout_s or tracker.duration_s + req.options.settle_s + EXECUTE_MARGIN_S
        rec, _ = self.goals.add(goal, name, False, timeout, self._t)
        return rec

    def cancel_goal(self, goal_id: str) -> GoalRecord:
        return self.goals.cancel(goal_id, self._t)

    def estop(self) -> EstopResponse:
        """Engage the e-stop: brake safely, then hold; abort every goal."""
        aborted = self.loop.estop("e-stop")
        self.publisher.estop_event(True, "e-stop", self._t)
        return EstopResponse(estop=True, aborted=aborted)

    def emergency_stop_now(self) -> None:
        """Start braking at once (signal handlers call this before the orderly shutdown)."""
        self.loop.estop("service stopping")
        self.publisher.estop_event(True, "service stopping", self._t)

    def release_estop(self) -> EstopResponse:
        """Release the e-stop once the robot is at rest.

        A release while the braking ramp is still running waits for it (up to
        ``RELEASE_WAIT_S``): releasing mid-ramp would cut the ramp short and command zero at
        once, a step in velocity the ramp exists to avoid.

        Raises:
            ConflictError: the robot is still braking after ``RELEASE_WAIT_S``.
        """
        if self.estopped and self.running and not self.loop.braked.wait(RELEASE_WAIT_S):
            raise ConflictError("the robot is still braking: release once it is at rest")
        if self.loop.release():
            self.publisher.estop_event(False, "released", self._t)
        return EstopResponse(estop=False)

    # ----------------------------------------------------------------- health
    def controller_availability(self) -> list[ControllerAvailability]:
        return self.controllers.availability()

    def health(self) -> HealthResponse:
        now = time.perf_counter()
        s = self.stats.summary(now)
        loop = LoopHealth(running=self.running, on_time=bool(s["on_time"]) and self.running,
                          rate_hz=self.settings.control_hz, measured_hz=s["measured_hz"],
                          late_ms_p95=s["late_ms_p95"], late_ms_max=s["late_ms_max"],
                          overruns=self.stats.overruns, ticks=self.stats.count,
                          since_start=self.stats.since_start(), scheduling=self._scheduling)
        bs = self.bridge.status()
        bridge = BridgeHealth(name=self.bridge.name, connected=bs.connected, ok=bs.ok,
                              message=self._fault or bs.message)
        viewer = self.viewer_health() if self.viewer_health else ViewerHealth(enabled=False)
        mocap = self.bridge.tracks()
        ok = loop.running and loop.on_time and bs.ok and not self._fault \
            and all(t.state == "ok" for t in mocap)
        return HealthResponse(
            status="ok" if ok else "degraded", loop=loop, bridge=bridge, viewer=viewer,
            estop=self.estopped, default_controller=self.settings.controller,
            controllers=self.controllers.availability(), auth=self.settings.token is not None,
            mocap=mocap)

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
        run_at_niceness(self.settings.loop_niceness)
        realtime = (self.settings.loop_scheduling == "fifo"
                    and run_realtime(self.settings.loop_rt_priority))
        self._scheduling = "fifo" if realtime else "other"
        # a real-time thread that overruns would hold its CPU from every ordinary task: it
        # sleeps a little between ticks even then
        least_sleep = MIN_REALTIME_SLEEP_S if realtime else 0.0
        promote = realtime and self.realtime_helpers
        ticks = 0
        period = self.settings.control_period_s
        deadline = time.perf_counter()
        try:
            while not self._stop.is_set():
                now = time.perf_counter()
                late = max(0.0, now - deadline)
                self.stats.record(now, late)
                if late >= period:  # skip the deadlines already missed, never burst
                    deadline += math.floor(late / period) * period
                if promote and ticks % PROMOTE_EVERY_TICKS == 0:  # threads started since
                    promote_threads(self.settings.loop_rt_priority - HELPERS_BELOW_LOOP)
                ticks += 1
                try:
                    self._tick(late)
                except Exception as exc:
                    self._on_fault(exc)
                deadline += period
                self._stop.wait(max(least_sleep, deadline - time.perf_counter()))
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
        self.publisher.note_fault("loop", fault, self._t)
        try:
            self.bridge.stop()
        except Exception:
            log.exception("stopping the robot after a fault")
        self.loop.abort(self._fault)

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
        self.loop.t = float(state.t)
        if reading.obstacles is not None:
            self.obstacles.track(reading.obstacles)
        tray, water = self._telemetry.observe(reading)
        bs = self.bridge.status()
        if self._fault and bs.ok:
            self._fault = ""
        if bs.ok and not self._fault:
            self.publisher.note_fault("bridge", "", self._t)
        elif not bs.ok:
            self.publisher.note_fault("bridge", bs.message or "robot bridge not ok", self._t)
        if self._play is not None and self._play.before_tick(self.loop, self._t):
            self.publisher.estop_event(True, "e-stop (scenario)", self._t)
        if bs.ok:
            cmd = self.loop.tick(state)
            source = self.loop.source
        else:  # the bridge holds the robot stopped itself
            self.loop.abort(bs.message or "robot bridge not ok")
            cmd, source = Command.zero(self.robot.n_arm), "zero"
        self.bridge.send(cmd)
        self.publisher.command(self._t, cmd, source)
        self._publish(reading, tray, water, bs, late_s)
        self.bridge.advance()
        if bs.ok:
            self.loop.prepare()  # the next tick's work that needs no measurement

    def _publish(self, reading: BridgeReading, tray: TrayFrame, water: WaterFrame | None,
                 bs: BridgeStatus, late_s: float) -> None:
        rec = self.goals.active() or self.goals.latest()
        goal = GoalRef(id=rec.id, status=rec.status) if rec is not None else None
        bridge = BridgeHealth(name=self.bridge.name, connected=bs.connected, ok=bs.ok,
                              message=self._fault or bs.message)
        self.publisher.publish(self._telemetry.frame(
            reading, tray, water, info=self.loop.info, controller=self.loop.controller_name,
            preparing=self.loop.preparing,
            goal=goal, estop=self.estopped, bridge=bridge, late_ms=late_s * 1e3,
            on_time=late_s < self.settings.control_period_s,
            obstacles=self.obstacles.frames(reading.state)))
