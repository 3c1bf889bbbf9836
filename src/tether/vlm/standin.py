"""A stand-in VLM server: tether's own test peer and demo aid. It is NOT a model.

It speaks the two HTTP APIs tether's clients use, on 127.0.0.1 and an ephemeral port: OpenAI
chat completions (``POST /v1/chat/completions``) and Gemini ``generateContent``
(``POST /v1/models/{model}:generateContent``,
``v1beta`` and ``v1alpha`` too). It reads the prompt the planner or judge
sent (the lettered actions and the target, or the task), checks that every image decodes, and
answers like an imperfect VLM: a valid plan (by default the target alone) or verdict (by default
``completed: true``), worded a little differently each time (bare JSON, a fenced block, prose
around it). A queue of faults makes it misbehave on purpose, one fault per request:

``429[:s]`` rate limited (with ``Retry-After: s``), ``500``/``503``/any status, ``malformed``
(prose, no JSON), ``markup`` (llama-style ``[/INST] ...`` text around a valid answer),
``markup-only`` (bracketed text and no answer), ``bad-body`` (a 200 whose body is an HTML page),
``bad-json`` (a 200 whose JSON is cut off), ``hang[:s]`` (no answer for s seconds), ``empty``.

It never sees the scene, so its plans and verdicts say nothing about the world: use it to test
and demonstrate the plumbing (retries, budgets, counting, error handling), never in a run whose
results count. ``python -m tether.vlm.standin --faults 429,markup`` serves one from a shell.
"""

from __future__ import annotations

import argparse
import base64
import binascii
import json
import re
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from tether.vlm.images import decode

FAULT_KINDS = ("ok", "malformed", "markup", "markup-only", "bad-body", "bad-json", "hang", "empty")
QUEUES = ("any", "plan", "verdict")
_GEMINI_PATH = re.compile(r"/v1(?:beta|alpha)?/models/([^/:]+):generateContent")
_OPENAI_PATH = "/v1/chat/completions"
_TARGET = re.compile(r"^Target action: ([A-Z])\.", re.MULTILINE)
_ACTION = re.compile(r"^([A-Z])\. (.+)$", re.MULTILINE)
_TASK = re.compile(r'^Task: "(.*)"$', re.MULTILINE)
_STATUS_WORDS = {400: "INVALID_ARGUMENT", 404: "NOT_FOUND", 429: "RESOURCE_EXHAUSTED", 500: "INTERNAL",
                 503: "UNAVAILABLE"}


@dataclass(frozen=True)
class Fault:
    """How to answer one request. ``kind`` is a name from :data:`FAULT_KINDS` or an HTTP status;
    ``seconds`` is the hang's length or the 429's ``Retry-After``."""

    kind: str
    seconds: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS and not (self.kind.isdigit() and len(self.kind) == 3):
            raise ValueError(f"unknown stand-in fault {self.kind!r}; use an HTTP status or one of "
                             f"{', '.join(FAULT_KINDS)}")
        if self.seconds is not None and self.seconds < 0:
            raise ValueError(f"fault {self.kind!r}: seconds must be >= 0, got {self.seconds}")

    @classmethod
    def parse(cls, text: str) -> Fault:
        """``"hang:2.5"``, ``"429:1"``, ``"markup"`` ..."""
        kind, _, secs = text.strip().partition(":")
        return cls(kind, float(secs) if secs else None)

    @property
    def status(self) -> int | None:
        return int(self.kind) if self.kind.isdigit() else None


@dataclass(frozen=True)
class PlanQuestion:
    """What the stand-in read from a planner prompt."""

    target: str  # the target's letter
    actions: dict[str, str]  # letter -> instruction, as offered
    images: int


@dataclass(frozen=True)
class VerdictQuestion:
    """What the stand-in read from a judge prompt."""

    task: str  # the task's instruction
    images: int


@dataclass(frozen=True)
class SeenRequest:
    """One request as the stand-in received it (no headers kept: they carry the API key)."""

    api: str  # "openai" or "gemini"
    path: str
    model: str
    question: str  # "plan", "verdict" or "other"
    body_bytes: int
    images: int
    image_types: tuple[str, ...]
    image_sizes: tuple[tuple[int, int], ...]  # (width, height) of each decoded image
    thinking_budget: int | None  # Gemini's, when sent
    prompt: str  # the last text part
    answered: str  # the fault kind it was answered with
    received_at: float  # time.monotonic()
    auth: str  # where a key came: "bearer", "x-goog-api-key" or "none" (never the key itself)
    image_data: tuple[bytes, ...] = ()  # the decoded bytes, with ``keep_images=True``


def plan_target_only(question: PlanQuestion) -> list[str]:
    """The default plan: the target alone (always valid; not always feasible)."""
    return [question.target]


def verdict_yes(question: VerdictQuestion) -> bool:
    """The default verdict: success (an optimistic judge, the bias the paper's cited work warns of)."""
    return True


@dataclass
class _State:
    queues: dict[str, deque[Fault]] = field(default_factory=lambda: {q: deque() for q in QUEUES})
    seen: list[SeenRequest] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)
    stop: threading.Event = field(default_factory=threading.Event)
    counter: int = 0


class StandinVLM:
    """The stand-in server; a context manager that starts it on 127.0.0.1 and stops it on exit.

    ``plan`` and ``verdict`` decide the answers (defaults: the target alone; ``True``); a test may
    pass functions that look at the simulator. ``hang_s`` is how long a ``hang`` fault without its
    own length keeps the client waiting; ``keep_images`` keeps each request's image bytes.
    """

    def __init__(self, faults: Iterable[Fault | str] = (), *,
                 plan: Callable[[PlanQuestion], Sequence[str]] = plan_target_only,
                 verdict: Callable[[VerdictQuestion], bool] = verdict_yes,
                 hang_s: float = 30.0, port: int = 0, keep_images: bool = False) -> None:
        self.plan_fn = plan
        self.keep_images = keep_images
        self.verdict_fn = verdict
        self.hang_s = hang_s
        self._port = port
        self._state = _State()
        self._httpd: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None
        self.push(*faults)

    # --- control ---------------------------------------------------------------------------------

    def push(self, *faults: Fault | str, to: str = "any") -> None:
        """Queue faults for the next requests; ``to`` "plan" or "verdict" keeps them for that kind
        of question (taken before the shared "any" queue), so overlapping calls stay deterministic."""
        if to not in QUEUES:
            raise ValueError(f"queue must be one of {', '.join(QUEUES)}, got {to!r}")
        parsed = [f if isinstance(f, Fault) else Fault.parse(f) for f in faults]
        with self._state.lock:
            self._state.queues[to].extend(parsed)

    def pending(self) -> int:
        """Faults not yet used."""
        with self._state.lock:
            return sum(len(q) for q in self._state.queues.values())

    @property
    def requests(self) -> list[SeenRequest]:
        """Every request received so far, in order of arrival."""
        with self._state.lock:
            return list(self._state.seen)

    @property
    def url(self) -> str:
        if self._httpd is None:
            raise RuntimeError("the stand-in server is not running")
        return f"http://127.0.0.1:{self._httpd.server_address[1]}"

    @property
    def openai_base_url(self) -> str:
        """For ``OpenAIClient(base_url=...)`` / ``OPENAI_BASE_URL``."""
        return self.url + "/v1"

    @property
    def gemini_base_url(self) -> str:
        """For ``GeminiClient(base_url=...)`` (google-genai's ``HttpOptions(base_url=...)``)."""
        return self.url

    def start(self) -> StandinVLM:
        if self._httpd is not None:
            return self
        self._state.stop.clear()
        httpd = ThreadingHTTPServer(("127.0.0.1", self._port), _handler(self))
        httpd.daemon_threads = True
        self._httpd = httpd
        self._thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.05},
                                        name="standin-vlm", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        if self._httpd is None:
            return
        self._state.stop.set()  # wakes hanging requests
        self._httpd.shutdown()
        self._httpd.server_close()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self._httpd = None
        self._thread = None

    def __enter__(self) -> StandinVLM:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # --- answering -------------------------------------------------------------------------------

    def _next_fault(self, question: str) -> Fault:
        with self._state.lock:
            for name in (question, "any"):
                queue = self._state.queues.get(name)
                if queue:
                    return queue.popleft()
        return Fault("ok")

    def _record(self, seen: SeenRequest) -> int:
        with self._state.lock:
            self._state.seen.append(seen)
            self._state.counter += 1
            return self._state.counter

    def answer_text(self, question: str, prompt: str, images: int, style: int) -> str:
        """A valid answer to the prompt, in one of three wordings."""
        if question == "plan":
            q = PlanQuestion(_TARGET.search(prompt).group(1),  # type: ignore[union-attr]
                             dict(_ACTION.findall(prompt)), images)
            why = "the stand-in cannot see the scene"
            steps = [{"action": q.actions.get(x, ""), "letter": x, "reason": why} for x in self.plan_fn(q)]
            scene = "unknown (a stand-in server, not a model)"
            body = json.dumps({"scene_description": scene, "actions": steps},
                              indent=1 if style == 1 else None)
        elif question == "verdict":
            v = VerdictQuestion(_TASK.search(prompt).group(1), images)  # type: ignore[union-attr]
            done = bool(self.verdict_fn(v))
            why = f"The stand-in server cannot see; it answers {str(done).lower()}."
            body = json.dumps({"reasoning": why, "completed": done})
        else:
            return "This is tether's stand-in VLM server; it answers only tether's planner and judge prompts."
        return [body, f"```json\n{body}\n```", f"Here is my answer.\n{body}\nI hope this helps."][style % 3]


def _question(prompt: str) -> str:
    if _TARGET.search(prompt) and _ACTION.search(prompt):
        return "plan"
    if _TASK.search(prompt):
        return "verdict"
    return "other"


def _decode_image(data: str, urlsafe: bool, index: int) -> tuple[int, int, bytes]:
    try:
        raw = base64.urlsafe_b64decode(data) if urlsafe else base64.b64decode(data, validate=True)
        h, w = decode(raw).shape[:2]
    except (binascii.Error, ValueError) as exc:
        raise _BadRequestError(f"image {index + 1} is not a decodable image: {exc}") from exc
    return w, h, raw


class _BadRequestError(Exception):
    pass


_Read = tuple[str, list[str], list[tuple[int, int, bytes]], int | None, str]


def _read_openai(body: dict[str, Any]) -> _Read:
    texts: list[str] = []
    types: list[str] = []
    sizes: list[tuple[int, int, bytes]] = []
    messages = body.get("messages")
    if not isinstance(messages, list) or not messages:
        raise _BadRequestError("'messages' must be a non-empty list")
    for message in messages:
        content = message.get("content") if isinstance(message, dict) else None
        if isinstance(content, str):
            texts.append(content)
            continue
        for part in content or []:
            if part.get("type") == "text":
                texts.append(str(part.get("text", "")))
            elif part.get("type") == "image_url":
                url = str(part.get("image_url", {}).get("url", ""))
                m = re.fullmatch(r"data:(image/[a-z]+);base64,(.*)", url, re.DOTALL)
                if not m:
                    raise _BadRequestError(f"image {len(types) + 1}: only base64 data URLs are accepted")
                types.append(m.group(1))
                sizes.append(_decode_image(m.group(2), False, len(sizes)))
    return (texts[-1] if texts else ""), types, sizes, None, str(body.get("model", ""))


def _read_gemini(body: dict[str, Any], model: str) -> _Read:
    texts: list[str] = []
    types: list[str] = []
    sizes: list[tuple[int, int, bytes]] = []
    contents = body.get("contents")
    if not isinstance(contents, list) or not contents:
        raise _BadRequestError("'contents' must be a non-empty list")
    for content in contents:
        for part in content.get("parts", []) if isinstance(content, dict) else []:
            if "text" in part:
                texts.append(str(part["text"]))
            blob = part.get("inlineData") or part.get("inline_data")
            if blob:
                types.append(str(blob.get("mimeType") or blob.get("mime_type")))
                sizes.append(_decode_image(str(blob.get("data", "")), True, len(sizes)))
    config = body.get("generationConfig") or {}
    thinking = config.get("thinkingConfig") or {}
    budget = thinking.get("thinkingBudget", thinking.get("thinking_budget"))
    return (texts[-1] if texts else ""), types, sizes, budget, model


def _openai_body(text: str, model: str) -> dict[str, Any]:
    message = {"role": "assistant", "content": text}
    return {"id": "chatcmpl-standin", "object": "chat.completion", "created": int(time.time()),
            "model": model, "choices": [{"index": 0, "finish_reason": "stop", "message": message}]}


def _gemini_body(text: str | None, model: str) -> dict[str, Any]:
    if text is None:
        return {"candidates": [{"finishReason": "SAFETY", "index": 0}], "modelVersion": model}
    return {"candidates": [{"content": {"role": "model", "parts": [{"text": text}]}, "finishReason": "STOP",
                            "index": 0}], "modelVersion": model}


def _error_body(api: str, status: int, message: str) -> dict[str, Any]:
    if api == "gemini":
        return {"error": {"code": status, "message": message, "status": _STATUS_WORDS.get(status, "UNKNOWN")}}
    return {"error": {"message": message, "type": "standin_error", "code": str(status)}}


_MALFORMED = "I think the robot should move the pineapple to the shelf, then check the bowl."
_MARKUP = "[/INST] The pineapple should go [b]on the shelf[/b], I think. [INST]"


def _handler(server: StandinVLM) -> type[BaseHTTPRequestHandler]:
    state = server._state

    class Handler(BaseHTTPRequestHandler):
        server_version = "tether-standin-vlm"

        def do_GET(self) -> None:  # http.server's naming
            self._send(200, b"This is tether's stand-in VLM server (a test peer, not a model).\n",
                       "text/plain; charset=utf-8")

        def do_POST(self) -> None:
            length = int(self.headers.get("Content-Length") or 0)
            raw = self.rfile.read(length)
            gemini = _GEMINI_PATH.fullmatch(self.path.split("?", 1)[0])
            api = "gemini" if gemini else "openai"
            if not gemini and self.path.split("?", 1)[0] != _OPENAI_PATH:
                self._json(404, _error_body(api, 404, f"no route {self.path}"))
                return
            try:
                body = json.loads(raw or b"null")
                if not isinstance(body, dict):
                    raise _BadRequestError("the request body must be a JSON object")
                prompt, types, sizes, budget, model = (_read_gemini(body, gemini.group(1)) if gemini
                                                       else _read_openai(body))
            except (json.JSONDecodeError, _BadRequestError, AttributeError, TypeError) as exc:
                self._json(400, _error_body(api, 400, f"bad request: {exc}"))
                return
            question = _question(prompt)
            fault = server._next_fault(question)
            auth = ("bearer" if self.headers.get("Authorization") else
                    "x-goog-api-key" if self.headers.get("x-goog-api-key") else "none")
            kept = tuple(data for _w, _h, data in sizes) if server.keep_images else ()
            n = server._record(SeenRequest(api, self.path, model, question, length, len(types), tuple(types),
                                           tuple((w, h) for w, h, _data in sizes), budget, prompt, fault.kind,
                                           time.monotonic(), auth, kept))
            self._answer(api, fault, question, prompt, len(types), model, n)

        def _answer(self, api: str, fault: Fault, question: str, prompt: str, images: int, model: str,
                    n: int) -> None:
            if fault.status is not None:
                headers = {"Retry-After": f"{fault.seconds:g}"} if fault.seconds is not None else {}
                error = _error_body(api, fault.status, f"stand-in fault {fault.kind}")
                self._json(fault.status, error, headers)
                return
            if fault.kind == "bad-body":
                self._send(200, b"<html><body><h1>502 Bad Gateway</h1></body></html>", "text/html")
                return
            if fault.kind == "bad-json":
                self._send(200, b'{"choices": [{"message": {"content": "cut off', "application/json")
                return
            if fault.kind == "hang" and state.stop.wait(self._hang(fault)):
                return  # the server is stopping
            text: str | None
            if fault.kind == "empty":
                text = None
            elif fault.kind == "malformed":
                text = _MALFORMED
            elif fault.kind == "markup-only":
                text = _MARKUP
            else:
                try:
                    text = server.answer_text(question, prompt, images, n)
                except Exception as exc:  # a test's plan/verdict function failed: say so, do not hang up
                    error = _error_body(api, 500, f"stand-in answer failed: {type(exc).__name__}: {exc}")
                    self._json(500, error)
                    return
                if fault.kind == "markup":
                    text = f"{_MARKUP}\n{text}\n[/INST]"
            body = _gemini_body(text, model) if api == "gemini" else _openai_body(text or "", model)
            self._json(200, body)

        def _hang(self, fault: Fault) -> float:
            return server.hang_s if fault.seconds is None else fault.seconds

        def _json(self, status: int, body: dict[str, Any], headers: dict[str, str] | None = None) -> None:
            self._send(status, json.dumps(body).encode(), "application/json", headers)

        def _send(self, status: int, data: bytes, ctype: str, headers: dict[str, str] | None = None) -> None:
            try:
                self.send_response(status)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(data)))
                for k, v in (headers or {}).items():
                    self.send_header(k, v)
                self.end_headers()
                self.wfile.write(data)
            except (BrokenPipeError, ConnectionResetError):  # the client gave up (a hang past its timeout)
                pass

        def log_message(self, format: str, *args: Any) -> None:  # quiet; requests are kept in .requests
            pass

    return Handler


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m tether.vlm.standin",
        description="Serve tether's stand-in VLM (a test peer and demo aid, not a model) on 127.0.0.1.")
    parser.add_argument("--port", type=int, default=0, help="port (default: any free one)")
    parser.add_argument("--faults", default="", help="comma-separated faults for the first requests, e.g. "
                        "429,markup,hang:5,malformed (kinds: an HTTP status, " + ", ".join(FAULT_KINDS) + ")")
    parser.add_argument("--hang-s", type=float, default=30.0, help="length of a hang without its own")
    parser.add_argument("--verdict", choices=("yes", "no"), default="yes", help="what every verdict says")
    args = parser.parse_args(argv)
    faults = [f for f in args.faults.split(",") if f.strip()]
    answer = args.verdict == "yes"
    with StandinVLM(faults, verdict=lambda _q: answer, hang_s=args.hang_s, port=args.port) as standin:
        out = sys.stdout
        out.write("tether stand-in VLM server (a test peer, not a model: it never sees the scene)\n")
        out.write(f"  OpenAI-compatible: OPENAI_BASE_URL={standin.openai_base_url} OPENAI_MODEL=standin\n")
        out.write(f"  Gemini REST:       base_url={standin.gemini_base_url}\n")
        out.write("Ctrl-C stops it.\n")
        out.flush()
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
