"""Small VLM clients: Gemini (google-genai SDK) and any OpenAI-compatible server (openai SDK).

Both send a prompt after labelled images and return the reply text with what it took
(:class:`~tether.vlm.retry.Exchange`). Retries are :mod:`tether.vlm.retry`'s alone: the SDKs'
own are turned off, so there is one policy and one count to report. 408, 429 and 5xx statuses,
timeouts, dropped connections and bodies that are not the API's JSON are retried; other 4xx
are not (repeating a bad request cannot help). API keys come from arguments or environment
variables and are never logged or shown.
"""

from __future__ import annotations

import base64
import importlib
import json
import math
import os
import random
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable
from urllib.parse import urlparse

from tether.vlm.errors import (
    VLMConfigError,
    VLMConnectionError,
    VLMError,
    VLMHTTPError,
    VLMReplyError,
    VLMTimeoutError,
)
from tether.vlm.images import EncodedImage
from tether.vlm.retry import Exchange, Fault, call_with_retries, flatten
from tether.vlm.settings import VLMSettings

GEMINI_DEFAULT_MODEL = "gemini-robotics-er-1.5-preview"
_RETRY_STATUS = frozenset({408, 429})  # plus every 5xx


@runtime_checkable
class VLMClient(Protocol):
    """What the planner and judge need from a VLM: one multimodal call, its text and its counts."""

    name: str

    def generate(self, prompt: str, images: Sequence[EncodedImage], settings: VLMSettings) -> Exchange:
        """The reply to ``prompt`` after the labelled ``images``; raises :class:`VLMError`."""
        ...


class _BadBodyError(Exception):
    """The server's 200 answer was not the API's JSON (an HTML error page, a cut-off body)."""


def request_bytes(prompt: str, images: Sequence[EncodedImage]) -> int:
    """One request's payload as both APIs carry it: base64 images plus UTF-8 text."""
    text = len(prompt.encode()) + sum(len(im.label.encode()) for im in images)
    return text + sum(4 * math.ceil(len(im.data) / 3) for im in images)


def _bad_body(exc: BaseException) -> Fault:
    return Fault(VLMReplyError, "bad body", f"the server's answer is not the API's JSON: {flatten(exc)}",
                 None, True)


def _status_fault(status: int, exc: BaseException, retry_after: float | None) -> Fault:
    retry = status in _RETRY_STATUS or 500 <= status <= 599
    return Fault(VLMHTTPError, f"http {status}", flatten(exc), status, retry, retry_after)


def _retry_after(response: Any) -> float | None:
    """The ``Retry-After`` header in seconds, when the response has one in that form."""
    headers = getattr(response, "headers", None)
    value = headers.get("retry-after") if headers is not None else None
    try:
        seconds = float(value) if value is not None else None
    except (TypeError, ValueError):  # an HTTP date: rare, and backoff covers it
        return None
    return seconds if seconds is not None and seconds >= 0 else None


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
    """What both clients share: the retry loop around one attempt, and fault classification."""

    name = "vlm"

    def __init__(self, sleep: Callable[[float], None] | None, clock: Callable[[], float] | None,
                 seed: int | None) -> None:
        self._sleep = sleep or time.sleep
        self._clock = clock or time.monotonic
        self._rng = random.Random(seed)
        self._timeouts, self._connections = _transport_classes()

    def _attempt(self, prompt: str, images: Sequence[EncodedImage], settings: VLMSettings,
                 timeout_s: float) -> str:
        raise NotImplementedError

    def _classify_sdk(self, exc: Exception) -> Fault | None:
        raise NotImplementedError

    def _classify(self, exc: Exception) -> Fault:
        if isinstance(exc, VLMError):  # raised by our own checks of an answer
            return Fault(type(exc), exc.reason, flatten(exc), exc.status)
        if (fault := self._classify_sdk(exc)) is not None:
            return fault
        if isinstance(exc, _BadBodyError | json.JSONDecodeError):
            return _bad_body(exc)
        if isinstance(exc, self._timeouts):
            return Fault(VLMTimeoutError, "timeout", flatten(exc), None, True)
        if isinstance(exc, self._connections):
            return Fault(VLMConnectionError, "connection", flatten(exc), None, True)
        return Fault(VLMError, "error", f"{type(exc).__name__}: {flatten(exc)}")

    def generate(self, prompt: str, images: Sequence[EncodedImage], settings: VLMSettings) -> Exchange:
        """The reply, retrying transient failures per ``settings``; :class:`VLMError` otherwise."""
        def attempt(timeout_s: float) -> str:
            text = self._attempt(prompt, images, settings, timeout_s)
            if not text or not text.strip():
                raise VLMReplyError(f"{self.name} returned an empty reply")
            return text

        return call_with_retries(attempt, self._classify, settings, name=self.name,
                                 request_bytes=request_bytes(prompt, images), sleep=self._sleep,
                                 clock=self._clock, rng=self._rng)


class GeminiClient(_RetryingClient):
    """Gemini through the google-genai SDK; images go inline, each after its label.

    ``base_url`` points the SDK elsewhere (a proxy, or the stand-in server in tests); requests
    then go to ``{base_url}/{api version}/models/{model}:generateContent`` (``v1`` with
    google-genai 3.9).
    """

    name = "gemini"

    def __init__(
        self,
        model: str = GEMINI_DEFAULT_MODEL,
        *,
        api_key: str | None = None,
        base_url: str | None = None,
        sleep: Callable[[float], None] | None = None,
        clock: Callable[[], float] | None = None,
        seed: int | None = None,
    ) -> None:
        super().__init__(sleep, clock, seed)
        key = api_key or os.environ.get("GEMINI_API_KEY") or os.environ.get("GOOGLE_API_KEY")
        if not key:
            raise VLMConfigError("no Gemini API key: set GEMINI_API_KEY (or GOOGLE_API_KEY) or pass api_key")
        if not model:
            raise VLMConfigError("no Gemini model given")
        self._genai = _import("google.genai", "google-genai")
        self._types = self._genai.types
        self._errors = _import("google.genai.errors", "google-genai")
        self.model = model
        self.base_url = base_url
        options = self._types.HttpOptions(base_url=base_url)
        if hasattr(self._types, "HttpRetryOptions"):  # SDKs that can retry must not: this class does
            options.retry_options = self._types.HttpRetryOptions(attempts=1)
        self._client = self._genai.Client(api_key=key, http_options=options)

    def __repr__(self) -> str:
        return f"GeminiClient(model={self.model!r}, base_url={self.base_url!r})"

    def _attempt(self, prompt: str, images: Sequence[EncodedImage], settings: VLMSettings,
                 timeout_s: float) -> str:
        types = self._types
        parts: list[Any] = []
        for im in images:
            parts.append(types.Part.from_text(text=im.label))
            parts.append(types.Part.from_bytes(data=im.data, mime_type=im.mime))
        parts.append(types.Part.from_text(text=prompt))
        budget = settings.thinking_budget
        config = types.GenerateContentConfig(
            http_options=types.HttpOptions(timeout=max(1, round(timeout_s * 1000))),
            thinking_config=None if budget is None else types.ThinkingConfig(thinking_budget=budget),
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

    def _classify_sdk(self, exc: Exception) -> Fault | None:
        if isinstance(exc, self._errors.APIError):
            return _status_fault(int(exc.code), exc, _retry_after(getattr(exc, "response", None)))
        if isinstance(exc, self._errors.UnknownApiResponseError):
            return _bad_body(exc)
        return None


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
        max_tokens: int | None = None,
        extra_body: dict[str, Any] | None = None,
        allow_no_key: bool = False,
        sleep: Callable[[float], None] | None = None,
        clock: Callable[[], float] | None = None,
        seed: int | None = None,
    ) -> None:
        super().__init__(sleep, clock, seed)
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
        self.max_tokens = max_tokens
        self.extra_body = dict(extra_body or {})
        self._client = self._openai.OpenAI(api_key=key, base_url=self.base_url, max_retries=0)

    def __repr__(self) -> str:
        return f"OpenAIClient(model={self.model!r}, base_url={self.base_url!r})"

    def _attempt(self, prompt: str, images: Sequence[EncodedImage], settings: VLMSettings,
                 timeout_s: float) -> str:
        content: list[dict[str, Any]] = []
        for im in images:
            url = f"data:{im.mime};base64,{base64.b64encode(im.data).decode('ascii')}"
            content.append({"type": "text", "text": im.label})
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
        if isinstance(completion, str):  # the SDK hands back a body that is not JSON as text
            raise _BadBodyError(f"content is not JSON; the body was {completion!r}")
        choices = getattr(completion, "choices", None) or []
        text = choices[0].message.content if choices else None
        if not text:
            reason = choices[0].finish_reason if choices else "no choices"
            raise VLMReplyError(f"openai-compatible server returned no text (finish reason {reason})")
        return str(text)

    def _classify_sdk(self, exc: Exception) -> Fault | None:
        err = self._openai
        if isinstance(exc, err.APIStatusError):
            return _status_fault(int(exc.status_code), exc, _retry_after(exc.response))
        if isinstance(exc, err.APIResponseValidationError):
            return _bad_body(exc)
        if isinstance(exc, (err.APITimeoutError, *self._timeouts)):
            return Fault(VLMTimeoutError, "timeout", flatten(exc), None, True)
        if isinstance(exc, (err.APIConnectionError, *self._connections)):
            return Fault(VLMConnectionError, "connection", flatten(exc), None, True)
        return None
