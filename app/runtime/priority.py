"""The control loop's CPU priority (``settings.loop_niceness``, ``settings.loop_scheduling``).

On Linux a niceness belongs to a thread, and a thread (or process) started from it inherits it.
The loop process sets it on its main thread before it starts any other, so that every thread of
the loop process runs at it: the loop, and the threads that answer the API's calls (an e-stop
must not wait behind the loop for the CPU), while the API process keeps its own. The build and
plan workers set their own (``app.controllers``). With the loop on a thread of the API process
(``settings.loop_process`` false) only the loop's thread is raised.

With ``loop_scheduling: fifo`` the loop's thread (only it) also runs under ``SCHED_FIFO`` at
``loop_rt_priority``, as ros2_control's controller manager does: a ready real-time thread takes
its CPU from every ordinary task at once, so a busy machine delays its ticks by microseconds, not
by the scheduler's time slices. The policy is set with ``SCHED_RESET_ON_FORK``: a thread or
process it starts runs as an ordinary task. Not permitted (CAP_SYS_NICE or an ``rtprio`` limit,
which a container may lack), a warning is logged once and the loop runs at its niceness.
"""

from __future__ import annotations

import logging
import os
import threading

log = logging.getLogger(__name__)

_warned = threading.Event()
_warned_rt = threading.Event()


def _threads() -> list[int]:
    """Every thread of this process (Linux: ``/proc/self/task``; elsewhere the calling one)."""
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [threading.get_native_id()]


def run_at_niceness(niceness: int, whole_process: bool = False) -> bool:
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
            log.warning("control loop: cannot run at niceness %d (%s; needs CAP_SYS_NICE): "
                        "running at %d", niceness, exc.strerror or exc,
                        os.getpriority(os.PRIO_PROCESS, tid))
        return False


def run_realtime(priority: int) -> bool:
    """Run the calling thread under ``SCHED_FIFO`` at ``priority`` (1-99, higher first; threads
    and processes it starts run as ordinary tasks); whether it does. Where that is not
    permitted (or not Linux) a warning is logged, once per process, and it runs on as it was."""
    try:
        policy = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)
        os.sched_setscheduler(0, policy, os.sched_param(priority))  # 0: this thread (Linux)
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
