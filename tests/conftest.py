"""Every test keeps its records (recordings, goal database) in a directory of its own, never in
the user's data directory: ``SLOSHLESS_DATA_DIR`` points into the test's ``tmp_path`` before any
fixture builds settings or starts a service (subprocesses inherit it)."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def _data_dir(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SLOSHLESS_DATA_DIR", str(tmp_path_factory.mktemp("data")))
