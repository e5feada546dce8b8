"""One place that maps errors to HTTP answers (:class:`app.schemas.ErrorResponse` bodies).

Domain errors carry their status; validation errors are 422 naming each field and reason; any
other exception is a 500 without a traceback (logged on the server).
"""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import ValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException

from app.errors import ServiceError
from app.schemas import ErrorResponse, FieldError, object_error_field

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
    errors = validation_errors(list(exc.errors()), getattr(exc, "body", None))
    return error_response(422, _summary(errors), errors)


async def _pydantic_validation(request: Request, exc: ValidationError) -> JSONResponse:
    errors = validation_errors(exc.errors())
    return error_response(422, _summary(errors), errors)


#: FastAPI's answer when the JSON parser itself fails (e.g. RecursionError on deep nesting).
_BODY_PARSE_ERROR = "There was an error parsing the body"


async def _http_exception(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    if exc.status_code == 400 and exc.detail == _BODY_PARSE_ERROR:
        reason = "invalid JSON: cannot be parsed (nested too deeply?)"
        return error_response(400, f"body: {reason}", [FieldError(field="body", reason=reason)])
    return error_response(exc.status_code, str(exc.detail), headers=exc.headers)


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
