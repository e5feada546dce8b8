"""The control loop's CPU priority (``settings.loop_niceness``).

On Linux a niceness belongs to a thread, and a thread (or process) started from it inherits it.
The loop process sets it on its main thread before it starts any other, so that every thread of
the loop process runs at it: the loop, and the threads that answer the API's calls (an e-stop
must not wait behind the loop for the CPU), while the API process keeps its own. The build and
plan workers set their own (``app.controllers``). With the loop on a thread of the API process
(``settings.loop_process`` false) only the loop's thread is raised.
"""

from __future__ import annotations

import logging
import os
import threading

log = logging.getLogger(__name__)

_warned = threading.Event()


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
