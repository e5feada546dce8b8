"""One place that maps errors to HTTP answers (:class:`app.schemas.ErrorResponse` bodies).

Domain errors carry their status; a body that is not JSON at all is a 400 (``field: body``,
"invalid JSON"); a well-formed request that breaks the schema or a rule is a 422 naming each field
and reason; a method a path does not serve is a 405 whose ``Allow`` header lists the methods it
does serve; any other exception is a 500 without a traceback (logged on the server).
"""

from __future__ import annotations

import logging
import re

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException

from sloshless.app.errors import ServiceError
from sloshless.app.schemas import ErrorResponse, FieldError, object_error_field

log = logging.getLogger(__name__)

#: Leading parts of a validation error location that name where, not what.
_LOC_PREFIXES = ("body", "query", "path", "header")


def error_response(status: int, detail: str, errors: list[FieldError] | None = None,
                   headers: dict[str, str] | None = None) -> JSONResponse:
    body = ErrorResponse(detail=detail, errors=errors or [])
    return JSONResponse(body.model_dump(), status_code=status, headers=headers)


def _payload_objects(body: object) -> list | None:
    """The raw list of payload objects of a request body (``{"objects": [...]}`` or a list)."""
    if isinstance(body, dict) and isinstance(body.get("objects"), list):
        return body["objects"]
    return body if isinstance(body, list) else None


def validation_errors(errors: list[dict], body: object = None) -> list[FieldError]:
    """Pydantic error dicts as ``field: reason`` pairs. An error inside a payload's
    ``objects.<i>`` names the object (from the raw ``body``) in its reason."""
    out = []
    objects = _payload_objects(body)
    for err in errors:
        loc = list(err.get("loc", ()))
        if loc and loc[0] in _LOC_PREFIXES:
            loc = loc[1:]
        field = ".".join(str(p) for p in loc) or "body"
        reason = str(err.get("msg", "invalid")).removeprefix("Value error, ")
        if err.get("type") == "json_invalid":
            field, reason = "body", f"invalid JSON: {err.get('ctx', {}).get('error', reason)}"
        elif objects is not None and len(loc) >= 2 and loc[0] == "objects":
            field, reason = object_error_field(loc, reason, objects)
        out.append(FieldError(field=field, reason=reason))
    return out


def _summary(errors: list[FieldError]) -> str:
    return "; ".join(f"{e.field}: {e.reason}" for e in errors)


async def _service_error(request: Request, exc: ServiceError) -> JSONResponse:
    errors = [FieldError(field=exc.field, reason=exc.message)] if exc.field else []
    detail = f"{exc.field}: {exc.message}" if exc.field else exc.message
    headers = {"WWW-Authenticate": "Bearer"} if exc.status_code == 401 else None
    return error_response(exc.status_code, detail, errors, headers)


async def _request_validation(request: Request, exc: RequestValidationError) -> JSONResponse:
    raw = list(exc.errors())
    errors = validation_errors(raw, getattr(exc, "body", None))
    if any(e.get("type") == "json_invalid" for e in raw):  # not JSON at all: malformed syntax
        bad = [e for e in errors if e.field == "body" and e.reason.startswith("invalid JSON")]
        return error_response(400, _summary(bad), bad)
    return error_response(422, _summary(errors), errors)


async def _pydantic_validation(request: Request, exc: ValidationError) -> JSONResponse:
    errors = validation_errors(exc.errors())
    return error_response(422, _summary(errors), errors)


_METHODS = frozenset({"GET", "PUT", "POST", "DELETE", "OPTIONS", "HEAD", "PATCH", "TRACE"})

#: FastAPI's answer when the JSON parser itself fails (e.g. RecursionError on deep nesting).
_BODY_PARSE_ERROR = "There was an error parsing the body"


async def _http_exception(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    if exc.status_code == 400 and exc.detail == _BODY_PARSE_ERROR:
        reason = "invalid JSON: cannot be parsed (nested too deeply?)"
        return error_response(400, f"body: {reason}", [FieldError(field="body", reason=reason)])
    if exc.status_code in (404, 405):
        # An API path asked with a method none of its routes serves falls through to the
        # operator page's static files (mounted at /), which answer 404 or 405 with their own
        # Allow; the answer is the API's: 405 with the methods the path's routes serve.
        allowed = allowed_methods(request.app, request.url.path)
        if allowed:
            allow = ", ".join(allowed)
            return error_response(405, f"{request.method} is not allowed on "
                                  f"{request.url.path}; allowed: {allow}",
                                  headers={**(exc.headers or {}), "Allow": allow})
    return error_response(exc.status_code, str(exc.detail), headers=exc.headers)


def allowed_methods(app: FastAPI, path: str) -> list[str]:
    """The HTTP methods the API serves on ``path``, as its OpenAPI schema documents them (sorted;
    empty: no API path matches, the path is the operator page's)."""
    templates = getattr(app.state, "path_methods", None)
    if templates is None:
        templates = []
        for template, ops in app.openapi().get("paths", {}).items():
            regex = re.compile("^" + re.sub(r"\\\{[^/]+?\\\}", "[^/]+", re.escape(template)) + "$")
            templates.append((regex, sorted(m.upper() for m in ops if m.upper() in _METHODS)))
        app.state.path_methods = templates
    return next((methods for regex, methods in templates if regex.match(path)), [])


async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
    log.exception("unhandled error on %s %s", request.method, request.url.path)
    return error_response(500, f"internal error: {type(exc).__name__}")


def install_handlers(app: FastAPI) -> None:
    """Register every handler on ``app``."""
    app.add_exception_handler(ServiceError, _service_error)
    app.add_exception_handler(RequestValidationError, _request_validation)
    app.add_exception_handler(ValidationError, _pydantic_validation)
    app.add_exception_handler(StarletteHTTPException, _http_exception)
    app.add_exception_handler(Exception, _unexpected)
