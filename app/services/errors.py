"""Failures the services report; app.main turns each into its HTTP status."""

from __future__ import annotations


class ServiceError(Exception):
    """A request the protocol refuses, with a message for the participant's client."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class NotAuthenticated(ServiceError):
    """No participant token, or one that matches nobody (401)."""


class NotFound(ServiceError):
    """The thing asked for does not exist (404)."""


class Conflict(ServiceError):
    """The request is well-formed but not allowed in the participant's state (409)."""


class InvalidInput(ServiceError):
    """A value outside what the study allows (422), at ``field`` (e.g. ``points[1].qd``)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.reason = message
