"""The control loop's CPU priority (``settings.loop_niceness``, ``settings.loop_scheduling``).

On Linux a niceness belongs to a thread, and a thread (or process) started from it inherits it.
The loop process sets it on its main thread before it starts any other, so that every thread of
the loop process runs at it: the loop, and the threads that answer the API's calls (an e-stop
must not wait behind the loop for the CPU), while the API process keeps its own. The build and
plan workers set their own (``app.controllers``). With the loop on a thread of the API process
(``settings.loop_process`` false) only the loop's thread is raised.

With ``loop_scheduling: fifo`` the loop's thread also runs under ``SCHED_FIFO`` at
``loop_rt_priority``, as ros2_control's controller manager does: a ready real-time thread takes
its CPU from every ordinary task at once, so a busy machine delays its ticks by microseconds, not
by the scheduler's time slices. The policy is set with ``SCHED_RESET_ON_FORK``: a thread or
process it starts runs as an ordinary task. Not permitted (CAP_SYS_NICE or an ``rtprio`` limit,
which a container may lack), a warning is logged once and the loop runs at its niceness.

In the loop's own process (``settings.loop_process``) the other Python threads (the frame sender,
the recorder, the threads that answer the API's calls, the rosbridge client) become real-time
tasks too, below the loop and the twin (:func:`promote_threads`): they share the loop's
interpreter lock, and an ordinary task holding it while the machine's other work preempts it
would keep the loop waiting for milliseconds (measured: the loop's wait for the twin p99 8.8 ms
with one CPU hog, 2.0 ms with its process's threads real-time; put above the twin they did no
better in three runs each). A thread that computes for long (a controller built on a thread, a
retiming) says so with :func:`stay_ordinary`.
"""

from __future__ import annotations

import contextlib
import logging
import os
import threading

log = logging.getLogger(__name__)

_warned = threading.Event()
_warned_rt = threading.Event()
#: How many priorities below the loop's thread the twin's process runs (``settings.twin_process``).
TWIN_BELOW_LOOP = 1
#: How many below it the loop process's other Python threads run (:func:`promote_threads`).
HELPERS_BELOW_LOOP = 2
#: SCHED_FIFO, reset on fork: what a thread or process a real-time thread starts does not inherit
_FIFO = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0) if hasattr(os, "SCHED_FIFO") else 0
#: native ids of the threads that said they stay ordinary tasks (:func:`stay_ordinary`)
_ordinary: set[int] = set()


def _threads() -> list[int]:
    """Every thread of this process (Linux: ``/proc/self/task``; elsewhere the calling one)."""
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [threading.get_native_id()]


def run_at_niceness(niceness: int, whole_process: bool = False,
                    what: str = "control loop") -> bool:
    """Run the calling thread (and the threads and processes it starts from now on) at
    ``niceness``, or with ``whole_process`` every thread this process has now (those that
    imports started: the BLAS workers); whether it does. Where that is not permitted (below
    the current niceness needs CAP_SYS_NICE: a container may not have it) a warning is logged,
    once per process, and the thread runs on at the niceness it has."""
    tid = threading.get_native_id()
    try:
        for t in _threads() if whole_process else [tid]:
            if os.getpriority(os.PRIO_PROCESS, t) != niceness:
                os.setpriority(os.PRIO_PROCESS, t, niceness)
        return True
    except OSError as exc:
        if not _warned.is_set():
            _warned.set()
            log.warning("%s: cannot run at niceness %d (%s; needs CAP_SYS_NICE): "
                        "running at %d", what, niceness, exc.strerror or exc,
                        os.getpriority(os.PRIO_PROCESS, tid))
        return False


def run_realtime(priority: int) -> bool:
    """Run the calling thread under ``SCHED_FIFO`` at ``priority`` (1-99, higher first; threads
    and processes it starts run as ordinary tasks); whether it does. Where that is not
    permitted (or not Linux) a warning is logged, once per process, and it runs on as it was."""
    try:
        os.sched_setscheduler(0, _FIFO, os.sched_param(priority))  # 0: this thread (Linux)
        return True
    except (OSError, AttributeError) as exc:
        if not _warned_rt.is_set():
            _warned_rt.set()
            reason = getattr(exc, "strerror", None) or exc
            log.warning("control loop: cannot run under SCHED_FIFO at priority %d (%s; needs "
                        "CAP_SYS_NICE or an rtprio limit): running as an ordinary task at its "
                        "niceness", priority, reason)
        return False


def is_realtime(native_id: int | None = None) -> bool:
    """Whether the thread ``native_id`` (default: the calling one) runs under SCHED_FIFO."""
    try:
        policy = os.sched_getscheduler(0 if native_id is None else native_id)
    except (OSError, AttributeError):
        return False
    return policy & ~getattr(os, "SCHED_RESET_ON_FORK", 0) == os.SCHED_FIFO


def stay_ordinary() -> None:
    """Keep the calling thread an ordinary task: :func:`promote_threads` leaves it alone, and a
    real-time policy it inherited is dropped (for threads that compute for long)."""
    _ordinary.add(threading.get_native_id())
    if is_realtime():
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def promote_threads(priority: int) -> int:
    """Make every Python thread of this process that is not real-time yet (but the calling one
    and those that :func:`stay_ordinary`) a SCHED_FIFO task at ``priority``, reset on fork; how
    many it made so. Where that is not permitted, none (the loop's own warning said so)."""
    me = threading.get_native_id()
    done = 0
    for thread in threading.enumerate():
        tid = thread.native_id
        if tid is None or tid == me or tid in _ordinary or is_realtime(tid):
            continue
        try:
            os.sched_setscheduler(tid, _FIFO, os.sched_param(priority))
            done += 1
        except (OSError, AttributeError):
            continue  # ended meanwhile, or not permitted
    return done
