"""OpenAPI descriptions of the error answers the routes share."""

from __future__ import annotations

from typing import Any

from sloshless.app.schemas import ErrorResponse


def errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """``responses=`` entries for these status codes, all with :class:`ErrorResponse` bodies."""
    return {code: {"model": ErrorResponse} for code in codes}
