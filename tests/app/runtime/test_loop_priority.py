"""The control loop's thread runs at ``settings.loop_niceness`` (and under SCHED_FIFO with
``loop_scheduling: fifo``); where the system does not permit it (no CAP_SYS_NICE), the service
says so once and the loop runs at the niceness it has."""

from __future__ import annotations

import logging
import os
import threading

import pytest

from sloshless.app.runtime import Runtime, priority
from sloshless.app.settings import Settings
from tests.app.fakes import FakeBridge
from tests.app.helpers import wait_for


def _loop_niceness(rt: Runtime) -> int:
    return os.getpriority(os.PRIO_PROCESS, rt._thread.native_id)


def test_the_loop_thread_runs_at_the_niceness_set_and_only_it() -> None:
    mine = os.getpriority(os.PRIO_PROCESS, 0)
    want = min(mine + 3, 19)  # nicer than this process: permitted without privileges
    rt = Runtime(Settings(viewer=False, loop_niceness=want), FakeBridge())
    rt.start(warm_controller=False)
    try:
        wait_for(lambda: rt.stats.count > 5)
        assert _loop_niceness(rt) == want
        assert os.getpriority(os.PRIO_PROCESS, 0) == mine  # the caller's thread is as it was
    finally:
        rt.stop()


def test_a_niceness_not_permitted_is_warned_about_once_and_the_loop_runs(
        monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    def refuse(which: int, who: int, prio: int) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "setpriority", refuse)
    monkeypatch.setattr(priority, "_warned", threading.Event())  # (this process warned before)
    mine = os.getpriority(os.PRIO_PROCESS, 0)
    with caplog.at_level(logging.WARNING, logger="sloshless.app.runtime.priority"):
        for _ in range(2):  # (a loop started again)
            rt = Runtime(Settings(viewer=False, loop_niceness=-10), FakeBridge())
            rt.start(warm_controller=False)
            try:
                wait_for(lambda rt=rt: rt.stats.count > 20)
                assert rt.running and _loop_niceness(rt) == mine
            finally:
                rt.stop()
    warned = [r.getMessage() for r in caplog.records if "niceness" in r.getMessage()]
    assert len(warned) == 1 and "CAP_SYS_NICE" in warned[0] and "-10" in warned[0], warned


def _fifo_permitted() -> bool:
    """Whether this process may make a thread SCHED_FIFO (root, CAP_SYS_NICE or an rtprio
    limit), tried on a thread of its own."""
    result: list[bool] = []

    def probe() -> None:
        result.append(priority.run_realtime(1))

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(priority, "_warned_rt", threading.Event())
        t = threading.Thread(target=probe)
        t.start()
        t.join()
    return result[0]


def test_with_fifo_scheduling_the_loop_thread_alone_is_a_realtime_task() -> None:
    if not _fifo_permitted():
        pytest.skip("this machine does not permit SCHED_FIFO (no CAP_SYS_NICE, rtprio 0)")
    rt = Runtime(Settings(viewer=False, loop_scheduling="fifo", loop_rt_priority=40),
                 FakeBridge())
    rt.start(warm_controller=False)
    try:
        wait_for(lambda: rt.stats.count > 5)
        assert priority.is_realtime(rt._thread.native_id)
        assert os.sched_getparam(rt._thread.native_id).sched_priority == 40
        assert not priority.is_realtime()  # the caller's thread is as it was
        assert rt.health().loop.scheduling == "fifo"
    finally:
        rt.stop()
    rt = Runtime(Settings(viewer=False, loop_scheduling="other"), FakeBridge())
    rt.start(warm_controller=False)
    try:
        wait_for(lambda: rt.stats.count > 5)
        assert not priority.is_realtime(rt._thread.native_id)
        assert rt.health().loop.scheduling == "other"
    finally:
        rt.stop()


def test_fifo_not_permitted_is_warned_about_once_and_the_loop_runs_as_an_ordinary_task(
        monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    def refuse(pid: int, policy: int, param: object) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    monkeypatch.setattr(priority, "_warned_rt", threading.Event())
    with caplog.at_level(logging.WARNING, logger="sloshless.app.runtime.priority"):
        for _ in range(2):
            rt = Runtime(Settings(viewer=False, loop_scheduling="fifo"), FakeBridge())
            rt.start(warm_controller=False)
            try:
                wait_for(lambda rt=rt: rt.stats.count > 20)
                assert rt.running and rt.health().loop.scheduling == "other"
            finally:
                rt.stop()
    warned = [r.getMessage() for r in caplog.records if "SCHED_FIFO" in r.getMessage()]
    assert len(warned) == 1 and "CAP_SYS_NICE" in warned[0], warned
