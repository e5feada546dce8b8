"""The FastAPI application: REST under ``/api``, ``/ws/telemetry``, and the operator page at ``/``.

The lifespan builds the runtime (bridge + control loop), the telemetry hub and the viser view,
starts them, and on shutdown stops them in order: the robot first (braked to rest), then the
loop thread, the bridge, the view and its port.
"""

from __future__ import annotations

import itertools
import logging
import os
import time
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.staticfiles import StaticFiles

from sloshless.app.api import api_router
from sloshless.app.api.handlers import install_handlers
from sloshless.app.api.middleware import BodySizeLimit
from sloshless.app.bridges.base import RobotBridge
from sloshless.app.controllers import BuildWorker
from sloshless.app.goal_store import GoalStore
from sloshless.app.recordings import RecordingDirectory
from sloshless.app.runtime import Runtime
from sloshless.app.settings import Settings, get_settings
from sloshless.app.start import Start, make_bridge, resolve_start
from sloshless.app.ws import TelemetryHub
from sloshless.app.ws import router as ws_router
from sloshless.controller.kinematics import RobotModel

log = logging.getLogger(__name__)

BridgeFactory = Callable[[Settings, RobotModel, Start], RobotBridge]

VERSION = "0.1.0"
GOAL_DB = "sloshless.db"

DESCRIPTION = """Carry a cup of water with a Jackal + Kinova Jaco2 without spilling. SI units,
angles in rad (except *_deg), world z up, quaternions [w, x, y, z].

**Auth.** When the service has a token (`SLOSHLESS_TOKEN`), every route except `/api/health`
needs `Authorization: Bearer <token>` (the `HTTPBearer` security scheme); without a token the
schema declares no security at all.

**Errors.** Every 4xx/5xx body is `{"detail", "errors": [{"field", "reason"}]}`. A body that is
not JSON at all: 400 (`field: body`). A well-formed request that breaks the schema, or a rule the
schema cannot express (a payload that does not fit the tray, a goal the robot cannot reach):
422 naming the field. A method a path does not serve: 405 with an `Allow` header."""


def secure_openapi(app: FastAPI, settings: Settings) -> None:
    """Declare the bearer security scheme only where it applies: with a token, the protected
    routes keep FastAPI's ``HTTPBearer`` requirement; without one, the schema has no security
    scheme and no operation requires it (generated clients must not demand a header the service
    ignores)."""
    generate = app.openapi

    def openapi() -> dict:
        if app.openapi_schema is None:
            schema = generate()
            if settings.token is None:
                for ops in schema.get("paths", {}).values():
                    for op in ops.values():
                        if isinstance(op, dict):
                            op.pop("security", None)
                schema.get("components", {}).pop("securitySchemes", None)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]


def _start_relay(settings: Settings, runtime: Any, viewer: Any = None) -> Any:
    """MoveIt's plans checked and retimed over rosbridge (``settings.moveit_relay``), or None:
    in this process, for the payload the service carries when each plan comes; each plan
    played in the 3D view (``viewer``, where it runs and ``show_in_view``)."""
    if not settings.moveit_relay.enabled:
        return None
    from sloshless.app.bridges.moveit_relay import MoveItRelay
    from sloshless.controller.payload import as_payload
    from sloshless.controller.retime import retime
    from sloshless.controller.trajectory_check import check_with_track

    robot = RobotModel(runtime.robot.config)  # the relay's own model, never the loop's
    count = itertools.count(1)

    def retime_plan(req):
        payload = as_payload(runtime.scene.model)
        res = retime(req, robot=robot, payload=payload)
        if viewer is not None and settings.moveit_relay.show_in_view:
            shown = res.request if res.passes else req
            try:
                verdict, track = check_with_track(shown, robot, payload=payload)
                viewer.play_trajectory(
                    track, f"MoveIt plan {next(count)}"
                    + (" (retimed)" if res.passes else " (as planned)"), 1.0, False, verdict)
            except (ValueError, RuntimeError):  # the view went, or the plan cannot be drawn
                log.warning("a MoveIt plan could not be shown in the 3D view", exc_info=True)
        return res

    return MoveItRelay(settings.rosbridge.url, settings.moveit_relay, retime_plan).start()


def robot_for(settings: Settings) -> RobotModel:
    """The robot the service drives: ``settings.robot``'s description file, else the default
    robot.

    Raises:
        ValueError: the file cannot be used (one line naming the file and the field).
    """
    if settings.robot is None:
        return RobotModel()
    from sloshless.controller.robot_description import load_robot_description

    return RobotModel(load_robot_description(settings.robot))


def build_runtime(settings: Settings, bridge_factory: BridgeFactory = make_bridge) -> Runtime:
    """A runtime (not started) for ``settings``, its bridge made by ``bridge_factory``, with
    its records in the data directory: the goal database ``sloshless.db`` and (unless
    ``recording.enabled`` is false) the MCAP recordings in ``recordings/``."""
    robot = robot_for(settings)
    start = resolve_start(settings, robot)
    data = settings.resolved_data_dir()
    bridge = bridge_factory(settings, robot, start)
    recordings = (RecordingDirectory(data / "recordings", settings.recording)
                  if settings.recording.enabled else None)
    store = GoalStore(data / GOAL_DB, run=f"{os.getpid()}-{int(time.time())}",
                      robot=robot.description.name)
    worker = BuildWorker() if settings.controller_builds == "process" else None
    return Runtime(settings, bridge, scene=start.scene, robot_config=robot.config,
                   recordings=recordings, store=store, build_worker=worker)


def create_app(settings: Settings | None = None, bridge_factory: BridgeFactory = make_bridge,
               warm_controller: bool = True, runtime: Runtime | None = None) -> FastAPI:
    """The service for ``settings`` (default: :func:`get_settings`).

    Args:
        settings: deployment settings.
        bridge_factory: makes the robot bridge (tests pass their own robot here).
        warm_controller: build the default controller at start-up, in the background.
        runtime: an already started runtime to serve (``sloshless serve`` starts it first, so
            that a bad scenario or an unreachable robot is reported before anything listens);
            None: the lifespan builds and starts one.
    """
    settings = settings or get_settings()
    prebuilt = runtime

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        runtime = prebuilt
        if runtime is None:
            runtime = build_runtime(settings, bridge_factory)
            runtime.start(warm_controller=warm_controller)
        viewer = relay = None
        hub = TelemetryHub(runtime, settings.telemetry_hz, settings.ws_send_timeout_s)
        try:
            if settings.viewer:
                from sloshless.app.viewer import Viewer

                viewer = Viewer(runtime, settings)
                viewer.start()
                runtime.viewer_health = viewer.health
            hub.start()
            relay = _start_relay(settings, runtime, viewer)
            app.openapi()  # made now, not on the first GET /openapi.json: it takes the event
            # loop for about half a second, which no request should wait behind
            app.state.runtime = runtime
            app.state.telemetry_hub = hub
            app.state.viewer = viewer
            yield
        finally:
            app.state.runtime = None
            app.state.telemetry_hub = None
            if relay is not None:
                relay.close()
            runtime.stop()
            await hub.stop()
            if viewer is not None:
                viewer.stop()

    app = FastAPI(
        title="sloshless",
        version=VERSION,
        description=DESCRIPTION,
        lifespan=lifespan,
    )
    app.state.settings = settings
    secure_openapi(app, settings)
    app.state.runtime = None
    install_handlers(app)
    app.include_router(api_router)
    app.include_router(ws_router)
    if settings.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins,
                           allow_methods=["GET", "POST", "PUT", "DELETE"],
                           allow_headers=["Authorization", "Content-Type"])
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    frontend = settings.resolved_frontend_dir()
    if frontend.is_dir():
        app.mount("/", StaticFiles(directory=frontend, html=True), name="frontend")
    else:
        log.warning("operator page directory %s not found; serving the API only", frontend)
    return app
