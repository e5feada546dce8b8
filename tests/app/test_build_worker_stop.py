"""The build worker is stopped with everything it runs, even inside a build that does not
answer SIGTERM (a long C call of CasADi's): the service's stop neither waits for it for ever nor
leaves it, or its compiler, running."""

from __future__ import annotations

import threading
import time

import pytest

from sloshless.app.controllers import BuildWorker, WorkerClosedError
from sloshless.controller.registry import CONTROLLERS
from sloshless.controller.robot_config import default_robot_config
from sloshless.sims.loop import Scene
from tests.app.helpers import process_alive, wait_for


def test_close_ends_a_stuck_build_and_its_child(tmp_path, monkeypatch: pytest.MonkeyPatch
                                                ) -> None:
    pid_file = tmp_path / "pids"
    monkeypatch.setenv("STUCK_PID_FILE", str(pid_file))
    monkeypatch.setitem(CONTROLLERS, "stuck", "tests.app.stuck_controller:StuckController")
    worker = BuildWorker()
    errors: list[BaseException] = []

    def build() -> None:
        try:
            worker.build("stuck", default_robot_config(), Scene.of(None))
        except BaseException as exc:
            errors.append(exc)

    builder = threading.Thread(target=build, daemon=True)
    builder.start()
    pids = wait_for(lambda: pid_file.exists() and pid_file.read_text(), timeout=60.0)
    worker_pid, child_pid = map(int, pids.split())
    t0 = time.monotonic()
    worker.close()
    took = time.monotonic() - t0
    assert took < 5.0, took
    assert not process_alive(worker_pid)
    wait_for(lambda: not process_alive(child_pid), timeout=2.0)
    builder.join(5.0)
    assert len(errors) == 1 and isinstance(errors[0], WorkerClosedError), errors
    with pytest.raises(WorkerClosedError):  # closed for good: no new worker is spawned
        worker.build("stuck", default_robot_config(), Scene.of(None))
