"""``sloshless serve`` refuses what it must, with one clear line and no traceback."""

from __future__ import annotations

import socket

import pytest

from sloshless.app.cli import build_parser, main


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    import os

    for key in list(os.environ):
        if key.startswith("SLOSHLESS_"):
            monkeypatch.delenv(key)
    monkeypatch.setenv("SLOSHLESS_DATA_DIR", str(tmp_path))  # records never in the user's


def test_serve_flags() -> None:
    args = build_parser().parse_args(["serve", "--bridge", "rosbridge", "--host", "127.0.0.1",
                                      "--port", "8001", "--viser-port", "8081"])
    assert (args.bridge, args.host, args.port, args.viser_port) == ("rosbridge", "127.0.0.1",
                                                                     8001, 8081)
    with pytest.raises(SystemExit):
        build_parser().parse_args(["serve", "--bridge", "gazebo"])


def test_public_host_without_token_is_refused(capsys: pytest.CaptureFixture) -> None:
    assert main(["serve", "--host", "0.0.0.0", "--no-viewer"]) == 2
    err = capsys.readouterr().err
    assert "refusing to listen on '0.0.0.0' without a token" in err
    assert "SLOSHLESS_TOKEN" in err and "Traceback" not in err


def test_port_in_use_is_a_clear_error(capsys: pytest.CaptureFixture) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        assert main(["serve", "--port", str(port), "--no-viewer"]) == 2
    err = capsys.readouterr().err
    assert f"cannot listen on 127.0.0.1:{port}" in err


def test_unreachable_robot_is_a_clear_error(capsys: pytest.CaptureFixture,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SLOSHLESS_ROSBRIDGE__URL", "ws://127.0.0.1:1")
    monkeypatch.setenv("SLOSHLESS_ROSBRIDGE__CONNECT_TIMEOUT_S", "0.5")
    assert main(["serve", "--bridge", "rosbridge", "--port", "0", "--no-viewer"]) == 2
    err = capsys.readouterr().err
    assert "rosbridge bridge" in err and "ws://127.0.0.1:1" in err


def test_bad_scenario_is_a_clear_error(capsys: pytest.CaptureFixture) -> None:
    assert main(["serve", "--scenario", "no-such-scenario", "--port", "0", "--no-viewer"]) == 2
    assert "no-such-scenario" in capsys.readouterr().err


def test_a_bad_nmpc_config_in_the_scenario_is_one_clear_line(
        capsys: pytest.CaptureFixture, tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\ncontroller: nmpc\ncontroller_config: {horizon_steps: 20}\n"
                   "goals:\n  - {position: [1.0, 0.0, 0.75]}\nduration: 5.0\n")
    assert main(["serve", "--scenario", str(bad), "--port", "0", "--no-viewer", "--play"]) == 2
    assert capsys.readouterr().err.endswith(
        "error: controller 'nmpc': horizon_steps: unknown field\n")


def test_a_query_token_never_reaches_the_log(caplog: pytest.LogCaptureFixture) -> None:
    import logging

    from sloshless.app.commands.serve import redact_tokens_in_logs

    redact_tokens_in_logs()
    redact_tokens_in_logs()  # idempotent
    log = logging.getLogger("uvicorn.error")
    assert sum(type(f).__name__ == "RedactTokens" for f in log.filters) == 1
    with caplog.at_level(logging.INFO, logger="uvicorn.error"):
        log.info('%s - "WebSocket %s" [accepted]', "127.0.0.1:5",
                 "/ws/telemetry?token=s3cret%2Btoken&x=1")
        log.info('%s - "WebSocket %s" 403', "127.0.0.1:6", "/ws/telemetry?a=1&token=wrong")
    text = caplog.text
    assert "s3cret" not in text and "wrong" not in text
    assert "/ws/telemetry?token=***&x=1" in text and "?a=1&token=***" in text


def test_the_service_socket_answers_kept_alive_connections_without_nagle_delays() -> None:
    """serve's own listening socket names TCP, so asyncio sets TCP_NODELAY on each connection
    it accepts (without it every response on a kept-alive connection after the first waited
    about 40 ms for the client's delayed ACK)."""
    import asyncio

    from sloshless.app.commands.serve import bind

    sock = bind("127.0.0.1", 0)
    assert sock.proto == socket.IPPROTO_TCP
    port = sock.getsockname()[1]
    nodelay: list[int] = []

    async def main() -> None:
        def accepted(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            s = writer.get_extra_info("socket")
            nodelay.append(s.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY))
            writer.close()

        server = await asyncio.start_server(accepted, sock=sock)
        async with server:
            _, w = await asyncio.open_connection("127.0.0.1", port)
            for _ in range(100):
                if nodelay:
                    break
                await asyncio.sleep(0.01)
            w.close()

    asyncio.run(main())
    assert nodelay and nodelay[0] != 0, nodelay
