"""The REST API: routes under ``/api``, their dependencies, and the error handlers."""

from sloshless.app.api.router import api_router

__all__ = ["api_router"]
