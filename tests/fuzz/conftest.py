"""The fuzz tests' fixtures: one scratch directory per module for the files they write."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory for generated files, shared by a module's examples (hypothesis runs many
    examples in one test call, so a function-scoped ``tmp_path`` would be shared anyway)."""
    return tmp_path_factory.mktemp("fuzz")
