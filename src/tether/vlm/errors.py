"""Errors of the VLM clients: each says why a request failed and how many it took.

The backends turn them into :class:`~tether.interfaces.PlannerError` /
:class:`~tether.interfaces.EvaluatorError`, which carry the same counts as a ``CallStats``.
"""

from __future__ import annotations

from tether.errors import TetherError


class VLMError(TetherError):
    """A VLM request failed.

    ``reason`` is a short, stable word for counting ("timeout", "http 429", "connection",
    "bad body", "empty", "config", "error"); ``requests`` and ``retry_reasons`` say how many
    requests the call sent and why each retry was needed; ``bytes_sent`` and ``seconds`` what it
    cost. ``status`` is the last HTTP status, if any.
    """

    reason = "error"

    def __init__(self, message: str, *, reason: str | None = None, status: int | None = None,
                 requests: int = 0, retry_reasons: tuple[str, ...] = (), bytes_sent: int = 0,
                 seconds: float = 0.0) -> None:
        super().__init__(message)
        if reason is not None:
            self.reason = reason
        self.status = status
        self.requests = requests
        self.retry_reasons = tuple(retry_reasons)
        self.bytes_sent = bytes_sent
        self.seconds = seconds

    @property
    def attempts(self) -> int:
        """Requests sent (the older name for :attr:`requests`)."""
        return self.requests


class VLMConfigError(VLMError):
    """The client or its settings cannot be used: missing API key, model or SDK, a bad setting."""

    reason = "config"


class VLMInputError(VLMError):
    """What the caller asked for cannot be sent (a missing camera, no images, an unknown target)."""

    reason = "input"


class VLMHTTPError(VLMError):
    """The server answered with an error status (``status``)."""


class VLMTimeoutError(VLMError):
    """The request did not finish within its timeout."""

    reason = "timeout"


class VLMConnectionError(VLMError):
    """The server could not be reached, or the connection broke."""

    reason = "connection"


class VLMReplyError(VLMError):
    """The server answered, but with no usable text: an empty or blocked answer, or a body that is
    not the API's JSON."""

    reason = "empty"
