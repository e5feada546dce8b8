"""Every test keeps its records (recordings, goal database) in a directory of its own, never in
the user's data directory: ``SLOSHLESS_DATA_DIR`` points into the test's ``tmp_path`` before any
function-scoped fixture builds settings or starts a service, and into one directory of the run
for module- and session-scoped ones (subprocesses inherit it)."""

from __future__ import annotations

import os
import shutil
import tempfile

import pytest

_RUN_DIR = tempfile.mkdtemp(prefix="sloshless-test-data-")


def pytest_configure(config: pytest.Config) -> None:
    os.environ["SLOSHLESS_DATA_DIR"] = _RUN_DIR


def pytest_unconfigure(config: pytest.Config) -> None:
    shutil.rmtree(_RUN_DIR, ignore_errors=True)


@pytest.fixture(autouse=True)
def _data_dir(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SLOSHLESS_DATA_DIR", str(tmp_path_factory.mktemp("data")))
