"""Dependencies of the routes: the runtime and the token check."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, Request, WebSocket
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from sloshless.app.errors import UnauthorizedError, UnavailableError
from sloshless.app.runtime import Runtime
from sloshless.app.settings import Settings

_bearer = HTTPBearer(auto_error=False, description="the service's token (SLOSHLESS_TOKEN)")


# The dependencies are coroutines: they never block, and a plain function would cost each
# request a hop to the thread pool and back (three per request: measured ~1.8 ms per GET
# /api/state served on this VM before, with 4 clients queueing behind each other).


async def get_runtime(request: Request) -> Runtime:
    """The runtime the app's lifespan started."""
    runtime = getattr(request.app.state, "runtime", None)
    if runtime is None:
        raise UnavailableError("the service is not running")
    return runtime


async def get_settings_dep(request: Request) -> Settings:
    return request.app.state.settings


RuntimeDep = Annotated[Runtime, Depends(get_runtime)]
SettingsDep = Annotated[Settings, Depends(get_settings_dep)]


def token_matches(settings: Settings, presented: str | None) -> bool:
    """Whether ``presented`` is the configured token (always True when none is set)."""
    if settings.token is None:
        return True
    if not presented:
        return False
    return hmac.compare_digest(presented.encode(), settings.token.get_secret_value().encode())


async def require_token(
    settings: SettingsDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    """Reject the request unless it carries ``Authorization: Bearer <token>`` (when a token is
    configured)."""
    if settings.token is None:
        return
    if credentials is None or credentials.scheme.lower() != "bearer":
        raise UnauthorizedError("this endpoint needs 'Authorization: Bearer <token>'",
                                field="Authorization")
    if not token_matches(settings, credentials.credentials):
        raise UnauthorizedError("wrong token", field="Authorization")


WS_TOKEN_SUBPROTOCOL = "bearer"


def websocket_token(websocket: WebSocket) -> tuple[str | None, str | None]:
    """The token a WebSocket client presented, and the subprotocol to accept.

    Accepted forms: query parameter ``?token=...``, or the subprotocols ``["bearer", <token>]``
    (browsers cannot set headers on WebSockets), or an ``Authorization: Bearer`` header.
    """
    token = websocket.query_params.get("token")
    if token:
        return token, None
    protocols = [p.strip() for p in websocket.headers.get("sec-websocket-protocol", "").split(",")]
    if len(protocols) >= 2 and protocols[0] == WS_TOKEN_SUBPROTOCOL:
        return protocols[1], WS_TOKEN_SUBPROTOCOL
    auth = websocket.headers.get("authorization", "")
    if auth.lower().startswith("bearer "):
        return auth[7:].strip(), None
    return None, None


AuthDep = Depends(require_token)
