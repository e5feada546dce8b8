"""Deployment settings: defaults, environment, YAML file, validation messages, caching."""

from __future__ import annotations

from pathlib import Path

import pytest

from sloshless.app import settings as settings_mod
from sloshless.app.settings import Settings, get_settings, load_settings


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    import os

    for key in list(os.environ):
        if key.startswith("SLOSHLESS_"):
            monkeypatch.delenv(key)


def test_defaults() -> None:
    s = Settings()
    assert (s.host, s.port, s.viser_port, s.bridge) == ("127.0.0.1", 8000, 8080, "sim")
    assert s.token is None and s.cors_origins == []
    assert (s.control_hz, s.telemetry_hz) == (100.0, 50.0)
    assert s.scenario == "straight-2m"
    # the topics are the robot file's (app.bridges.rosbridge.resolve_topics) unless set
    assert s.rosbridge.cmd_vel_topic is None and s.rosbridge.joint_state_topic is None
    assert s.resolved_frontend_dir() == Path(settings_mod.__file__).parent.parent / "frontend"


def test_environment_with_prefix_and_nesting(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SLOSHLESS_PORT", "9001")
    monkeypatch.setenv("SLOSHLESS_TOKEN", "a-long-token")
    monkeypatch.setenv("SLOSHLESS_ROSBRIDGE__URL", "ws://robot.local:9090")
    monkeypatch.setenv("SLOSHLESS_CORS_ORIGINS", '["http://ops.example"]')
    monkeypatch.setenv("SLOSHLESS_NOT_A_FIELD", "ignored")
    s = load_settings()
    assert s.port == 9001 and s.token.get_secret_value() == "a-long-token"
    assert s.rosbridge.url == "ws://robot.local:9090"
    assert s.cors_origins == ["http://ops.example"]
    assert "a-long-token" not in repr(s)
    assert load_settings(port=9100).port == 9100  # flags win over the environment


def test_yaml_config_file(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    f = tmp_path / "sloshless.yaml"
    f.write_text("viser_port: 8181\narena: {x_min: -3, x_max: 3, y_min: -2, y_max: 2}\n")
    monkeypatch.setenv("SLOSHLESS_CONFIG_FILE", str(f))
    monkeypatch.setenv("SLOSHLESS_VISER_PORT", "8282")
    s = load_settings()
    assert s.arena.x_max == 3 and s.viser_port == 8282  # env beats the file
    f.write_text("viser_prot: 8181\n")
    with pytest.raises(ValueError, match="viser_prot: Extra inputs are not permitted"):
        load_settings()
    monkeypatch.setenv("SLOSHLESS_CONFIG_FILE", str(tmp_path / "missing.yaml"))
    with pytest.raises(FileNotFoundError, match="missing.yaml"):
        load_settings()


@pytest.mark.parametrize("kwargs, message", [
    ({"port": 70000}, "port: Input should be less than or equal to 65535"),
    ({"bridge": "ros"}, "bridge: Input should be 'sim' or 'rosbridge'"),
    ({"control_hz": float("nan")}, "control_hz"),
    ({"token": "short"}, "token: must be at least 8 characters"),
    ({"rosbridge": {"url": "http://x"}}, "rosbridge.url: must start with ws://"),
    ({"arena": {"x_min": 1, "x_max": 0}}, "arena"),
    ({"start_pose": (0.0, float("inf"), 0.0)}, "start_pose"),
])
def test_bad_values_name_the_field(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match="invalid settings") as info:
        load_settings(**kwargs)
    assert message in str(info.value)


def test_get_settings_is_cached_and_lazy(monkeypatch: pytest.MonkeyPatch) -> None:
    get_settings.cache_clear()
    monkeypatch.setenv("SLOSHLESS_PORT", "8123")
    try:
        assert get_settings() is get_settings()
        assert get_settings().port == 8123
    finally:
        get_settings.cache_clear()
