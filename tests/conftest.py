"""Every test keeps its records (recordings, goal database) in a directory of its own, never in
the user's data directory: ``SLOSHLESS_DATA_DIR`` points into the test's ``tmp_path`` before any
function-scoped fixture builds settings or starts a service, and into one directory of the run
for module- and session-scoped ones (subprocesses inherit it).

On an empty NMPC code cache (a new machine, CI) the run starts ``sloshless prepare`` beside the
tests, at a lower priority: it compiles the shipped scenarios' controllers on the CPU the tests
leave idle, most used first, and a test that needs one meanwhile waits for that build instead of
compiling it again (:func:`controller.nmpc.codegen.build_lock`). The modules with a ``slow`` test
run last (:func:`pytest_collection_modifyitems`), so that the quick ones keep the other core busy
while ``prepare`` compiles, instead of a service test waiting for a build at the start."""

from __future__ import annotations

import contextlib
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

_RUN_DIR = tempfile.mkdtemp(prefix="sloshless-test-data-")
#: The shipped scenarios in the order the suite first needs their controllers (most used first).
PREPARE_ORDER = ("straight-2m", "pillar", "waiter", "low-friction", "two-cups", "crossing",
                 "thrown-ball", "goal-side", "goal-behind", "two-goal")
_prepare: subprocess.Popen | None = None
ROBOTS = Path(__file__).resolve().parents[1] / "controller" / "data" / "robots"
#: The other robots the suite runs the NMPC on, with a scenario each, prepared after the default
#: robot's scenarios: a 7-DOF arm (tests/sims/test_runner_robots.py), an omnidirectional and a
#: fixed base (tests/sims/test_runner_bases.py).
OTHER_ROBOTS = ((ROBOTS / "jackal-gen3.yaml", "straight-2m"),
                (ROBOTS / "ridgeback-ur5e.yaml", "goal-side"),
                (ROBOTS / "table-ur5e.yaml", "table-reach"))


def _start_prepare() -> subprocess.Popen | None:
    """``sloshless prepare`` of :data:`PREPARE_ORDER`, then of :data:`OTHER_ROBOTS`, one build
    at a time at niceness 10, when the NMPC code cache holds nothing yet (its log:
    ``prepare.log`` in the run's directory)."""
    from sloshless.controller.nmpc.codegen import default_cache_dir

    cache = default_cache_dir()
    if cache.is_dir() and any(cache.glob("*.so")):
        return None
    log = open(Path(_RUN_DIR) / "prepare.log", "w")  # the child writes it
    cli = shlex.join([sys.executable, "-m", "sloshless.app.cli", "prepare", "--jobs", "1"])
    script = "; ".join([f"{cli} {shlex.join(PREPARE_ORDER)}"] + [
        f"{cli} --robot {shlex.quote(str(path))} {shlex.quote(name)}"
        for path, name in OTHER_ROBOTS])
    return subprocess.Popen(["sh", "-c", script], stdout=log, stderr=subprocess.STDOUT,
                            preexec_fn=lambda: os.nice(10), start_new_session=True)


def pytest_configure(config: pytest.Config) -> None:
    global _prepare
    os.environ["SLOSHLESS_DATA_DIR"] = _RUN_DIR
    if not hasattr(config, "workerinput"):
        _prepare = _start_prepare()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Every module that has a ``slow`` test after the modules that have none, each module's
    tests together and in their order (a module-scoped fixture is set up once)."""
    slow = {item.path for item in items if item.get_closest_marker("slow") is not None}
    items.sort(key=lambda item: item.path in slow)  # stable: the order within each group kept


def pytest_unconfigure(config: pytest.Config) -> None:
    if _prepare is not None and _prepare.poll() is None:  # the shell and its prepare
        with contextlib.suppress(ProcessLookupError):
            os.killpg(_prepare.pid, signal.SIGTERM)
        try:
            _prepare.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(_prepare.pid, signal.SIGKILL)
    shutil.rmtree(_RUN_DIR, ignore_errors=True)


@pytest.fixture(autouse=True)
def _data_dir(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SLOSHLESS_DATA_DIR", str(tmp_path_factory.mktemp("data")))
