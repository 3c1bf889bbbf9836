"""Small VLM clients: Gemini (google-genai SDK) and any OpenAI-compatible server (openai SDK).

Both send a prompt plus labelled images and return the reply text. Play runs for hours, so
transient failures (429, 5xx, timeouts, dropped connections) are retried here with capped,
jittered exponential backoff; the SDKs' own retries are turned off so there is one policy and
one attempt count to report. Other 4xx errors are not retried: repeating a bad request cannot
help. API keys come from arguments or environment variables and are never logged or shown.
"""

from __future__ import annotations

import base64
import importlib
import logging
import os
import random
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable
from urllib.parse import urlparse

import numpy as np
from numpy.typing import NDArray

from tether.errors import TetherError
from tether.vlm.images import encode

log = logging.getLogger(__name__)

GEMINI_DEFAULT_MODEL = "gemini-robotics-er-1.5-preview"
LabelledImages = list[tuple[str, NDArray[np.uint8]]]
_RETRY_STATUS = frozenset({408, 429})  # plus every 5xx
_DETAIL = 200


class VLMError(TetherError):
    """A VLM request failed; ``status`` (HTTP code, if any) and ``attempts`` say how."""

    def __init__(self, message: str, *, status: int | None = None, attempts: int = 0) -> None:
        super().__init__(message)
        self.status = status
        self.attempts = attempts


class VLMConfigError(VLMError):
    """The client cannot be set up: missing API key, model or SDK."""


class VLMHTTPError(VLMError):
    """The server answered with an error status (``status``)."""


class VLMTimeoutError(VLMError):
    """The request did not finish within the timeout."""


class VLMConnectionError(VLMError):
    """The server could not be reached, or the connection broke."""


class VLMReplyError(VLMError):
    """The server answered, but with no usable text (empty, blocked, or malformed response)."""


@dataclass(frozen=True)
class RetryPolicy:
    """Exponential backoff: attempt n waits ``base_delay * 2**(n-1)`` plus jitter, at most ``max_delay``."""

    max_attempts: int = 4
    base_delay: float = 1.0
    max_delay: float = 30.0
    jitter: float = 0.5  # extra fraction of the delay, drawn uniformly

    def __post_init__(self) -> None:
        if self.max_attempts < 1 or self.base_delay < 0 or self.max_delay < 0 or self.jitter < 0:
            raise ValueError(f"invalid retry policy {self}")

    def delay(self, attempt: int, rng: random.Random | None = None) -> float:
        """Seconds to wait after failed attempt ``attempt`` (1-based) before the next one."""
        raw = self.base_delay * 2.0 ** (attempt - 1)
        u = (rng or random).random()
        return min(self.max_delay, raw * (1.0 + self.jitter * u))


@runtime_checkable
class VLMClient(Protocol):
    """What the planner and evaluator need from a VLM: one multimodal request, text back."""

    name: str

    def generate(
        self,
        prompt: str,
        images: LabelledImages,
        *,
        thinking_budget: int | None,
        timeout_s: float,
    ) -> str:
        """The reply text for ``prompt`` after the labelled ``images``; raises :class:`VLMError`."""
        ...


@dataclass(frozen=True)
class _Failure:
    """How one failed attempt is reported and whether it is worth retrying."""

    kind: type[VLMError]
    detail: str
    status: int | None = None
    retryable: bool = False


_KIND_WORDS: dict[type[VLMError], str] = {VLMTimeoutError: "timed out", VLMConnectionError: "no connection"}


def _short(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= _DETAIL else text[:_DETAIL] + "..."


def _status_failure(status: int, exc: BaseException) -> _Failure:
    retry = status in _RETRY_STATUS or 500 <= status <= 599
    return _Failure(VLMHTTPError, _short(exc), status, retry)


def _transport_classes() -> tuple[tuple[type[BaseException], ...], tuple[type[BaseException], ...]]:
    """(timeout, connection) exception classes of whichever httpx flavours are installed."""
    timeouts: list[type[BaseException]] = [TimeoutError]
    connections: list[type[BaseException]] = [ConnectionError]
    for module_name in ("httpx", "httpx2"):
        try:
            module = importlib.import_module(module_name)
        except ImportError:
            continue
        timeouts.append(module.TimeoutException)
        connections.append(module.TransportError)  # after timeouts: TimeoutException is a TransportError
    return tuple(timeouts), tuple(connections)


def _import(module: str, package: str) -> Any:
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise VLMConfigError(f"this client needs the {package} package: pip install {package}") from exc


def _is_loopback(url: str | None) -> bool:
    host = urlparse(url).hostname if url else None
    return host in {"localhost", "127.0.0.1", "::1"}


class _RetryingClient:
    """Shared retry loop; subclasses make one attempt and classify what went wrong."""

    name = "vlm"

    def __init__(self, retry: RetryPolicy | None, sleep: Callable[[float], None] | None,
                 seed: int | None) -> None:
        self.retry = retry or RetryPolicy()
        self._sleep = sleep or time.sleep
        self._rng = random.Random(seed)

    def _attempt(self, prompt: str, images: LabelledImages, thinking_budget: int | None,
                 timeout_s: float) -> str:
        raise NotImplementedError

    def _classify(self, exc: Exception) -> _Failure:
        raise NotImplementedError

    def generate(self, prompt: str, images: LabelledImages, *, thinking_budget: int | None = None,
                 timeout_s: float = 60.0) -> str:
        """Reply text, retrying transient failures per :attr:`retry`; :class:`VLMError` otherwise."""
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be positive, got {timeout_s}")
        policy = self.retry
        for attempt in range(1, policy.max_attempts + 1):
            try:
                text = self._attempt(prompt, images, thinking_budget, timeout_s)
            except VLMError as exc:
                exc.attempts = attempt
                raise
            except Exception as exc:
                failure = self._classify(exc)
                if not failure.retryable or attempt == policy.max_attempts:
                    code = f"HTTP {failure.status}" if failure.status is not None else _KIND_WORDS.get(
                        failure.kind, "error")
                    raise failure.kind(
                        f"{self.name} request failed ({code}) after {attempt} attempt(s): {failure.detail}",
                        status=failure.status, attempts=attempt,
                    ) from exc
                wait = policy.delay(attempt, self._rng)
                log.warning("%s request attempt %d/%d failed (%s); retrying in %.2f s", self.name, attempt,
                            policy.max_attempts, failure.status or failure.kind.__name__, wait)
                self._sleep(wait)
                continue
            if not text or not text.strip():
                raise VLMReplyError(f"{self.name} returned an empty reply", attempts=attempt)
            return text
        raise AssertionError("unreachable")  # the loop returns or raises


class GeminiClient(_RetryingClient):
    """Gemini through the google-genai SDK; images go inline as PNG/JPEG parts, each after its label."""

    name = "gemini"

    def __init__(
        self,
        model: str = GEMINI_DEFAULT_MODEL,
        *,
        api_key: str | None = None,
        base_url: str | None = None,
        retry: RetryPolicy | None = None,
        image_format: str = "png",
        sleep: Callable[[float], None] | None = None,
        seed: int | None = None,
    ) -> None:
        super().__init__(retry, sleep, seed)
        key = api_key or os.environ.get("GEMINI_API_KEY") or os.environ.get("GOOGLE_API_KEY")
        if not key:
            raise VLMConfigError("no Gemini API key: set GEMINI_API_KEY (or GOOGLE_API_KEY) or pass api_key")
        self._genai = _import("google.genai", "google-genai")
        self._types = self._genai.types
        self._errors = _import("google.genai.errors", "google-genai")
        self.model = model
        self.base_url = base_url
        self.image_format = image_format
        options = self._types.HttpOptions(base_url=base_url)
        if hasattr(self._types, "HttpRetryOptions"):  # SDKs that can retry must not: this class does
            options.retry_options = self._types.HttpRetryOptions(attempts=1)
        self._client = self._genai.Client(api_key=key, http_options=options)
        self._timeouts, self._connections = _transport_classes()

    def __repr__(self) -> str:
        return f"GeminiClient(model={self.model!r}, base_url={self.base_url!r})"

    def _attempt(self, prompt: str, images: LabelledImages, thinking_budget: int | None,
                 timeout_s: float) -> str:
        types = self._types
        parts: list[Any] = []
        for label, image in images:
            data, mime = encode(image, self.image_format)
            parts.append(types.Part.from_text(text=label))
            parts.append(types.Part.from_bytes(data=data, mime_type=mime))
        parts.append(types.Part.from_text(text=prompt))
        config = types.GenerateContentConfig(
            http_options=types.HttpOptions(timeout=max(1, round(timeout_s * 1000))),
            thinking_config=(None if thinking_budget is None
                             else types.ThinkingConfig(thinking_budget=thinking_budget)),
        )
        response = self._client.models.generate_content(
            model=self.model, contents=[types.Content(role="user", parts=parts)], config=config
        )
        return self._text(response)

    def _text(self, response: Any) -> str:
        """The answer's text parts joined, without thought summaries; an explained error when none."""
        candidates = getattr(response, "candidates", None) or []
        content = getattr(candidates[0], "content", None) if candidates else None
        texts = [p.text for p in (getattr(content, "parts", None) or [])
                 if getattr(p, "text", None) and not getattr(p, "thought", False)]
        if not texts:
            feedback = getattr(response, "prompt_feedback", None)
            reason = getattr(candidates[0], "finish_reason", None) if candidates else None
            raise VLMReplyError(f"gemini returned no text (finish reason {reason}, feedback {feedback})")
        return "".join(texts)

    def _classify(self, exc: Exception) -> _Failure:
        if isinstance(exc, self._errors.APIError):
            return _status_failure(int(exc.code), exc)
        if isinstance(exc, self._timeouts):
            return _Failure(VLMTimeoutError, _short(exc), None, True)
        if isinstance(exc, self._connections):
            return _Failure(VLMConnectionError, _short(exc), None, True)
        return _Failure(VLMError, f"{type(exc).__name__}: {_short(exc)}")


class OpenAIClient(_RetryingClient):
    """Any OpenAI-compatible chat-completions server (OpenAI, vLLM, llama.cpp, Ollama, ...).

    Images go as base64 data URLs in the user message's content parts, each after its label.
    ``thinking_budget`` has no standard field in this API and is not sent; server-specific
    switches can go in ``extra_body``. A local (loopback) server needs no real key.
    """

    name = "openai"

    def __init__(
        self,
        model: str | None = None,
        *,
        api_key: str | None = None,
        base_url: str | None = None,
        retry: RetryPolicy | None = None,
        image_format: str = "png",
        max_tokens: int | None = None,
        extra_body: dict[str, Any] | None = None,
        allow_no_key: bool = False,
        sleep: Callable[[float], None] | None = None,
        seed: int | None = None,
    ) -> None:
        super().__init__(retry, sleep, seed)
        self.base_url = base_url or os.environ.get("OPENAI_BASE_URL") or None
        model = model or os.environ.get("OPENAI_MODEL")
        if not model:
            raise VLMConfigError("no model for the OpenAI-compatible client: set OPENAI_MODEL or pass model")
        key = api_key or os.environ.get("OPENAI_API_KEY")
        if not key:
            if not (allow_no_key or _is_loopback(self.base_url)):
                raise VLMConfigError(
                    "no OpenAI API key: set OPENAI_API_KEY or pass api_key "
                    "(a local server on 127.0.0.1/localhost, or allow_no_key=True, needs none)"
                )
            key = "not-needed"  # local servers ignore it, but the SDK insists on one
        self._openai = _import("openai", "openai")
        self.model = model
        self.image_format = image_format
        self.max_tokens = max_tokens
        self.extra_body = dict(extra_body or {})
        self._client = self._openai.OpenAI(api_key=key, base_url=self.base_url, max_retries=0)
        self._timeouts, self._connections = _transport_classes()

    def __repr__(self) -> str:
        return f"OpenAIClient(model={self.model!r}, base_url={self.base_url!r})"

    def _attempt(self, prompt: str, images: LabelledImages, thinking_budget: int | None,
                 timeout_s: float) -> str:
        content: list[dict[str, Any]] = []
        for label, image in images:
            data, mime = encode(image, self.image_format)
            url = f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"
            content.append({"type": "text", "text": label})
            content.append({"type": "image_url", "image_url": {"url": url}})
        content.append({"type": "text", "text": prompt})
        kwargs: dict[str, Any] = {"timeout": timeout_s}
        if self.max_tokens is not None:
            kwargs["max_tokens"] = self.max_tokens
        if self.extra_body:
            kwargs["extra_body"] = self.extra_body
        completion = self._client.chat.completions.create(
            model=self.model, messages=[{"role": "user", "content": content}], **kwargs
        )
        choices = getattr(completion, "choices", None) or []
        text = choices[0].message.content if choices else None
        if not text:
            reason = choices[0].finish_reason if choices else "no choices"
            raise VLMReplyError(f"openai-compatible server returned no text (finish reason {reason})")
        return str(text)

    def _classify(self, exc: Exception) -> _Failure:
        err = self._openai
        if isinstance(exc, err.APIStatusError):
            return _status_failure(int(exc.status_code), exc)
        if isinstance(exc, (err.APITimeoutError, *self._timeouts)):
            return _Failure(VLMTimeoutError, _short(exc), None, True)
        if isinstance(exc, (err.APIConnectionError, *self._connections)):
            return _Failure(VLMConnectionError, _short(exc), None, True)
        return _Failure(VLMError, f"{type(exc).__name__}: {_short(exc)}")
