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

Records: with a :class:`app.recordings.RecordingDirectory` the runtime records this run to MCAP
(telemetry frames at the telemetry rate, every command sent, goal changes, e-stops, faults, the
controller's predicted path; :mod:`sims.record_messages`), and with a
:class:`app.goal_store.GoalStore` the goal history and e-stop events go to SQLite. Both only
queue from the loop: their writer threads do the encoding and the disk.

The loop is :mod:`sims.loop`'s, as in the headless runner: controllers are built from the
:class:`sims.loop.Scene` (planning with its model payload: the contact friction the twin has),
and goals are judged by :class:`sims.loop.GoalSupervisor` on the kinematics of the measured
state with ``settings.goals`` (:class:`sims.loop.ReachCriteria`, the runner's thresholds).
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
from app.errors import ConflictError, InvalidInputError, NotFoundError, UnavailableError
from app.goal_store import GoalStore
from app.goals import GoalBook, GoalRecord
from app.loop_stats import LoopStats
from app.recordings import RecordingDirectory
from app.schemas import (
    BridgeHealth,
    ControllerAvailability,
    CupResponse,
    EstopResponse,
    FailReason,
    GoalRef,
    GoalRequest,
    GoalResponse,
    HealthResponse,
    LoopHealth,
    ObstacleFrame,
    ObstaclesResponse,
    ResetResponse,
    TelemetryFrame,
    TrayFrame,
    ViewerHealth,
    WaterFrame,
    payload_error_field,
)
from app.settings import Settings
from app.telemetry import EncodedFrame, TelemetryBuilder
from app.workspace import Workspace
from controller.cup import CupConfig
from controller.interface import Command, Controller, ControllerInfo, Goal, RobotState
from controller.kinematics import RobotModel
from controller.nmpc import NmpcController
from controller.nmpc.config import LimitsConfig, NmpcConfig
from controller.nmpc.safe_stop import SafeStop
from controller.obstacles import MAX_SCENE_OBSTACLES, Obstacle, ObstacleError, parse_obstacles
from controller.payload import Payload, as_payload
from controller.robot_config import RobotConfig, default_robot_config
from controller.robot_spheres import robot_spheres, sphere_centres
from controller.trajectory_check import check_trajectory
from controller.trajectory_schema import CheckResult, TrajectoryCheckRequest
from sims import record_messages as topics
from sims.loop import GoalSupervisor, Scene, feed_obstacles, observe, replan, tell_tolerance
from sims.recording import McapRecorder, model_schema

log = logging.getLogger(__name__)
T = TypeVar("T")

REQUEST_TIMEOUT_S = 10.0
RELEASE_WAIT_S = 3.0
STOP_JOIN_S = 5.0


def _nu(cmd: Command) -> np.ndarray:
    """The generalized velocity ``(v, omega, dq1..dq6)`` of a command."""
    return np.array([cmd.v, cmd.omega, *np.asarray(cmd.dq, float)], dtype=float)


class Runtime:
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
    """

    def __init__(self, settings: Settings, bridge: RobotBridge, scene: Scene | None = None,
                 robot_config: RobotConfig | None = None, cup: CupConfig | None = None,
                 recordings: RecordingDirectory | None = None,
                 store: GoalStore | None = None) -> None:
        self.settings = settings
        self.bridge = bridge
        self.scene = scene or Scene.of(cup)
        #: the scenario's own obstacles: a reset starts their motions over (`_do_reset`)
        self._scenario_obstacles = tuple(self.scene.obstacles)
        self.robot = RobotModel(robot_config or default_robot_config())
        self.workspace = Workspace.for_robot(self.robot, settings.arena)
        self.recordings = recordings
        self.store = store
        self.recorder: McapRecorder | None = None
        earlier: list[GoalResponse] = []
        first_id = 1
        if store is not None:
            store.abort_unfinished()
            earlier = store.load_goals(settings.goals.history)
            first_id = store.max_seq() + 1
        self.goals = GoalBook(settings.goals.history, listener=self._goal_changed,
                              earlier=earlier, first_id=first_id)
        self.controllers = ControllerPool(self.robot.config, self.scene)
        self.stats = LoopStats(settings.control_period_s)
        self.viewer_health: Callable[[], ViewerHealth] | None = None
        self._telemetry = TelemetryBuilder(self.robot, self.payload)
        self._supervisor = GoalSupervisor(settings.goals)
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
        self._safe_stop = self._make_safe_stop(self.scene.model)
        self._spheres = robot_spheres(self.robot, self.scene.payload)
        #: the NMPC stopping the robot (its stopping MPC) during an e-stop, if there is one
        self._stopper: NmpcController | None = None
        self._stop_tried = False
        self._ctrl: Controller | None = None
        self._ctrl_name: str | None = None
        self._active_id: str | None = None
        self._info = ControllerInfo()
        self._fault = ""
        self._check_lock = threading.Lock()
        self._check_model: RobotModel | None = None
        self._warm_enabled = True
        self._packet: EncodedFrame | None = None
        self._packet_listeners: list[Callable[[EncodedFrame], None]] = []
        self._packet_period_s = 1.0 / settings.telemetry_hz
        self._next_packet = 0.0  # perf_counter time of the next telemetry frame: the first tick
        self._cmd_source = "zero"
        self._fault_noted = ""
        self._fault_source = ""

    @property
    def payload(self) -> Payload:
        """The objects on the tray now (the truth the twin simulates)."""
        return self.scene.payload

    @property
    def cup(self) -> CupConfig:
        """The first object as a cup (the one-cup view of ``/api/cup``)."""
        return self.scene.payload.first_cup()

    # ----------------------------------------------------------------- lifecycle
    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, warm_controller: bool = True) -> None:
        """Connect the bridge and start the loop (and, optionally, build the default controller
        in the background so the first goal starts at once, at start and after each new
        payload)."""
        self.bridge.connect()
        self._warm_enabled = warm_controller
        self._t = float(self.bridge.read().state.t)
        if self.recordings is not None and self.recorder is None:
            self.recorder = self.recordings.start({
                "bridge": self.bridge.name, "controller": self.settings.controller,
                "scenario": self.settings.scenario, "clock": "log_time: Unix time, ns; "
                "t fields: the robot's clock, s"})
            self.recorder.add_channel(topics.TELEMETRY, "sloshless.TelemetryFrame",
                                      model_schema(TelemetryFrame))
            topics.declare_event_channels(self.recorder)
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
            self._close_records()
        log.info("robot stopped, control loop joined, %s bridge closed", self.bridge.name)

    def _close_records(self) -> None:
        if self.recordings is not None:
            self.recordings.stop()
        self.recorder = None
        if self.store is not None:
            self.store.close()

    # ----------------------------------------------------------------- records
    def _record(self, topic: str, message, t_ns: int | None = None) -> None:
        rec = self.recorder
        if rec is not None:
            rec.log(topic, message, time.time_ns() if t_ns is None else t_ns)

    def _goal_changed(self, goal: GoalResponse) -> None:
        """The goal book's listener (its lock held): queue the change for the database and the
        recording."""
        if self.store is not None:
            self.store.save_goal(goal)
        self._record(topics.GOALS, lambda: topics.GoalEventMsg(
            t=goal.finished_t if goal.finished_t is not None else
            (goal.started_t if goal.started_t is not None else goal.created_t),
            id=goal.id, status=goal.status, reason=goal.reason, message=goal.message,
            position=goal.position, yaw=goal.yaw, controller=goal.controller))

    def _estop_event(self, engaged: bool, reason: str) -> None:
        t = self._t
        if self.store is not None:
            self.store.add_estop(engaged, reason, t)
        self._record(topics.ESTOP, topics.EstopMsg(t=t, engaged=engaged, reason=reason))

    def _note_fault(self, source: str, message: str) -> None:
        """Record a fault when it appears, changes or clears (not every tick)."""
        if message == self._fault_noted:
            return
        if not message:  # cleared: say what cleared
            source, message_cleared = self._fault_source, self._fault_noted
        else:
            self._fault_source, message_cleared = source, ""
        self._fault_noted = message
        self._record(topics.FAULTS, topics.FaultMsg(t=self._t, active=bool(message),
                                                    source=source,
                                                    message=message or message_cleared))

    def latest_packet(self) -> EncodedFrame | None:
        """The latest frame published at the telemetry rate (with its JSON, encoded once)."""
        with self._lock:
            return self._packet

    def subscribe_telemetry(self, listener: Callable[[EncodedFrame], None]) -> Callable[[], None]:
        """Call ``listener`` (on the loop thread: it must only hand the packet on) with each
        frame published at the telemetry rate; returns the function that unsubscribes."""
        with self._lock:
            self._packet_listeners = [*self._packet_listeners, listener]

        def unsubscribe() -> None:
            with self._lock:
                self._packet_listeners = [f for f in self._packet_listeners if f is not listener]

        return unsubscribe

    def emergency_stop_now(self) -> None:
        """Start braking at once (signal handlers call this before the orderly shutdown)."""
        self._engage_estop("service stopping")
        self._estop_event(True, "service stopping")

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
            InfeasibleGoalError: outside the workspace (the arena, below the floor, above the
                arm's reach, or inside the robot's base where it stands now).
            ControllerUnavailableError / UnavailableError: the controller cannot be used.
        """
        self._require_running()
        if self.estopped:
            raise ConflictError("e-stop engaged: POST /api/estop/release first")
        frame = self.latest_frame()
        base = (frame.base.x, frame.base.y, frame.base.yaw) if frame is not None else None
        self.workspace.check(req.position, base)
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
        self._estop_event(True, "e-stop")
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
            was, self._estop = self._estop, False
        if was:
            self._estop_event(False, "released")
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
        t_before = self._t
        state = self.bridge.reset()
        canceled = self.goals.end_all("canceled", "reset", self._t)
        self._drop_controller()
        self._last_cmd = Command.zero()
        self._last_acc = np.zeros(8)
        self._telemetry.reset()
        self._t = float(state.t)
        kept, removed = self._obstacles_after_reset(t_before - self._t, state)
        if kept != self.scene.obstacles:
            self.bridge.set_obstacles(kept)
            self.scene = self.scene.with_obstacles(kept)
        return ResetResponse(t=self._t, base_pose=[float(v) for v in state.base_pose],
                             q=[float(v) for v in state.q], canceled=canceled,
                             obstacles_removed=removed)

    def _obstacles_after_reset(self, dt: float, state: RobotState
                               ) -> tuple[tuple[Obstacle, ...], list[str]]:
        """The obstacles on the clock the reset restarted (``dt`` s back): the scenario's own, as
        it lists them, start over with it; the ones added or changed since (REST, the 3D view)
        stay where they are and move on as they were moving (:meth:`Obstacle.rebased`). One of
        those the robot, back at its start, would be inside is removed (named in the reply)."""
        kept, removed = [], []
        for ob in self.scene.obstacles:
            if ob in self._scenario_obstacles:
                kept.append(ob)
                continue
            ob = ob.rebased(dt)
            if self._robot_inside(ob, state) is None:
                kept.append(ob)
            else:
                removed.append(ob.name)
        return tuple(kept), removed

    def _robot_inside(self, ob: Obstacle, state: RobotState) -> str | None:
        """The name of a covering sphere of the robot (in ``state``) inside ``ob``, or None."""
        centres = sphere_centres(self.robot, self._spheres, state.base_pose, state.q)
        for sp, c in zip(self._spheres, centres, strict=True):
            if ob.distance(c, state.t) < sp.radius:
                return sp.name
        return None

    def set_cup(self, cup: CupConfig) -> CupResponse:
        """Carry one cup (a one-object payload at the tray origin): :meth:`set_payload`.

        Raises:
            ConflictError: a goal is pending or active.
            InvalidInputError: the cup does not fit on the tray.
        """
        applied = self.set_payload(Payload.from_cup(cup))
        return CupResponse(cup=cup, water_mass_kg=cup.water_mass, freeboard_m=cup.freeboard,
                           applied_to=applied)

    def set_payload(self, payload: Payload) -> list[str]:
        """Carry ``payload`` from now on: the twin (sim bridge), the controllers (rebuilt on the
        next goal, planning with the scene's model of it), the safe stop and the telemetry.
        Nothing changes on an error.

        Returns:
            What it was applied to.

        Raises:
            ConflictError: a goal is pending or active.
            InvalidInputError: the payload does not fit on this robot's tray.
        """
        self._require_running()
        self._no_goal_unfinished()
        tray = self.robot.config.tray.size
        try:
            payload.check((tray[0], tray[1]))
        except ValueError as exc:
            field, reason = payload_error_field(str(exc), list(payload.objects))
            raise InvalidInputError(reason, field=field) from None
        applied = self._in_loop(lambda: self._do_set_payload(payload))
        # a new payload is a new NMPC (compiled once per payload geometry, tens of seconds cold):
        # build the default controller now, in the background, so the next goal starts at once
        if self._warm_enabled:
            threading.Thread(target=self._warm, name="controller-warmup", daemon=True).start()
        return applied

    def _no_goal_unfinished(self) -> None:
        if self.goals.has_unfinished():
            raise ConflictError("cannot change the payload while a goal is pending or active")

    def _do_set_payload(self, payload: Payload) -> list[str]:
        self._no_goal_unfinished()  # again on the loop thread: a goal may have come in between
        scene = self.scene.with_payload(payload)
        self.bridge.set_payload(payload)
        self.controllers.set_scene(scene)
        self._safe_stop = self._make_safe_stop(scene.model)
        self._telemetry.set_payload(payload)
        self._drop_controller()
        self.scene = scene
        self._spheres = robot_spheres(self.robot, payload)
        return (["bridge"] if self.bridge.simulated else []) + ["controllers", "telemetry"]

    def check_trajectory(self, req: TrajectoryCheckRequest) -> CheckResult:
        """The spill check of ``req`` with its payload (or cup), else the payload carried now, as
        the controllers model it (the tray contacts' friction scaled as the scene's, either way).
        One check at a time, on a robot model of its own (never the control loop's).

        Raises:
            InvalidInputError: the check refuses the input (e.g. a payload off the tray).
        """
        with self._check_lock:
            if self._check_model is None:
                self._check_model = RobotModel(self.robot.config)
            given = req.payload or req.cup
            try:
                payload = (self.scene.model if given is None else
                           as_payload(given).with_tray_friction(self.scene.tray_friction))
                return check_trajectory(req, robot=self._check_model, payload=payload)
            except ValueError as exc:
                msg = str(exc).removeprefix("payload: ")
                if msg.startswith("payload["):
                    objects = list(req.payload.objects) if req.payload is not None else []
                    field, reason = payload_error_field(msg, objects)
                    raise InvalidInputError(reason, field=field.replace("objects", "payload", 1))\
                        from None
                raise InvalidInputError(str(exc), field="cup" if "cup" in str(exc) else "body") \
                    from None

    # ----------------------------------------------------------------- obstacles
    def obstacles_response(self, applied: list[str] | None = None) -> ObstaclesResponse:
        """The obstacles now (their motion in bridge time)."""
        return ObstaclesResponse(obstacles=list(self.scene.obstacles), t=self._t,
                                 applied_to=applied or [])

    def add_obstacle(self, ob: Obstacle) -> ObstaclesResponse:
        """Add ``ob`` (its ``launch_t`` counted from now).

        Raises:
            InvalidInputError: its name is taken, too many obstacles, or the robot is in it.
            ConflictError: its name is a motion-capture track's.
        """
        self._require_running()
        self._not_tracked(ob.name)
        return self._in_loop(lambda: self._change_obstacles(lambda obs: [*obs, self._now(ob)]))

    def put_obstacle(self, name: str, ob: Obstacle) -> ObstaclesResponse:
        """Replace (or add) the obstacle called ``name`` by ``ob`` (moved, reshaped, thrown;
        ``launch_t`` counted from now).

        Raises:
            InvalidInputError: ``ob.name`` is not ``name``, or as :meth:`add_obstacle`.
            ConflictError: ``name`` is a motion-capture track's (its poses place it).
        """
        self._require_running()
        self._not_tracked(name)
        if ob.name != name:
            raise InvalidInputError(f"the body's name {ob.name!r} is not the path's {name!r}",
                                    field="name")

        def change(obs: list[Obstacle]) -> list[Obstacle]:
            new = self._now(ob)
            out = [new if o.name == name else o for o in obs]
            return out if any(o.name == name for o in obs) else [*out, new]

        return self._in_loop(lambda: self._change_obstacles(change))

    def delete_obstacle(self, name: str) -> ObstaclesResponse:
        """Remove the obstacle called ``name``.

        Raises:
            NotFoundError: no such obstacle.
            ConflictError: it is a motion-capture track (stale tracks are kept on purpose).
        """
        self._require_running()
        self._not_tracked(name)
        if all(o.name != name for o in self.scene.obstacles):
            raise NotFoundError(f"no obstacle named {name!r}")
        return self._in_loop(
            lambda: self._change_obstacles(lambda obs: [o for o in obs if o.name != name]))

    def _not_tracked(self, name: str) -> None:
        if name in self._tracked_names():
            raise ConflictError(f"obstacle {name!r} is tracked by motion capture "
                                "(rosbridge.mocap.obstacles): its poses place it")

    def _tracked_names(self) -> set[str]:
        return {t.name for t in self.bridge.tracks()}

    def tracked_obstacle_names(self) -> set[str]:
        """The obstacles motion capture places (REST and the 3D view cannot move them)."""
        return self._tracked_names()

    def _now(self, ob: Obstacle) -> Obstacle:
        return ob.model_copy(update={"launch_t": ob.launch_t + self._t})

    def _change_obstacles(self, change: Callable[[list[Obstacle]], list[Obstacle]]
                          ) -> ObstaclesResponse:
        """On the loop thread: the new list validated (one line naming the obstacle and the
        field), refused if the robot is inside one now; applied to the twin and the controllers
        (which see them every tick). Nothing changes on an error."""
        try:
            new = parse_obstacles(change(list(self.scene.obstacles)))
        except ObstacleError as exc:
            raise InvalidInputError(str(exc), field="obstacles") from None
        unseen = self._tracked_names() - {o.name for o in new}  # their places are kept free
        if len(new) + len(unseen) > MAX_SCENE_OBSTACLES:
            raise InvalidInputError(f"obstacles: at most {MAX_SCENE_OBSTACLES}, and "
                                    f"{len(unseen)} more are tracked by motion capture (not "
                                    "seen yet)", field="obstacles")
        state = self._last_state()
        for i, ob in enumerate(new):
            inside = self._robot_inside(ob, state)
            if inside is not None:
                raise InvalidInputError(f"obstacles[{i}] ({ob.name}): position: the robot "
                                        f"is inside it now ({inside})", field="position")
        try:
            self._apply_obstacles(tuple(new))
        except ValueError as exc:
            raise InvalidInputError(str(exc), field="obstacles") from None
        applied = (["bridge"] if self.bridge.simulated else []) + ["controllers", "telemetry"]
        return self.obstacles_response(applied)

    def _apply_obstacles(self, obstacles: tuple[Obstacle, ...]) -> None:
        """On the loop thread: the one place the scene's obstacles change (REST and motion
        capture): the twin's bodies (sim bridge), then the scene the controllers are fed from
        every tick and the telemetry draws."""
        self.bridge.set_obstacles(obstacles)
        self.scene = self.scene.with_obstacles(obstacles)

    def _track_obstacles(self, tracked: tuple[Obstacle, ...]) -> None:
        """The bridge's tracked obstacles (motion capture) replace the scene's of the same
        names, the others stay; a new track is added. Unchanged ones change nothing."""
        current = self.scene.obstacles
        by_name = {o.name: o for o in tracked}
        if all(by_name.get(o.name, o) is o for o in current) and \
                len(by_name.keys() - {o.name for o in current}) == 0:
            return
        new = [by_name.pop(o.name, o) for o in current]
        new += list(by_name.values())
        if len(new) > MAX_SCENE_OBSTACLES:  # the REST refuses to fill tracked slots: not here
            log.error("%d obstacles, more than %d: the last tracked ones are left out", len(new),
                      MAX_SCENE_OBSTACLES)
            new = new[:MAX_SCENE_OBSTACLES]
        self._apply_obstacles(tuple(new))

    def _obstacle_frames(self, state: RobotState) -> list[ObstacleFrame]:
        obstacles = self.scene.obstacles
        if not obstacles:
            return []
        centres = sphere_centres(self.robot, self._spheres, state.base_pose, state.q)
        t = float(state.t)
        out = []
        for ob in obstacles:
            clearance = min(ob.distance(c, t) - sp.radius
                            for sp, c in zip(self._spheres, centres, strict=True))
            out.append(ObstacleFrame(
                name=ob.name, shape=ob.shape, position=ob.position_at(t).tolist(),
                velocity=ob.velocity_at(t).tolist(), radius=ob.radius, height=ob.height,
                size=list(ob.size) if ob.size else None, clearance_m=float(clearance)))
        return out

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
        self._note_fault("loop", fault)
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
        if reading.obstacles is not None:
            self._track_obstacles(reading.obstacles)
        tray, water = self._telemetry.observe(reading)
        bs = self.bridge.status()
        if self._fault and bs.ok:
            self._fault = ""
        if bs.ok and not self._fault:
            self._note_fault("bridge", "")
        elif not bs.ok:
            self._note_fault("bridge", bs.message or "robot bridge not ok")
        cmd = self._command(state, bs.ok, bs.message)
        if not cmd.is_finite():
            self._fail_active("solver", "controller returned a non-finite command")
            cmd = self._brake(state)
            self._cmd_source = "brake"
        self.bridge.send(cmd)
        if self.recorder is not None:
            sent = Command(cmd.v, cmd.omega, np.array(cmd.dq, float))  # the controller's may
            t, source = self._t, self._cmd_source                     # reuse its array
            self._record(topics.COMMANDS, lambda: topics.command_msg(t, sent, source))
        dt = self.settings.control_period_s
        self._last_acc = (_nu(cmd) - _nu(self._last_cmd)) / dt
        self._last_cmd = cmd
        self._publish(reading, tray, water, bs, late_s)
        self.bridge.advance()

    def _command(self, state: RobotState, bridge_ok: bool, bridge_msg: str) -> Command:
        self._cmd_source = "zero"
        if not bridge_ok:  # the bridge holds the robot stopped itself
            self.goals.end_all("aborted", bridge_msg or "robot bridge not ok", self._t)
            self._drop_controller()
            self._braked.set()
            return Command.zero()
        if self.estopped:
            if self._stopper is None and not self._stop_tried:
                self._stopper = self._start_stop(state)
            self._drop_controller()
            self._cmd_source = "brake"
            cmd = self._brake(state)
            if not (cmd.v or cmd.omega or np.any(cmd.dq)):
                self._braked.set()
            return cmd
        self._stopper, self._stop_tried = None, False
        rec = self._sync_active(state)
        if rec is not None:
            self._supervise(rec, state)
        ctrl = self._ctrl
        if ctrl is None:
            self._info = ControllerInfo()
            return Command.zero()
        self._cmd_source = self._ctrl_name or "controller"
        if self._active_id is None:
            self._cmd_source = "hold"
        try:
            goal = rec.goal if rec is not None and self._active_id == rec.id else None
            if feed_obstacles(ctrl, self.scene.observed_obstacles(float(state.t)), goal, state):
                log.info("goal %s: a static obstacle blocks the base path: re-planned", rec.id)
            cmd = ctrl.step(state)
            self._info = ctrl.info
        except Exception as exc:
            log.exception("controller %s step", self._ctrl_name)
            self._fail_active("solver", f"{type(exc).__name__}: {exc}")
            self._drop_controller()
            self._cmd_source = "brake"
            return self._brake(state)
        if self._active_id is not None and self._info.status == "failed":
            self._fail_active("solver", self._info.message or "the controller failed")
            self._cmd_source = "brake"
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
            tell_tolerance(ctrl, self._supervisor.criteria)
            ctrl.set_goal(rec.goal, state)
        except Exception as exc:
            reason: FailReason = "unreachable" if isinstance(exc, ValueError) else "solver"
            self.goals.finish(rec.id, "failed", reason, f"{type(exc).__name__}: {exc}", self._t)
            return None
        self._ctrl, self._ctrl_name, self._active_id = ctrl, rec.controller, rec.id
        self._supervisor.start(rec.goal, rec.started_t if rec.started_t is not None else self._t,
                               rec.timeout_s, bool(getattr(ctrl, "controls_yaw", True)))
        return rec

    def _supervise(self, rec: GoalRecord, state: RobotState) -> None:
        check = self._supervisor.check(observe(self.robot, state))
        self.goals.set_distance(rec.id, check.pos_err_m)
        if check.verdict == "reached":
            self.goals.finish(rec.id, "reached", None,
                              f"within {check.pos_err_m * 100:.1f} cm and "
                              f"{check.yaw_err_deg:.1f} deg, at rest", self._t)
            self._hold(state)
        elif check.verdict == "stalled" and self._ctrl is not None:
            log.warning("goal %s stalled %.3f m away (tilt %.1f deg): re-planning", rec.id,
                        check.pos_err_m, check.tilt_deg)
            try:
                replan(self._ctrl, rec.goal, state)
            except Exception as exc:
                self._fail_active("solver", f"re-plan after a stall: {type(exc).__name__}: {exc}")
        elif check.verdict == "timeout":
            self.goals.finish(rec.id, "failed", "timeout",
                              f"not reached within {rec.timeout_s:g} s "
                              f"({check.pos_err_m:.3f} m away)", self._t)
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

    def _make_safe_stop(self, payload: Payload) -> SafeStop:
        """The e-stop's braking: every axis stops together, the tray decelerating along its own
        velocity within what friction and tipping allow the cup (``SafeStop``), each axis also
        within the deceleration the deployment allows (``settings.brake``)."""
        b = self.settings.brake
        base = LimitsConfig()
        acc = np.minimum(base.acceleration,
                         [b.base_linear_mps2, b.base_angular_radps2, *([b.arm_radps2] * 6)])
        limits = base.model_copy(update={"acceleration": tuple(float(a) for a in acc)})
        return SafeStop(self.robot, payload, NmpcConfig(limits=limits))

    def _start_stop(self, state: RobotState) -> NmpcController | None:
        """Start the e-stop's stopping MPC (:mod:`controller.nmpc.stop`) on the NMPC: the active
        controller if it is the NMPC (its own command chain), else the built NMPC from the last
        command; within the deployment's braking limits (``settings.brake``). ``None`` when no
        NMPC is built (the proportional braking of :meth:`_brake` stops the robot)."""
        self._stop_tried = True
        active = self._ctrl if isinstance(self._ctrl, NmpcController) else None
        ctrl = active or self.controllers.cached("nmpc")
        if not isinstance(ctrl, NmpcController):
            return None
        b = self.settings.brake
        acc_limit = np.array([b.base_linear_mps2, b.base_angular_radps2, *([b.arm_radps2] * 6)])
        try:
            if active is not None:
                ctrl.emergency_stop(state, acc_limit=acc_limit)
            else:
                ctrl.emergency_stop(state, _nu(self._last_cmd), self._last_acc, acc_limit)
        except Exception:
            log.exception("starting the stopping MPC")
            return None
        return ctrl

    def _brake(self, state: RobotState) -> Command:
        """One period of the stop: the stopping MPC where there is one (e-stop), else cup-safe,
        jerk-limited proportional braking from the last command toward rest."""
        if self._stopper is not None:
            try:
                cmd = self._stopper.step(state)
                nu = _nu(cmd)
                if np.all(np.isfinite(nu)):
                    # the base never reverses past rest (the stop's own rule, again here)
                    last = _nu(self._last_cmd)
                    nu[:2] = np.where(nu[:2] * last[:2] < 0.0, 0.0, nu[:2])
                    return Command(float(nu[0]), float(nu[1]), np.asarray(nu[2:], float))
            except Exception:
                log.exception("stopping MPC step")
            self._stopper = None  # the proportional braking takes over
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
            on_time=late_s < self.settings.control_period_s,
            obstacles=self._obstacle_frames(reading.state))
        # telemetry frames at telemetry_hz of wall time (a tick within half a control period
        # of the due time counts, so the loop's jitter does not alias 50 Hz from 100 Hz down)
        now = time.perf_counter()
        packet = None
        if now >= self._next_packet - 0.5 * self.settings.control_period_s:
            self._next_packet = max(self._next_packet + self._packet_period_s, now)
            packet = EncodedFrame(frame)
        with self._lock:
            self._frame = frame
            if packet is not None:
                self._packet = packet
            listeners = self._packet_listeners
        if packet is None:
            return
        for listener in listeners:
            try:
                listener(packet)
            except Exception:
                log.exception("telemetry listener")
        if self.recorder is not None:
            now = time.time_ns()
            self._record(topics.TELEMETRY, packet.data, now)
            if frame.predicted_tray_path:
                path, t = frame.predicted_tray_path, frame.t
                self._record(topics.PREDICTED_PATH,
                             lambda: topics.predicted_path_msg(t, path), now)
