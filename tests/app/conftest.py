"""Fixtures of the app tests: settings without the 3D view, a fake bridge, a test controller."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from sloshless.app.main import create_app
from sloshless.app.settings import Settings
from sloshless.controller import registry
from tests.app.fakes import FakeBridge

FAKE = "tests.app.fakes:ResolvedRateController"


@pytest.fixture(autouse=True)
def _fake_controller(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(registry.CONTROLLERS, "fake", FAKE)
    monkeypatch.setitem(registry.CONTROLLERS, "fake-position",
                        "tests.app.fakes:PositionOnlyController")
    monkeypatch.setitem(registry.CONTROLLERS, "fake-position-yaw",
                        "tests.app.fakes:PositionOnlyClaimingYaw")


@pytest.fixture
def settings(monkeypatch: pytest.MonkeyPatch) -> Settings:
    for key in ("SLOSHLESS_TOKEN", "SLOSHLESS_CONFIG_FILE", "SLOSHLESS_HOST"):
        monkeypatch.delenv(key, raising=False)
    # the fakes build in microseconds: on a thread (a build worker would add its start-up, a
    # few seconds, to every test; the real services' tests build in the worker)
    return Settings(viewer=False, controller="fake", controller_builds="thread")


@pytest.fixture
def bridge() -> FakeBridge:
    return FakeBridge()


def make_client(settings: Settings, bridge: FakeBridge) -> TestClient:
    app = create_app(settings, bridge_factory=lambda s, r, st: bridge, warm_controller=False)
    return TestClient(app)


@pytest.fixture
def client(settings: Settings, bridge: FakeBridge):
    with make_client(settings, bridge) as c:
        yield c
