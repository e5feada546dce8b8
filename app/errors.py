"""Domain errors of the service. Each carries its HTTP status; one handler maps them
(:mod:`app.api.handlers`)."""

from __future__ import annotations


class ServiceError(Exception):
    """Base of the service's domain errors.

    Attributes:
        status_code: HTTP status the API answers with.
        field: the request field at fault, if any (dotted path).
    """

    status_code = 400

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.field = field

    def __reduce__(self) -> tuple:
        """Pickled with its field (errors cross from the loop's process to the API's)."""
        return type(self), (self.message, self.field)


class InvalidInputError(ServiceError):
    """Well-formed but unacceptable input (e.g. a goal outside the workspace)."""

    status_code = 422


class InfeasibleGoalError(InvalidInputError):
    """A goal no controller can reach: outside the arena or the arm's reach."""


class ControllerUnavailableError(InvalidInputError):
    """A controller name that is not registered, or one whose dependencies are missing."""


class NotFoundError(ServiceError):
    status_code = 404


class ConflictError(ServiceError):
    """Valid, but not now (e-stop engaged, a goal is active, not on this bridge)."""

    status_code = 409


class UnauthorizedError(ServiceError):
    status_code = 401


class UnavailableError(ServiceError):
    """The service cannot do it at the moment (loop not running, bridge down)."""

    status_code = 503


class BridgeError(Exception):
    """The robot bridge failed (connection lost, twin error)."""
