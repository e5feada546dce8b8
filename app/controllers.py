"""The controllers the service can use: which are available here, and one instance of each.

Controllers are built beside the loop, never in it nor in a request (the NMPC compiles its
problem: tens of seconds cold): :meth:`ControllerPool.prepare` starts a build on a thread of its
own and returns at once, and a goal waits ``pending`` until its controller is built (the loop
takes built ones only, :meth:`ControllerPool.cached`) or fails with the reason the build failed
(:meth:`ControllerPool.failure`). They are built with :func:`sims.loop.build_controller` from the
scene, exactly as the headless runner builds them, and rebuilt when the payload changes. Each
gets its own :class:`RobotModel`, so it never shares pinocchio data with the loop's telemetry.

With a :class:`BuildWorker` (the service's default) the build itself runs in a process of its own
at a lower priority: building the NMPC's CasADi graphs holds the interpreter lock for seconds
(single calls of over a second), which would stall a loop thread in the same process. The worker
sends the built controller back pickled; unpickling it takes about 0.2 s in pieces of at most
a few tens of milliseconds. A controller that cannot be pickled is built on the thread instead.

With a :class:`PlanWorker` (``settings.goal_planning``, the service's default) goals are planned
in another process as well (:meth:`ControllerPool.plan`; the NMPC's guidance, 0.1-0.2 s of
Python), while the goal waits pending (:class:`sims.closed_loop.ControllerSource`).
"""

from __future__ import annotations

import contextlib
import importlib
import io
import logging
import multiprocessing
import os
import pickle
import signal
import threading
from concurrent.futures import Future
from multiprocessing.connection import Connection
from queue import SimpleQueue
from typing import Any

from sloshless.app.errors import ControllerUnavailableError, UnavailableError
from sloshless.app.schemas import ControllerAvailability
from sloshless.controller.interface import Controller
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.nmpc import codegen
from sloshless.controller.registry import CONTROLLERS
from sloshless.controller.robot_config import RobotConfig
from sloshless.sims.loop import Scene, build_controller

log = logging.getLogger(__name__)

#: What to install when a controller's module cannot be imported.
INSTALL_HINTS: dict[str, str] = {
    "rl": "the rl extra is not installed here (torch, gymnasium, stable-baselines3): "
          "pip install 'sloshless[rl]'",
}


#: How much lower the build worker's scheduling priority is than the service's (``nice``).
WORKER_NICENESS = 10


#: The plan worker's niceness: the service's own (the loop may run above it,
#: ``settings.loop_niceness``).
PLANNER_NICENESS = 0


def _set_niceness(niceness: int) -> None:
    """Run this process at ``niceness`` or below it (nicer), whatever it inherited (a process
    spawned by a loop thread of raised priority inherits that)."""
    try:
        now = os.getpriority(os.PRIO_PROCESS, 0)
        if now < niceness:
            os.setpriority(os.PRIO_PROCESS, 0, niceness)
    except OSError:
        pass


def _lower_priority() -> None:
    """The build worker's initializer: below the control loop on the CPU (and its compilers,
    which inherit it)."""
    _set_niceness(WORKER_NICENESS)


def _build_pickled(name: str, entry: str, robot_config: RobotConfig, scene: Scene
                   ) -> bytes | None:
    """Build ``name`` (registered as ``entry``, ``module:Class``, in the caller's registry) for
    ``scene`` (in the worker); the pickled controller, or None when it cannot be pickled (built
    there for nothing: the caller builds it itself)."""
    CONTROLLERS[name] = entry
    inst = build_controller(name, RobotModel(robot_config), scene)
    try:
        return pickle.dumps(inst, protocol=pickle.HIGHEST_PROTOCOL)
    except (pickle.PicklingError, TypeError, ValueError, AttributeError) as exc:
        log.info("controller %s cannot be pickled (%s): it is built in the service", name, exc)
        return None



#: How long a stopped worker has to end on SIGTERM before its process group is killed, s.
WORKER_GRACE_S = 1.0


def _lead_own_group() -> None:
    """A worker's first step: lead a process group of its own, with the compilers it runs in it
    (:func:`codegen.compilers_join_this_group`), so that :func:`_stop_worker` ends them all."""
    os.setpgid(0, 0)
    codegen.compilers_join_this_group()


def _signal_group(proc, signum: int) -> None:
    """``signum`` to the worker's process group, or to the worker alone while it has not made
    its group yet (just started)."""
    try:
        os.killpg(proc.pid, signum)  # the group outlives its leader while a compiler runs
    except ProcessLookupError:
        with contextlib.suppress(ProcessLookupError):
            os.kill(proc.pid, signum)


def _stop_worker(proc, conn) -> None:
    """Close a worker's pipe and end it with everything it runs: SIGTERM to its process group,
    SIGKILL after :data:`WORKER_GRACE_S` if it still runs (a worker inside a long C call of
    CasADi's cannot run its handler: left alone it would outlive the service, and the loop
    process's exit, which joins it, would wait for it)."""
    if conn is not None:
        conn.close()
    if proc is None or proc.pid is None:
        return
    if proc.is_alive():
        _signal_group(proc, signal.SIGTERM)
        proc.join(WORKER_GRACE_S)
    if proc.is_alive():
        log.info("%s did not end on SIGTERM within %.1f s: killing it", proc.name,
                 WORKER_GRACE_S)
    _signal_group(proc, signal.SIGKILL)  # its compilers too, even where it ended itself
    proc.join(WORKER_GRACE_S)


class WorkerClosedError(RuntimeError):
    """A build that did not finish because its worker was closed (the service stopping)."""


def _send_reply(conn, reply: tuple[bool, object]) -> None:
    """Send a worker's ``(ok, result or error)`` back; an error that cannot be pickled goes as a
    RuntimeError naming it."""
    try:
        conn.send(reply)
    except (TypeError, AttributeError, pickle.PicklingError):
        conn.send((False, RuntimeError(f"{type(reply[1]).__name__}: {reply[1]}")))

def _stop_on_sigterm(signum: int, frame: object) -> None:
    """A worker's SIGTERM (the service stopping it, :func:`_stop_worker`; its compilers have
    the signal too): exit, leaving the temporary files of a build in progress cleaned up."""
    raise SystemExit(128 + signum)


def _worker_main(conn: Connection) -> None:
    """The build worker: build what it is asked for until its pipe closes (or SIGTERM)."""
    _lead_own_group()
    _lower_priority()
    signal.signal(signal.SIGTERM, _stop_on_sigterm)
    while True:
        try:
            request = conn.recv()
        except (EOFError, OSError):
            return
        try:
            reply = (True, _build_pickled(*request))
        except Exception as exc:
            reply = (False, exc)
        _send_reply(conn, reply)


class BuildWorker:
    """A process that builds controllers (spawned on the first build, at :data:`WORKER_NICENESS`;
    one build at a time; started again should it die; a daemon: it ends with its parent)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._process: multiprocessing.process.BaseProcess | None = None
        self._conn: Connection | None = None
        self._closed = False
        self._spawn_lock = threading.Lock()  # a spawn and a close never interleave

    def _start(self) -> Connection:
        with self._spawn_lock:
            if self._closed:
                raise WorkerClosedError("the build worker is closed (the service is stopping)")
            if self._process is None or not self._process.is_alive():
                ctx = multiprocessing.get_context("spawn")
                here, there = ctx.Pipe()
                self._process = ctx.Process(target=_worker_main, args=(there,),
                                            name="sloshless-build", daemon=True)
                self._process.start()
                there.close()
                self._conn = here
            return self._conn

    def build(self, name: str, robot_config: RobotConfig, scene: Scene) -> Controller:
        """``name`` built for ``scene`` in the worker (or here, if it cannot be pickled).

        Raises:
            whatever :func:`sims.loop.build_controller` raises in the worker;
            RuntimeError: the worker died.
        """
        with self._lock:
            conn = self._start()
            try:
                conn.send((name, CONTROLLERS[name], robot_config, scene))
                ok, value = conn.recv()
            except (EOFError, OSError):
                self._process = None
                if self._closed:
                    raise WorkerClosedError("the build was stopped (the service is stopping)") \
                        from None
                raise RuntimeError("the controller build process died") from None
        if not ok:
            raise value
        if value is None:
            return build_controller(name, RobotModel(robot_config), scene)
        return pickle.loads(value)

    def close(self) -> None:
        """Stop the worker for good (a build in progress is abandoned, and no build starts
        it again)."""
        with self._spawn_lock:
            self._closed = True
            proc, conn = self._process, self._conn
            self._process = self._conn = None
        _stop_worker(proc, conn)


# --------------------------------------------------------------------------- goal plans
def _dumps(obj: object, shared: dict[str, object]) -> bytes:
    """``obj`` pickled, the objects of ``shared`` in it by name (the other side holds them)."""
    ids = {id(v): k for k, v in shared.items()}
    buf = io.BytesIO()
    pickler = pickle.Pickler(buf, protocol=pickle.HIGHEST_PROTOCOL)
    pickler.persistent_id = lambda o: ids.get(id(o))  # type: ignore[method-assign]
    pickler.dump(obj)
    return buf.getvalue()


def _loads(data: bytes, shared: dict[str, object]) -> object:
    """What :func:`_dumps` pickled, its shared objects those of ``shared``."""
    unpickler = pickle.Unpickler(io.BytesIO(data))
    unpickler.persistent_load = shared.__getitem__  # type: ignore[method-assign]
    return unpickler.load()


#: How many goals' own controllers (trajectory trackers) the pool keeps.
GOAL_CONTROLLERS_KEPT = 8

#: How many controllers' planners the plan worker keeps (one per payload and controller).
PLANNERS_KEPT = 4


def _planner_main(conn: Connection, robot_config: RobotConfig) -> None:
    """The plan worker: plan what it is asked for until its pipe closes. Requests:
    ``("planner", key, bytes)`` (a planner, its robot this process's own model of
    ``robot_config``: no answer) and ``("plan", key, inputs)`` (answered ``(True, bytes)``, the
    plan pickled with the planner's shared objects by name, or ``(False, error)``)."""
    _lead_own_group()
    _set_niceness(PLANNER_NICENESS)
    signal.signal(signal.SIGTERM, _stop_on_sigterm)
    robot = RobotModel(robot_config)
    planners: dict[int, Any] = {}
    while True:
        try:
            request = conn.recv()
        except (EOFError, OSError):
            return
        kind, key, body = request
        if kind == "planner":
            planners[key] = _loads(body, {"robot": robot})
            while len(planners) > PLANNERS_KEPT:
                planners.pop(next(iter(planners)))
            continue
        try:
            planner = planners[key]
            reply = (True, _dumps(planner.plan(body), planner.shared()))
        except Exception as exc:
            reply = (False, exc)
        _send_reply(conn, reply)


class PlanWorker:
    """Plans goals in a process of its own (``settings.goal_planning``): the NMPC's guidance
    (placement, arm turn, base path; tens of milliseconds of Python) from a controller's
    ``planner`` and ``plan_inputs``, so that a goal's start never takes the loop's time. The
    process is spawned on the first plan (started again should it die; a daemon), at niceness
    :data:`PLANNER_NICENESS`; plans are made one at a time, in order, by a thread here that
    sends each planner once and unpickles each plan (about 0.1 ms: the robot model, the
    settings and the arm's postures are referred to by name, never copied).

    Args:
        robot_config: the robot the planners model (the worker builds its own model of it).
    """

    def __init__(self, robot_config: RobotConfig) -> None:
        self._robot_config = robot_config
        self._jobs: SimpleQueue[tuple[Any, Any, Future | None] | None] = SimpleQueue()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._process: multiprocessing.process.BaseProcess | None = None
        self._conn: Connection | None = None
        self._started = False
        self._closed = False
        #: the planners sent, by key (kept alive so their keys stay theirs), oldest first
        self._sent: dict[int, Any] = {}

    def start(self) -> None:
        """Spawn the process now (it takes a second or two to start), not on the first plan."""
        with self._lock:
            if self._started:
                return
            self._started = True
        self._ensure_thread()
        self._jobs.put(("start", None, None))

    def _ensure_thread(self) -> None:
        with self._lock:
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="goal-planner",
                                                daemon=True)
                self._thread.start()

    def submit(self, planner: Any, inputs: Any) -> Future:
        """A future of ``planner.plan(inputs)``, made in the worker."""
        future: Future = Future()
        self._ensure_thread()
        self._jobs.put((planner, inputs, future))
        return future

    def _connection(self) -> Connection:
        with self._lock:  # never a new process once closed
            if self._closed:
                raise WorkerClosedError("the plan worker is closed (the service is stopping)")
            if self._process is None or not self._process.is_alive():
                ctx = multiprocessing.get_context("spawn")
                here, there = ctx.Pipe()
                self._process = ctx.Process(target=_planner_main,
                                            args=(there, self._robot_config),
                                            name="sloshless-plan", daemon=True)
                self._process.start()
                there.close()
                self._conn, self._sent = here, {}
            return self._conn

    def _run(self) -> None:
        try:  # not at the loop's priority, should the loop's thread have started this one
            tid = threading.get_native_id()
            if os.getpriority(os.PRIO_PROCESS, tid) < PLANNER_NICENESS:
                os.setpriority(os.PRIO_PROCESS, tid, PLANNER_NICENESS)
        except OSError:
            pass
        while True:
            job = self._jobs.get()
            if job is None:
                return
            planner, inputs, future = job
            if future is None:  # start
                try:
                    self._connection()
                except WorkerClosedError:
                    return
                except Exception:
                    log.exception("starting the goal planning process")
                continue
            if not future.set_running_or_notify_cancel():
                continue
            try:
                future.set_result(self._plan(planner, inputs))
            except Exception as exc:
                future.set_exception(exc)

    def _plan(self, planner: Any, inputs: Any) -> Any:
        shared = planner.shared()
        try:
            conn = self._connection()
            key = id(planner)
            if self._sent.get(key) is not planner:
                conn.send(("planner", key, _dumps(planner, {"robot": shared["robot"]})))
                self._sent[key] = planner
                while len(self._sent) > PLANNERS_KEPT:
                    self._sent.pop(next(iter(self._sent)))
            conn.send(("plan", key, inputs))
            ok, value = conn.recv()
        except (EOFError, OSError):
            self._process = None
            raise RuntimeError("the goal planning process died") from None
        if not ok:
            raise value
        return _loads(value, shared)

    def close(self) -> None:
        """Stop the worker for good (a plan in progress is abandoned)."""
        self._jobs.put(None)
        with self._lock:
            self._closed = True
            proc, conn = self._process, self._conn
            self._process = self._conn = None
        _stop_worker(proc, conn)


class ControllerPool:
    """One instance per controller name, for one scene.

    Args:
        robot_config: the robot every controller models.
        scene: what they carry and plan with.
        worker: builds them in a process of its own (None: on the calling thread).
    """

    def __init__(self, robot_config: RobotConfig, scene: Scene,
                 worker: BuildWorker | None = None, planner: PlanWorker | None = None) -> None:
        self._robot_config = robot_config
        self._scene = scene
        self.worker = worker
        #: where goals are planned beside the loop (None: as they start, on the loop's thread)
        self.planner = planner
        self._lock = threading.Lock()
        self._build_locks = {name: threading.Lock() for name in CONTROLLERS}
        self._instances: dict[str, Controller] = {}
        #: controllers made for one goal each (trajectory trackers), oldest first
        self._goal_controllers: dict[str, Controller] = {}
        self._availability: dict[str, ControllerAvailability] = {}
        self._building: set[str] = set()
        self._failures: dict[str, str] = {}

    @property
    def names(self) -> list[str]:
        return sorted(CONTROLLERS)

    def availability(self) -> list[ControllerAvailability]:
        """Every registered controller and whether its code imports here."""
        return [self._available(name) for name in self.names]

    def _available(self, name: str) -> ControllerAvailability:
        with self._lock:
            known = self._availability.get(name)
        if known is not None:
            return known
        module, cls = CONTROLLERS[name].split(":")
        try:
            mod = importlib.import_module(module)
            getattr(mod, cls)
            # a controller module may say why it cannot serve here (e.g. no trained policy)
            why = getattr(mod, "unavailable_reason", lambda: None)()
            out = ControllerAvailability(name=name, available=why is None, reason=why or "")
        except ImportError as exc:
            reason = INSTALL_HINTS.get(name, f"cannot import {module}: {exc}")
            out = ControllerAvailability(name=name, available=False, reason=reason)
        except AttributeError:
            out = ControllerAvailability(name=name, available=False,
                                         reason=f"{module} has no {cls} (not built yet)")
        with self._lock:
            self._availability[name] = out
        return out

    def check(self, name: str) -> None:
        """Raise :class:`ControllerUnavailableError` unless ``name`` is registered and
        importable."""
        if name not in CONTROLLERS:
            raise ControllerUnavailableError(
                f"unknown controller {name!r}; choose one of: {', '.join(self.names)}",
                field="controller")
        avail = self._available(name)
        if not avail.available:
            raise ControllerUnavailableError(
                f"controller {name!r} is not available: {avail.reason}", field="controller")

    def get(self, name: str) -> Controller:
        """The instance of ``name``, built if needed (may take seconds for the NMPC).

        Raises:
            ControllerUnavailableError: not registered or not importable.
            UnavailableError: its constructor failed.
        """
        self.check(name)
        with self._build_locks[name]:
            with self._lock:
                inst = self._instances.get(name)
                scene = self._scene
            if inst is not None:
                return inst
            try:
                if self.worker is not None:
                    inst = self.worker.build(name, self._robot_config, scene)
                else:
                    inst = build_controller(name, RobotModel(self._robot_config), scene)
            except WorkerClosedError as exc:
                log.info("controller %s not built: %s", name, exc)
                raise UnavailableError(f"controller {name!r} not built: {exc}",
                                       field="controller") from None
            except Exception as exc:
                log.exception("building controller %s", name)
                raise UnavailableError(f"controller {name!r} failed to start: {exc}",
                                  field="controller") from None
            with self._lock:
                if self._scene is scene:
                    self._instances[name] = inst
            return inst

    def prepare(self, name: str) -> None:
        """Build ``name`` in the background unless it is built or being built (a build that
        failed is tried again); returns at once.

        Raises:
            ControllerUnavailableError: not registered or not importable.
        """
        self.check(name)
        with self._lock:
            if name in self._instances or name in self._building:
                return
            self._building.add(name)
            self._failures.pop(name, None)
        threading.Thread(target=self._build_in_background, args=(name,),
                         name=f"build-{name}", daemon=True).start()

    def _build_in_background(self, name: str) -> None:
        from sloshless.app.runtime.priority import stay_ordinary

        stay_ordinary()  # a build on a thread computes for seconds
        try:
            self.get(name)
        except Exception as exc:
            with self._lock:
                self._failures[name] = str(exc)
        finally:
            with self._lock:
                self._building.discard(name)

    def building(self, name: str) -> bool:
        """Whether ``name`` is being built now."""
        with self._lock:
            return name in self._building

    def failure(self, name: str) -> str | None:
        """Why the last background build of ``name`` failed (None: built, being built, or not
        asked for)."""
        with self._lock:
            if name in self._instances or name in self._building \
                    or name in self._goal_controllers:
                return None
            if name not in CONTROLLERS:  # a goal's own controller, no longer held
                return f"controller {name} is no longer held (post the goal again)"
            return self._failures.get(name)

    def plan(self, name: str, controller: Controller, inputs: Any) -> Future | None:
        """The plan of a goal of ``controller`` (``name``, built here) from ``inputs``, made in
        the plan worker (:class:`sims.closed_loop.ControllerSource`); None without a worker or
        for a controller that has no ``planner``."""
        planner = getattr(controller, "planner", None)
        if self.planner is None or planner is None:
            return None
        return self.planner.submit(planner, inputs)

    def cached(self, name: str) -> Controller | None:
        """The instance of ``name`` if it is built (never builds: for the control loop), or the
        goal's own controller of that name (:meth:`add_goal_controller`)."""
        with self._lock:
            inst = self._instances.get(name)
            return inst if inst is not None else self._goal_controllers.get(name)

    def add_goal_controller(self, name: str, controller: Controller) -> None:
        """Hold ``controller``, made for one goal (a trajectory's tracker), under ``name`` (not a
        registered controller's): the loop finds it as it finds built ones. The last
        :data:`GOAL_CONTROLLERS_KEPT` are kept, whatever the payload."""
        with self._lock:
            self._goal_controllers[name] = controller
            while len(self._goal_controllers) > GOAL_CONTROLLERS_KEPT:
                self._goal_controllers.pop(next(iter(self._goal_controllers)))

    def set_scene(self, scene: Scene) -> None:
        """Use ``scene`` from now on: forget the instances built for the old one."""
        with self._lock:
            self._scene = scene
            self._instances.clear()
            self._failures.clear()
