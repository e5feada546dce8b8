"""The pybullet twin in a process of its own, stepping while the control loop computes.

In :class:`~sloshless.app.bridges.sim.SimBridge` the loop steps the twin itself: a tick is the
controller's time plus ten physics steps, one after the other on one CPU. A real robot moves
while its controller computes; so does this twin. The loop's :meth:`advance` at tick ``k`` hands
the twin the command of tick ``k`` and the twin computes the next period on another CPU, while
the loop sleeps and computes tick ``k + 1``:

- tick ``k`` reads the state ``s_k``, the command ``c_k`` is computed from it;
- the twin steps ``s_{k+1} -> s_{k+2}`` under ``c_k`` (begun at tick ``k``'s end, read at tick
  ``k + 2``), so a command reaches the actuators one control period after it is sent.

That is exactly the twin of :class:`SimBridge` with one more control period of command latency
(``twin.realism.command_latency_s``, whose own latency the twin here keeps minus the period the
pipeline adds): ``sloshless serve`` with this bridge gives the ticks of ``sim run`` on a scenario
with that latency, and on a real robot a command is never applied in the period it was computed
in either. Obstacles, a payload or a reset take effect after the step in flight, one period later
than in :class:`SimBridge`.

The process is spawned at :meth:`connect` (a daemon: it ends with the loop's process) at the
loop's niceness, or under SCHED_FIFO one priority below the loop's thread when that runs so. A
twin that exits or stops answering makes the bridge not ok (the loop stops the goal), and a
step it cannot take is a :class:`~sloshless.app.errors.BridgeError` naming why.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import signal
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from sloshless.app.bridges.base import BridgeReading, BridgeStatus, RobotBridge
from sloshless.app.errors import BridgeError
from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Command, RobotState
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.obstacles import Obstacle
from sloshless.controller.payload import Payload, as_payload
from sloshless.controller.robot_config import RobotConfig
from sloshless.sims.config import TwinConfig

log = logging.getLogger(__name__)

#: How long the twin's process may take to start (imports, the scene), s.
START_TIMEOUT_S = 60.0
#: How long one step may take before the twin counts as stalled, s.
STEP_TIMEOUT_S = 2.0
#: How long a reset, a new payload or new obstacles may take (the twin rebuilds bodies), s.
CALL_TIMEOUT_S = 30.0
#: How long the process has to end after it is asked to, s (then it is killed).
STOP_GRACE_S = 2.0


@dataclass(frozen=True)
class _TwinSpec:
    """What the twin's process builds its :class:`SimBridge` from (picklable)."""

    robot: RobotConfig
    payload: Payload
    start_pose: tuple[float, float, float]
    start_q: tuple[float, ...] | None
    control_hz: float
    twin_config: TwinConfig
    obstacles: tuple[Obstacle, ...]
    rt_priority: int | None


def inner_twin_config(config: TwinConfig, control_hz: float) -> TwinConfig:
    """``config`` with one control period less command latency (never below 0): the period the
    pipeline adds (module docstring)."""
    real = config.realism
    latency = max(0.0, real.command_latency_s - 1.0 / control_hz)
    return config.model_copy(update={
        "realism": real.model_copy(update={"command_latency_s": latency})})


def _twin_main(conn: Connection, spec: _TwinSpec) -> None:
    """The twin's process: build and connect the twin, send its first reading, then answer
    ``(op, args)`` until the pipe closes: ``step`` (a command) -> the reading after one period;
    any other op a :class:`SimBridge` method's result."""
    from sloshless.app.bridges.sim import SimBridge
    from sloshless.app.runtime.priority import run_realtime

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the loop's process stops us
    if spec.rt_priority is not None:
        run_realtime(spec.rt_priority)
    try:
        bridge = SimBridge(RobotModel(spec.robot), spec.payload, spec.start_pose, spec.start_q,
                           spec.control_hz, inner_twin_config(spec.twin_config, spec.control_hz),
                           spec.obstacles)
        bridge.connect()
        conn.send((True, bridge.read()))
    except Exception as exc:
        with contextlib.suppress(OSError):
            conn.send((False, BridgeError(f"could not start the twin: {exc}")))
        return
    try:
        while True:
            try:
                op, args = conn.recv()
            except (EOFError, OSError):
                return
            if op == "close":
                return
            try:
                if op == "step":
                    bridge.send(args[0])
                    bridge.advance()
                    result: Any = bridge.read()
                elif op == "reset":
                    bridge.reset()
                    result = bridge.read()
                elif op in ("stop", "set_obstacles", "set_payload"):
                    result = getattr(bridge, op)(*args)
                else:
                    raise BridgeError(f"the twin has no call {op!r}")
                reply: tuple[bool, Any] = (True, result)
            except Exception as exc:
                reply = (False, exc if isinstance(exc, BridgeError)
                         else BridgeError(f"the twin failed: {type(exc).__name__}: {exc}"))
            try:
                conn.send(reply)
            except OSError:  # the loop's side is gone
                return
    finally:
        bridge.close()


class SimProcessBridge(RobotBridge):
    """The twin in its own process, one control period of command latency behind the loop
    (module docstring). Arguments as :class:`~sloshless.app.bridges.sim.SimBridge`'s, and
    ``rt_priority``: the process's SCHED_FIFO priority (None: an ordinary task)."""

    name = "sim"
    simulated = True

    def __init__(self, robot: RobotModel, payload: Payload | CupConfig,
                 start_pose: Sequence[float] = (0.0, 0.0, 0.0),
                 start_q: Sequence[float] | None = None, control_hz: float = 100.0,
                 twin_config: TwinConfig | None = None,
                 obstacles: Sequence[Obstacle] = (), rt_priority: int | None = None) -> None:
        self._robot = robot
        pose = tuple(float(v) for v in start_pose)
        self._spec = _TwinSpec(
            robot=robot.config, payload=as_payload(payload),
            start_pose=(pose[0], pose[1], pose[2]),
            start_q=None if start_q is None else tuple(float(v) for v in start_q),
            control_hz=float(control_hz), twin_config=twin_config or TwinConfig(),
            obstacles=tuple(obstacles), rt_priority=rt_priority)
        self._lock = threading.Lock()  # one exchange with the process at a time
        self._process: multiprocessing.process.BaseProcess | None = None
        self._conn: Connection | None = None
        self._current: BridgeReading | None = None  # what read() returns: this tick's state
        self._in_flight = False  # a step was asked for and not yet answered
        self._command = Command.zero(robot.n_arm)  # the command of the tick, for the next step
        self._failed = ""

    # ------------------------------------------------------------------ the process
    def connect(self) -> None:
        ctx = multiprocessing.get_context("spawn")
        here, there = ctx.Pipe()
        self._process = ctx.Process(target=_twin_main, args=(there, self._spec),
                                    name="sloshless-twin", daemon=True)
        self._process.start()
        there.close()
        self._conn = here
        self._failed = ""
        try:
            self._current = self._answer(START_TIMEOUT_S, "start")
            self._ask("step", Command.zero(self._robot.n_arm))  # the first period: at rest
        except BridgeError:
            self.close()
            raise

    def _ask(self, op: str, *args: Any) -> None:
        if self._conn is None:
            raise BridgeError("the twin is not running")
        try:
            self._conn.send((op, args))
        except (OSError, ValueError) as exc:
            raise self._lost(str(exc)) from None
        if op == "step":
            self._in_flight = True

    def _answer(self, timeout_s: float, what: str) -> Any:
        """The process's answer to the last request, or a :class:`BridgeError` (stalled, exited,
        or the twin's own error)."""
        if self._conn is None:
            raise BridgeError("the twin is not running")
        try:
            if not self._conn.poll(timeout_s):
                raise self._fail(f"the twin did not answer a {what} within {timeout_s:g} s")
            ok, result = self._conn.recv()
        except (EOFError, OSError) as exc:
            raise self._lost(str(exc) or type(exc).__name__) from None
        if not ok:
            raise result
        return result

    def _lost(self, detail: str) -> BridgeError:
        """The error for a pipe to the process that broke, whichever end noticed first: the
        process's exit code once it has one (``exitcode`` polls without waiting, on the loop's
        thread)."""
        code = self._process.exitcode if self._process is not None else None
        if code is not None:
            return self._fail(f"the twin's process exited (code {code})")
        return self._fail(f"the twin's process is gone ({detail})")

    def _fail(self, message: str) -> BridgeError:
        self._failed = message
        return BridgeError(message)

    def _settle(self) -> None:
        """Wait for the step in flight, which becomes the state read."""
        if self._in_flight:
            self._in_flight = False
            self._current = self._answer(STEP_TIMEOUT_S, "step")

    def _call(self, op: str, *args: Any) -> Any:
        """``op`` in the twin after the step in flight; the pipeline then runs on."""
        with self._lock:
            self._settle()
            self._ask(op, *args)
            result = self._answer(CALL_TIMEOUT_S, op)
            self._ask("step", self._command)
            return result

    # ------------------------------------------------------------------ the bridge
    def read(self) -> BridgeReading:
        if self._current is None:
            raise BridgeError("the twin is not running")
        return self._current

    def send(self, command: Command) -> None:
        self._command = command

    def advance(self) -> None:
        with self._lock:
            self._settle()
            self._ask("step", self._command)

    def stop(self) -> None:
        if self._conn is None:
            return
        self._command = Command.zero(self._robot.n_arm)
        with contextlib.suppress(BridgeError):
            self._call("stop")

    def status(self) -> BridgeStatus:
        if self._failed:
            return BridgeStatus(self._conn is not None, False, self._failed)
        if self._conn is None or self._process is None or not self._process.is_alive():
            return BridgeStatus(False, False, "the twin is not running")
        return BridgeStatus(True, True)

    def reset(self) -> RobotState:
        self._command = Command.zero(self._robot.n_arm)
        self._current = self._call("reset")  # (the next step's answer is read at the advance)
        return self._current.state

    def set_obstacles(self, obstacles: Sequence[Obstacle]) -> None:
        self._call("set_obstacles", list(obstacles))

    def set_payload(self, payload: Payload) -> None:
        self._call("set_payload", payload)

    def close(self) -> None:
        with self._lock, contextlib.suppress(BridgeError):
            self._settle()  # the step in flight, so that the process reads "close" next
        conn, proc = self._conn, self._process
        self._conn, self._process, self._current, self._in_flight = None, None, None, False
        if conn is not None:
            with contextlib.suppress(OSError, ValueError):
                conn.send(("close", ()))
            conn.close()
        if proc is not None:
            proc.join(STOP_GRACE_S)
            if proc.is_alive():
                log.warning("the twin's process did not end within %.0f s: killing it",
                            STOP_GRACE_S)
                proc.kill()
                proc.join(STOP_GRACE_S)
