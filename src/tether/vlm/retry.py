"""One retry loop for every VLM client: backoff, a total time budget, and a count of what happened.

Play runs for hours against services that rate-limit (429), fail (5xx), stall or drop
connections, so transient failures are retried with jittered exponential backoff, but never past
the call's budget: no retry starts once it is spent, and the last request's timeout is cut to
what is left. Every request is counted, with why each retry was needed, whether the call
succeeds or not, so a run's log can say what its VLM cost.

Each request is bounded by the wall clock, not only by the SDK's HTTP timeout (which applies to
each wait for the server separately, so a server that trickles bytes, or a busy machine, could
stretch it): the request runs in a worker thread, and when its time is up the call moves on and
counts a timeout. The SDK gets the same timeout, so an abandoned request ends soon after.
"""

from __future__ import annotations

import logging
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from tether.vlm.errors import VLMError, VLMTimeoutError
from tether.vlm.settings import VLMSettings

log = logging.getLogger(__name__)

JITTER = 0.25  # up to this fraction is added to each backoff wait


@dataclass(frozen=True)
class Fault:
    """One failed request: how to report it and whether another try may help."""

    kind: type[VLMError]
    reason: str  # the counted word: "http 429", "timeout", "connection", "bad body", ...
    detail: str  # the exception's text, whitespace flattened
    status: int | None = None
    retryable: bool = False
    retry_after: float | None = None  # seconds the server asked us to wait (Retry-After)


@dataclass(frozen=True)
class Exchange:
    """A successful call: the reply text and what getting it took."""

    text: str
    requests: int
    retry_reasons: tuple[str, ...]
    bytes_sent: int
    seconds: float


def backoff_delay(settings: VLMSettings, retry: int, rng: random.Random) -> float:
    """Seconds to wait before retry number ``retry`` (1-based)."""
    base = min(settings.backoff_max_s, settings.backoff_s * 2.0 ** (retry - 1))
    return min(settings.backoff_max_s, base * (1.0 + JITTER * rng.random()))


def flatten(text: object) -> str:
    """An exception's text on one line, complete (never cut, so nothing it quotes is mangled)."""
    return " ".join(str(text).split())


class _OvertimeError(Exception):
    """A request was still running when its time was up."""


def _within(attempt: Callable[[float], str], timeout: float, name: str) -> str:
    """``attempt(timeout)``, but never waiting longer than ``timeout`` for it."""
    box: dict[str, Any] = {}
    done = threading.Event()

    def work() -> None:
        try:
            box["text"] = attempt(timeout)
        except BaseException as exc:  # handed to the caller
            box["exc"] = exc
        finally:
            done.set()

    threading.Thread(target=work, name=f"{name}-request", daemon=True).start()
    if not done.wait(timeout):
        raise _OvertimeError(f"no answer within {timeout:.2f} s")
    if "exc" in box:
        raise box["exc"]
    return box["text"]


def call_with_retries(
    attempt: Callable[[float], str],
    classify: Callable[[Exception], Fault],
    settings: VLMSettings,
    *,
    name: str,
    request_bytes: int,
    sleep: Callable[[float], None] = time.sleep,
    clock: Callable[[], float] = time.monotonic,
    rng: random.Random | None = None,
) -> Exchange:
    """Run ``attempt(timeout_s)`` until it returns text, retrying per ``settings``.

    Raises the :class:`VLMError` subclass of the last fault, with the counts filled in.
    ``request_bytes`` is one request's payload, counted once per request sent.
    """
    rng = rng or random.Random()
    start = clock()
    deadline = start + settings.budget_s
    reasons: list[str] = []
    requests = 0

    def fail(fault: Fault, why: str, cause: Exception) -> VLMError:
        tried = ", ".join([*reasons, fault.reason])
        exc = fault.kind(
            f"{name} request failed after {requests} attempt(s) in {clock() - start:.1f} s ({tried}){why}: "
            f"{fault.detail}",
            reason=fault.reason, status=fault.status, requests=requests, retry_reasons=tuple(reasons),
            bytes_sent=requests * request_bytes, seconds=clock() - start)
        exc.__cause__ = cause
        return exc

    timeout = min(settings.timeout_s, settings.budget_s)
    while True:
        requests += 1
        try:
            text = _within(attempt, timeout, name)
        except Exception as exc:
            overtime = isinstance(exc, _OvertimeError)
            fault = Fault(VLMTimeoutError, "timeout", str(exc), None, True) if overtime else classify(exc)
            if not fault.retryable:
                raise fail(fault, "", exc) from exc
            if requests >= settings.max_attempts:
                raise fail(fault, f"; no tries left of {settings.max_attempts}", exc) from exc
            wait = backoff_delay(settings, requests, rng)
            if fault.retry_after is not None:
                wait = max(wait, fault.retry_after)
            left = deadline - clock()
            if wait >= left:
                raise fail(fault, f"; the {settings.budget_s:g} s budget leaves no time for another try",
                           exc) from exc
            log.warning("%s request %d/%d failed (%s); retrying in %.2f s", name, requests,
                        settings.max_attempts, fault.reason, wait)
            sleep(wait)
            timeout = min(settings.timeout_s, deadline - clock())
            if timeout <= 0:
                raise fail(fault, f"; the {settings.budget_s:g} s budget is spent", exc) from exc
            reasons.append(fault.reason)
            continue
        return Exchange(text, requests, tuple(reasons), requests * request_bytes, clock() - start)
