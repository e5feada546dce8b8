"""``sloshless serve``: the operator service in one process.

uvicorn (REST, WebSocket, operator page), the viser 3D view on its own port, the 100 Hz control
loop and the robot bridge (the pybullet twin by default). SIGINT/SIGTERM brake the robot first,
then shut down in order.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import os
import re
import signal
import socket
import sys
from collections.abc import Iterator
from pathlib import Path
from types import FrameType

from sloshless.app.settings import CONFIG_FILE_ENV, Settings, load_settings


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="start the operator service (REST, WebSocket, 3D view) on "
                       "the pybullet twin or a real robot")
    p.add_argument("--bridge", choices=["sim", "rosbridge"],
                   help="robot to drive (default: sim, the pybullet twin)")
    p.add_argument("--host", help="address to bind (default 127.0.0.1; any other needs "
                   "SLOSHLESS_TOKEN)")
    p.add_argument("--port", type=int, help="HTTP port (default 8000)")
    p.add_argument("--viser-port", type=int, help="3D view port (default 8080)")
    p.add_argument("--foxglove-port", type=int, help="also serve Foxglove's live WebSocket "
                   "protocol on this port (127.0.0.1 only; default off)")
    p.add_argument("--scenario", help="scenario name or YAML whose start the twin uses "
                   "(default straight-2m)")
    p.add_argument("--controller", help="controller of goals that name none (default nmpc)")
    p.add_argument("--robot", metavar="FILE", help="robot description file (default: "
                   "$SLOSHLESS_ROBOT, else controller/data/robots/jackal-j2n6s300.yaml)")
    p.add_argument("--play", action="store_true", help="run the scenario's goals (and its "
                   "estop_at) from the start, as `sim run` does, once its controller is built")
    p.add_argument("--no-viewer", action="store_true", help="do not start the 3D view")
    p.add_argument("--config", type=Path, help=f"YAML settings file (same as {CONFIG_FILE_ENV})")
    p.add_argument("--log-level", default="info",
                   choices=["critical", "error", "warning", "info", "debug"])
    p.set_defaults(func=run)


#: A token passed in a URL's query (``/ws/telemetry?token=...``), as uvicorn logs the path.
_QUERY_TOKEN = re.compile(r"([?&]token=)[^&\s\"']*")
#: The loggers uvicorn writes request paths to.
UVICORN_LOGGERS = ("uvicorn.error", "uvicorn.access")


class RedactTokens(logging.Filter):
    """Replace the value of a ``token`` query parameter with ``***`` in a log record (uvicorn
    logs every WebSocket handshake with its full query string at INFO)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.args, tuple):
            record.args = tuple(_QUERY_TOKEN.sub(r"\1***", a) if isinstance(a, str) else a
                                for a in record.args)
        if isinstance(record.msg, str):
            record.msg = _QUERY_TOKEN.sub(r"\1***", record.msg)
        return True


def redact_tokens_in_logs() -> None:
    """Install :class:`RedactTokens` on uvicorn's loggers (idempotent)."""
    for name in UVICORN_LOGGERS:
        logger = logging.getLogger(name)
        if not any(isinstance(f, RedactTokens) for f in logger.filters):
            logger.addFilter(RedactTokens())


def bind(host: str, port: int) -> socket.socket:
    """A listening TCP socket on ``host:port``. Made with ``IPPROTO_TCP`` named: asyncio sets
    ``TCP_NODELAY`` on the connections it accepts only for a socket whose ``proto`` says TCP,
    and without it every response on a kept-alive connection after the first waits about 40 ms
    for the client's delayed ACK (Nagle's algorithm holds back the body behind the headers).

    Raises:
        ValueError: the address cannot be bound (in use, not this machine's).
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise ValueError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    sock.listen(128)
    sock.set_inheritable(True)
    return sock


def urls(settings: Settings, port: int, viser_port: int | None) -> list[str]:
    host = "127.0.0.1" if settings.host in ("0.0.0.0", "::") else settings.host
    host = f"[{host}]" if ":" in host else host
    lines = [f"operator page  http://{host}:{port}/",
             f"REST API docs  http://{host}:{port}/docs",
             f"telemetry      ws://{host}:{port}/ws/telemetry"]
    if viser_port is not None:
        lines.insert(1, f"3D view        http://{host}:{viser_port}/")
    return lines


def _scenario_play(settings: Settings, controller: str | None):
    from sloshless.app.start import scenario_path
    from sloshless.sims.playback import ScenarioPlay
    from sloshless.sims.scenario import load_scenario

    return ScenarioPlay(load_scenario(scenario_path(settings.scenario)), controller)


def run(args: argparse.Namespace) -> int:
    if args.config is not None:
        os.environ[CONFIG_FILE_ENV] = str(args.config)
    settings = load_settings(
        host=args.host, port=args.port, viser_port=args.viser_port, bridge=args.bridge,
        foxglove_port=args.foxglove_port,
        scenario=args.scenario, controller=args.controller, robot=args.robot,
        viewer=False if args.no_viewer else None)
    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s %(name)s: %(message)s")
    return serve(settings, play=args.play, play_controller=args.controller,
                 log_level=args.log_level)


def serve(settings: Settings | None = None, *, play: bool = False,
          play_controller: str | None = None, log_level: str = "info") -> int:
    """Run the operator service until SIGINT or SIGTERM, as ``sloshless serve`` does: REST,
    WebSocket and the page on ``settings.host:settings.port``, the 3D view, the control loop
    (in a process of its own unless ``settings.loop_process`` is off) and the bridge; on the
    signal the robot brakes first, then everything stops in order.

    Args:
        settings: the service's settings (default: :func:`load_settings`, from the environment
            and ``$SLOSHLESS_CONFIG``).
        play: run the scenario's goals from the start (``--play``).
        play_controller: the controller those goals use (None: the scenario's own).
        log_level: uvicorn's and the loop process's log level.

    Returns:
        the exit code: 0 stopped, 130 stopped by SIGINT, 1 the service did not start.

    Raises:
        ValueError: the bridge or the ``--play`` scenario's controller could not start, or the
            port is taken (the message says which).
    """
    import uvicorn

    from sloshless.app.errors import BridgeError, ServiceError
    from sloshless.app.main import build_runtime, create_app
    from sloshless.app.runtime.priority import run_at_niceness
    from sloshless.app.runtime.process import LoopProcess

    settings = settings or load_settings()
    sys.setswitchinterval(settings.gil_switch_interval_s)  # the loop waits less for the GIL
    if settings.foxglove_port:  # taken: say so before the loop starts
        from sloshless.app.foxglove_live import HOST

        try:
            bind(HOST, settings.foxglove_port).close()
        except ValueError as exc:
            raise ValueError(f"--foxglove-port: {exc}") from None
    sock = bind(settings.host, settings.port)
    port = sock.getsockname()[1]
    try:
        runtime = (LoopProcess(settings, log_level=log_level)
                   if settings.loop_process else build_runtime(settings))
        if play:
            runtime.play(_scenario_play(settings, play_controller))
    except BaseException:
        sock.close()
        raise
    try:
        runtime.start()
    except BridgeError as exc:
        sock.close()
        raise ValueError(f"{settings.bridge} bridge: {exc}") from None
    except ServiceError as exc:  # --play: the scenario's controller cannot be built
        sock.close()
        if not settings.loop_process:
            runtime.bridge.close()
        raise ValueError(f"--play: {exc}") from None
    except BaseException:
        sock.close()
        raise
    live = None
    if settings.foxglove_port is not None:
        from sloshless.app.foxglove_live import FoxgloveLive

        try:
            live = FoxgloveLive(runtime, settings.foxglove_port)
        except ValueError:
            sock.close()
            runtime.stop()
            raise
    if settings.loop_process:  # (the loop process keeps the priority it started with)
        run_at_niceness(settings.api_niceness, whole_process=True, what="the API process")
    app = create_app(settings, runtime=runtime)

    class Server(uvicorn.Server):
        async def startup(self, sockets: list[socket.socket] | None = None) -> None:
            await super().startup(sockets=sockets)
            if not self.should_exit:
                viewer = app.state.viewer
                print("sloshless serve: " + settings.bridge + " bridge, "
                      + f"{settings.control_hz:g} Hz control loop", flush=True)
                for line in urls(settings, port, viewer.port if viewer else None):
                    print("  " + line, flush=True)
                if live is not None:
                    print(f"  foxglove       ws://127.0.0.1:{live.port}", flush=True)
                print("  payload        " + ", ".join(runtime.payload.names), flush=True)

        def handle_exit(self, sig: int, frame: FrameType | None) -> None:
            rt = getattr(app.state, "runtime", None)
            if rt is not None:
                rt.emergency_stop_now()  # brake first, then the orderly shutdown
            signals.append(sig)
            super().handle_exit(sig, frame)

        @contextlib.contextmanager
        def capture_signals(self) -> Iterator[None]:
            with super().capture_signals():
                yield
                self._captured_signals.clear()  # shut down cleanly: do not re-raise

    signals: list[int] = []

    # no permessage-deflate: it would compress every telemetry frame again for each client
    config = uvicorn.Config(app, log_level=log_level, lifespan="on",
                            access_log=log_level == "debug", timeout_graceful_shutdown=5,
                            ws_per_message_deflate=False)
    redact_tokens_in_logs()  # after Config, which (re)configures uvicorn's loggers
    server = Server(config)
    try:
        asyncio.run(server.serve(sockets=[sock]))
    finally:
        sock.close()
        if live is not None:
            live.stop()
        if runtime.running:
            runtime.stop()
    if not server.started:
        print("sloshless serve: the service did not start", file=sys.stderr)
        return 1
    print("sloshless serve: stopped", flush=True)
    return 130 if signal.SIGINT in signals else 0
