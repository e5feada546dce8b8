"""The control loop in a process of its own, and the API's handle on it.

``sloshless serve`` runs the :class:`~app.runtime.service.Runtime` (the bridge, the closed loop,
its recorder and goal database) in a child process, so that the loop never waits for the
interpreter lock that uvicorn, the WebSocket fan-out and the viser view hold while they work.
:class:`LoopProcess` is what the API, the WebSocket hub and the viewer use instead of the runtime:
the same methods and attributes, each call sent to the child over a pipe and answered there by
the runtime's own (thread-safe) method. Telemetry frames come back on a second pipe as the JSON
the child encoded once (at the telemetry rate); the API process parses a frame only when a route
asks for one. The trajectory check runs in the API process, on the payload the child reports.

Lifetime and safety:
- the child brakes the robot and stops when the API process goes away (its pipe closes), and on
  SIGTERM; SIGINT is left to the API process, which stops the child in order;
- :meth:`LoopProcess.emergency_stop_now` signals the child (SIGUSR1): safe in a signal handler;
- a child that dies makes every call fail with :class:`UnavailableError` and health say so.
"""

from __future__ import annotations

import itertools
import logging
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from sloshless.app.errors import BridgeError, ServiceError, UnavailableError
from sloshless.app.runtime.priority import run_at_niceness
from sloshless.app.runtime.publisher import Listeners
from sloshless.app.runtime.trajectories import TrajectoryChecks
from sloshless.app.schemas import (
    BridgeHealth,
    HealthResponse,
    LoopHealth,
    RecordingInfo,
    TelemetryFrame,
    ViewerHealth,
)
from sloshless.app.settings import Settings
from sloshless.app.workspace import Workspace
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.payload import Payload
from sloshless.sims.goal_queue import GoalRecord
from sloshless.sims.loop import Scene
from sloshless.sims.playback import ScenarioPlay

log = logging.getLogger(__name__)

#: How long a call waits for the child's answer, s (the runtime's own waits are shorter).
CALL_TIMEOUT_S = 20.0
#: How long :meth:`LoopProcess.start` waits for the child to start its loop, s.
START_TIMEOUT_S = 300.0
#: How long :meth:`LoopProcess.stop` waits for the child to exit, s.
EXIT_TIMEOUT_S = 15.0

#: What the API process may call or read on the child's runtime (dotted from the runtime).
CALLS = frozenset({
    "submit_goal", "execute_trajectory", "cancel_goal", "estop", "release_estop", "health",
    "obstacles_response",
    "add_obstacle", "put_obstacle", "delete_obstacle", "tracked_obstacle_names", "reset",
    "set_payload", "scene", "goals.list", "goals.get", "recordings.list", "recordings.path_of",
    "stop",
})


# --------------------------------------------------------------------------- the child
@dataclass(frozen=True)
class _Spec:
    """What the child builds its runtime from."""

    settings: Settings
    play: ScenarioPlay | None
    warm_controller: bool
    log_level: str


class _FrameSender:
    """Sends the latest telemetry frame (and the scene, when it changes) to the API process
    from a thread of its own: the loop only hands the frame over, never blocks on the pipe;
    frames the pipe cannot take in time are skipped, not queued."""

    def __init__(self, runtime: Any, conn: Connection) -> None:
        self._runtime, self._conn = runtime, conn
        self._cond = threading.Condition()
        self._packet = None
        self._closed = False
        self._scene: Scene | None = None
        threading.Thread(target=self._run, name="frame-sender", daemon=True).start()

    def offer(self, packet: Any) -> None:  # on the loop's thread
        with self._cond:
            self._packet = packet
            self._cond.notify()

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify()

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._packet is None and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                packet, self._packet = self._packet, None
            try:
                scene = self._runtime.scene
                if scene is not self._scene:
                    self._scene = scene
                    self._conn.send(("scene", scene))
                self._conn.send(("frame", packet.seq, packet.text))
            except (OSError, EOFError, ValueError):
                return  # the API process is gone: the child's main thread stops the robot


def _serve_calls(runtime: Any, conn: Connection, stopping: threading.Event) -> None:
    """Answer the API process's calls until it says stop or goes away."""
    send_lock = threading.Lock()
    pool = ThreadPoolExecutor(max_workers=8, thread_name_prefix="api-call")

    def answer(call_id: int, name: str, args: tuple, kwargs: dict) -> None:
        try:
            target: Any = runtime
            for part in name.split("."):
                target = getattr(target, part)
            value = target(*args, **kwargs) if callable(target) else target
            reply = (call_id, True, value)
        except Exception as exc:  # every error goes back to the caller
            reply = (call_id, False, exc)
        with send_lock:
            try:
                conn.send(reply)
            except (TypeError, AttributeError, ValueError) as exc:  # an unpicklable answer
                conn.send((call_id, False, RuntimeError(f"{name}: {exc}")))
            except OSError:
                pass

    try:
        while not stopping.is_set():
            try:
                call_id, name, args, kwargs = conn.recv()
            except (EOFError, OSError):
                log.warning("the API process went away: stopping the robot")
                break
            if name not in CALLS:
                with send_lock:
                    conn.send((call_id, False, RuntimeError(f"{name!r} is not a loop call")))
                continue
            if name == "stop":
                stopping.set()
                runtime.stop()
                with send_lock:
                    conn.send((call_id, True, None))
                break
            pool.submit(answer, call_id, name, args, kwargs)
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def _child_main(spec: _Spec, calls: Connection, frames: Connection) -> None:
    """The loop process: build and start the runtime, report, then serve calls."""
    from sloshless.app.main import build_runtime

    logging.basicConfig(level=spec.log_level.upper(),
                        format="%(levelname)s %(name)s [loop]: %(message)s")
    # now, before it starts a thread of its own: they all inherit it
    run_at_niceness(spec.settings.loop_niceness, whole_process=True)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the API process stops us in order
    sys.setswitchinterval(spec.settings.gil_switch_interval_s)
    runtime = None
    try:
        runtime = build_runtime(spec.settings)
        runtime.realtime_helpers = True  # this process is the loop's alone
        if spec.play is not None:
            runtime.play(spec.play)
        runtime.start(warm_controller=spec.warm_controller)
    except Exception as exc:
        log.debug("the control loop could not start", exc_info=True)
        frames.send(("error", _kind(exc), str(exc)))
        if runtime is not None:
            runtime.bridge.close()
        return
    stopping = threading.Event()

    def brake(_sig: int, _frame: Any) -> None:
        runtime.emergency_stop_now()

    def terminate(_sig: int, _frame: Any) -> None:
        runtime.emergency_stop_now()
        stopping.set()
        calls.close()  # ends _serve_calls' wait

    signal.signal(signal.SIGUSR1, brake)
    signal.signal(signal.SIGTERM, terminate)
    # "ready" first: the sender's thread writes to the same pipe from its first frame on
    frames.send(("ready", runtime.robot.config, runtime.scene, runtime.recordings is not None))
    sender = _FrameSender(runtime, frames)
    runtime.subscribe_telemetry(sender.offer)
    try:
        _serve_calls(runtime, calls, stopping)
    finally:
        sender.close()
        if runtime.running:
            runtime.emergency_stop_now()
            runtime.stop()


def _kind(exc: Exception) -> str:
    if isinstance(exc, BridgeError):
        return "bridge"
    if isinstance(exc, ServiceError):
        return "service"
    if isinstance(exc, ValueError):  # bad settings or scenario: the message says which
        return "value"
    log.error("the loop process failed to start:\n%s", traceback.format_exc())
    return "internal"


# --------------------------------------------------------------------------- the API side
class RemotePacket:
    """A telemetry frame as the child encoded it: ``seq``, ``text`` (JSON), ``frame`` (parsed
    on first use), ``data()`` (UTF-8)."""

    __slots__ = ("seq", "text", "_frame")

    def __init__(self, seq: int, text: str) -> None:
        self.seq, self.text = seq, text
        self._frame: TelemetryFrame | None = None

    @property
    def frame(self) -> TelemetryFrame:
        if self._frame is None:
            self._frame = TelemetryFrame.model_validate_json(self.text)
        return self._frame

    def data(self) -> bytes:
        return self.text.encode()


class _Goals:
    """``runtime.goals`` as the routes and the viewer read it."""

    def __init__(self, call: Callable[..., Any]) -> None:
        self._call = call

    def list(self) -> list[GoalRecord]:
        return self._call("goals.list")

    def get(self, goal_id: str) -> GoalRecord:
        return self._call("goals.get", goal_id)


class _Recordings:
    """``runtime.recordings`` as the routes read it."""

    def __init__(self, call: Callable[..., Any]) -> None:
        self._call = call

    def list(self) -> list[RecordingInfo]:
        return self._call("recordings.list")

    def path_of(self, recording_id: str) -> Path:
        return self._call("recordings.path_of", recording_id)


class LoopProcess(TrajectoryChecks):
    """The runtime of ``settings`` in a child process (module docstring).

    Args:
        settings: deployment settings (the child builds its bridge, records and controllers
            from them, as :func:`app.main.build_runtime` does).
        play: a scenario to play from the start (``serve --play``).
        log_level: the child's logging level.
    """

    def __init__(self, settings: Settings, play: ScenarioPlay | None = None,
                 log_level: str = "info") -> None:
        self.settings = settings
        self._play = play
        self._log_level = log_level
        self.viewer_health: Callable[[], ViewerHealth] | None = None
        self.goals = _Goals(self._call)
        self.recordings: _Recordings | None = None
        self.robot: RobotModel | None = None
        self.workspace: Workspace | None = None
        self._scene: Scene | None = None
        self._process: multiprocessing.process.BaseProcess | None = None
        self._calls: Connection | None = None
        self._frames: Connection | None = None
        self._pending: dict[int, Future] = {}
        self._ids = itertools.count(1)
        self._send_lock = threading.Lock()
        self._lock = threading.Lock()
        self._packet: RemotePacket | None = None
        self._listeners = Listeners()
        self._stopped = False
        self._exit_reason = ""
        self._init_checks()

    # ----------------------------------------------------------------- lifecycle
    def play(self, play: ScenarioPlay) -> None:
        """Play a scenario from the start (call before :meth:`start`)."""
        self._play = play

    def start(self, warm_controller: bool = True) -> None:
        """Start the child and wait until its loop runs.

        Raises:
            BridgeError: the robot bridge cannot connect.
            ServiceError: the scenario to play cannot start (its controller cannot be built).
            ValueError: bad settings or scenario (the message names what).
            RuntimeError: the child failed otherwise (its log says why).
        """
        ctx = multiprocessing.get_context("spawn")
        calls_here, calls_there = ctx.Pipe()
        frames_here, frames_there = ctx.Pipe(duplex=False)
        spec = _Spec(self.settings, self._play, warm_controller, self._log_level)
        proc = ctx.Process(target=_child_main, args=(spec, calls_there, frames_there),
                           name="sloshless-loop", daemon=False)
        proc.start()
        calls_there.close()
        frames_there.close()
        self._process, self._calls, self._frames = proc, calls_here, frames_here
        deadline = time.monotonic() + START_TIMEOUT_S
        while not frames_here.poll(0.2):
            if not proc.is_alive():
                raise RuntimeError(f"the loop process exited at start (code {proc.exitcode})")
            if time.monotonic() > deadline:
                proc.terminate()
                raise RuntimeError(f"the loop process did not start in {START_TIMEOUT_S:g} s")
        try:
            msg = frames_here.recv()
        except EOFError:
            proc.join(EXIT_TIMEOUT_S)
            raise RuntimeError(f"the loop process exited at start (code {proc.exitcode})") \
                from None
        if msg[0] == "error":
            proc.join(EXIT_TIMEOUT_S)
            _, kind, message = msg
            if kind == "bridge":
                raise BridgeError(message)
            if kind == "service":
                raise ServiceError(message)
            if kind == "value":
                raise ValueError(message)
            raise RuntimeError(f"the loop process failed to start: {message}")
        _, robot_config, scene, recording = msg
        self.robot = RobotModel(robot_config)
        self.workspace = Workspace.for_robot(self.robot, self.settings.arena)
        self._scene = scene
        self.recordings = _Recordings(self._call) if recording else None
        threading.Thread(target=self._read_answers, name="loop-answers", daemon=True).start()
        threading.Thread(target=self._read_frames, name="loop-frames", daemon=True).start()

    @property
    def pid(self) -> int | None:
        """The loop process's id (None before start)."""
        return self._process.pid if self._process is not None else None

    @property
    def running(self) -> bool:
        return (self._process is not None and self._process.is_alive() and not self._stopped
                and not self._exit_reason)

    def stop(self, brake_timeout_s: float = 2.0) -> None:
        """Brake the robot to rest, stop the child's loop and wait for it to exit.
        Idempotent."""
        proc = self._process
        if proc is None or self._stopped:
            return
        self._stopped = True
        if proc.is_alive():
            try:
                self._call("stop", timeout=EXIT_TIMEOUT_S, check=False)
            except ServiceError as exc:
                log.warning("stopping the loop process: %s", exc.message)
            proc.join(EXIT_TIMEOUT_S)
            if proc.is_alive():
                log.error("the loop process did not exit within %.1f s: terminating it",
                          EXIT_TIMEOUT_S)
                proc.terminate()
                proc.join(EXIT_TIMEOUT_S)
            if proc.is_alive():  # the API process's own exit would wait for it for ever
                log.error("the loop process did not end on SIGTERM: killing it")
                proc.kill()
                proc.join(EXIT_TIMEOUT_S)
        for conn in (self._calls, self._frames):
            if conn is not None:
                conn.close()

    def emergency_stop_now(self) -> None:
        """Start braking at once (signal-safe: a signal to the child)."""
        proc = self._process
        if proc is not None and proc.pid is not None and proc.is_alive():
            try:
                os.kill(proc.pid, signal.SIGUSR1)
            except ProcessLookupError:
                pass

    # ----------------------------------------------------------------- calls
    def _call(self, name: str, *args: Any, timeout: float = CALL_TIMEOUT_S,
              check: bool = True, **kwargs: Any) -> Any:
        if check and not self.running:
            raise UnavailableError(self._exit_reason or "the control loop is not running")
        fut: Future = Future()
        call_id = next(self._ids)
        with self._lock:
            self._pending[call_id] = fut
        try:
            with self._send_lock:
                self._calls.send((call_id, name, args, kwargs))
            return fut.result(timeout=timeout)
        except FutureTimeout:
            raise UnavailableError("the control loop did not answer in time") from None
        except OSError:
            raise UnavailableError(self._exit_reason or "the control loop process is gone") \
                from None
        finally:
            with self._lock:
                self._pending.pop(call_id, None)

    def _read_answers(self) -> None:
        try:
            while True:
                call_id, ok, value = self._calls.recv()
                with self._lock:
                    fut = self._pending.get(call_id)
                if fut is None:
                    continue
                if ok:
                    fut.set_result(value)
                else:
                    fut.set_exception(value)
        except (EOFError, OSError):
            pass
        self._child_gone()

    def _child_gone(self) -> None:
        proc = self._process
        if proc is not None:
            proc.join(1.0)
        code = proc.exitcode if proc is not None else None
        if not self._stopped:
            self._exit_reason = f"the control loop process exited (code {code})"
            log.error(self._exit_reason)
        with self._lock:
            pending, self._pending = list(self._pending.values()), {}
        for fut in pending:
            if not fut.done():
                fut.set_exception(UnavailableError(
                    self._exit_reason or "the control loop stopped"))

    # ----------------------------------------------------------------- frames and scene
    def _read_frames(self) -> None:
        try:
            while True:
                msg = self._frames.recv()
                if msg[0] == "scene":
                    self._scene = msg[1]
                    continue
                packet = RemotePacket(msg[1], msg[2])
                with self._lock:
                    self._packet = packet
                self._listeners.notify(packet)
        except (EOFError, OSError):
            return

    def latest_packet(self) -> RemotePacket | None:
        with self._lock:
            return self._packet

    def latest_frame(self) -> TelemetryFrame | None:
        packet = self.latest_packet()
        return packet.frame if packet is not None else None

    def subscribe_telemetry(self, listener: Callable[[RemotePacket], None]
                            ) -> Callable[[], None]:
        """Call ``listener`` with each frame (on the frame reader's thread: it must only hand
        it on); returns the function that unsubscribes."""
        return self._listeners.subscribe(listener)

    @property
    def scene(self) -> Scene:
        """The payload and obstacles, as the child last reported them."""
        return self._scene

    @property
    def payload(self) -> Payload:
        return self._scene.payload

    def _refresh_scene(self) -> None:
        self._scene = self._call("scene")

    # ----------------------------------------------------------------- the runtime's methods
    def submit_goal(self, req: Any) -> GoalRecord:
        return self._call("submit_goal", req)

    def execute_trajectory(self, req: Any, timeout_s: float | None = None) -> GoalRecord:
        return self._call("execute_trajectory", req, timeout_s)

    def cancel_goal(self, goal_id: str) -> GoalRecord:
        return self._call("cancel_goal", goal_id)

    def estop(self) -> Any:
        return self._call("estop")

    def release_estop(self) -> Any:
        return self._call("release_estop")

    def obstacles_response(self) -> Any:
        return self._call("obstacles_response")

    def tracked_obstacle_names(self) -> set[str]:
        return self._call("tracked_obstacle_names")

    def add_obstacle(self, ob: Any) -> Any:
        return self._changing_scene("add_obstacle", ob)

    def put_obstacle(self, name: str, ob: Any) -> Any:
        return self._changing_scene("put_obstacle", name, ob)

    def delete_obstacle(self, name: str) -> Any:
        return self._changing_scene("delete_obstacle", name)

    def reset(self) -> Any:
        return self._changing_scene("reset")

    def set_payload(self, payload: Payload) -> list[str]:
        return self._changing_scene("set_payload", payload)

    def _changing_scene(self, name: str, *args: Any) -> Any:
        try:
            return self._call(name, *args)
        finally:
            if self.running:
                self._refresh_scene()  # what the next GET reads is what was just applied

    def health(self) -> HealthResponse:
        viewer = self.viewer_health() if self.viewer_health else ViewerHealth(enabled=False)
        if not self.running:
            return HealthResponse(
                status="degraded",
                loop=LoopHealth(running=False, on_time=False, rate_hz=self.settings.control_hz,
                                measured_hz=0.0, late_ms_p95=0.0, late_ms_max=0.0, overruns=0,
                                ticks=0),
                bridge=BridgeHealth(name=self.settings.bridge, connected=False, ok=False,
                                    message=self._exit_reason or "the control loop is stopped"),
                viewer=viewer, estop=True, default_controller=self.settings.controller,
                controllers=[], auth=self.settings.token is not None, mocap=[])
        return self._call("health").model_copy(update={"viewer": viewer})

