"""VLM prompts, reply parsing, and the real google-genai / openai SDK clients against fake local servers.

The fake servers are plain ``http.server`` instances on 127.0.0.1 that answer the REST routes the
SDKs call (``/v1/models/{model}:generateContent`` and ``/v1/chat/completions``), replaying a
scripted list of replies, so retries, timeouts and payloads are checked without any network.
"""

from __future__ import annotations

import base64
import importlib.util
import json
import random
import re
import socket
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import numpy as np
import pytest

from tether.interfaces import EvaluatorError, PlannerError
from tether.sim.tasks import TASKS
from tether.tasks import TaskSpec
from tether.vlm import images as vlm_images
from tether.vlm.backends import VLMEvaluator, VLMPlanner, make_evaluator, make_planner
from tether.vlm.clients import (
    GeminiClient,
    OpenAIClient,
    RetryPolicy,
    VLMConfigError,
    VLMConnectionError,
    VLMHTTPError,
    VLMReplyError,
    VLMTimeoutError,
)
from tether.vlm.parsing import parse_plan, parse_verdict
from tether.vlm.prompts import evaluator_prompt, letters, planner_prompt, verdict_image_labels


def _installed(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


needs_genai = pytest.mark.skipif(not _installed("google.genai"), reason="google-genai not installed")
needs_openai = pytest.mark.skipif(not _installed("openai"), reason="openai not installed")

SPECS = [TaskSpec(t.name, t.instruction) for t in TASKS.values()]
NAMES = [s.name for s in SPECS]  # A..F in this order
MODEL = "gemini-robotics-er-1.5-preview"
FAST = RetryPolicy(max_attempts=3, base_delay=0.001, max_delay=0.002)
_ENV = ("GEMINI_API_KEY", "GOOGLE_API_KEY", "GOOGLE_GENAI_API_VERSION", "GOOGLE_GENAI_USE_VERTEXAI",
        "GOOGLE_GENAI_USE_ENTERPRISE", "GOOGLE_CLOUD_PROJECT", "GOOGLE_CLOUD_LOCATION", "OPENAI_API_KEY",
        "OPENAI_BASE_URL", "OPENAI_MODEL", "HTTP_PROXY", "HTTPS_PROXY", "ALL_PROXY", "http_proxy",
        "https_proxy", "all_proxy")


def image(seed: int, h: int = 48, w: int = 64) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def plan_json(*letters_: str) -> str:
    actions = [{"action": SPECS["ABCDEF".index(x)].instruction, "letter": x, "reason": f"step {x}"}
               for x in letters_]
    return json.dumps({"scene_description": "pineapple in the bowl on the table", "actions": actions})


@pytest.fixture(autouse=True)
def clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in _ENV:
        monkeypatch.delenv(name, raising=False)


# --- prompts ----------------------------------------------------------------------------------------


def test_planner_prompt_letters_target_and_undo_rule():
    prompt = planner_prompt("pineapple-bowl-table", SPECS, ["left", "right"])
    for letter, spec in zip("ABCDEF", SPECS, strict=True):
        assert f"{letter}. {spec.instruction}" in prompt
    assert "Target action: D. pick up the pineapple from the bowl and place it on the table" in prompt
    assert "undoes" in prompt and "already holds" in prompt
    assert "Use only the listed actions" in prompt
    assert '"scene_description"' in prompt and '"actions"' in prompt
    assert '"letter"' in prompt and '"reason"' in prompt
    assert "left camera" in prompt and "right camera" in prompt
    assert letters(SPECS) == dict(zip("ABCDEF", NAMES, strict=True))


def test_planner_prompt_rejects_unknown_target():
    with pytest.raises(ValueError, match="not among the offered tasks"):
        planner_prompt("juggle", SPECS, ["left"])


def test_evaluator_prompt_labels_six_images_and_no_disturbance_rule():
    labels = verdict_image_labels(["left", "right", "wrist"], ["left", "right", "wrist"])
    prompt = evaluator_prompt(SPECS[0], labels)
    assert SPECS[0].instruction in prompt
    assert "6 images" in prompt and "The 3 BEFORE images" in prompt and "the 3 AFTER images" in prompt
    assert "Image 1: BEFORE - left camera" in prompt and "Image 6: AFTER - wrist camera" in prompt
    assert "no other object was disturbed" in prompt
    assert '"reasoning"' in prompt and '"completed"' in prompt


# --- parsing ----------------------------------------------------------------------------------------


def test_parse_plain_fenced_and_prose_wrapped():
    raw = plan_json("C", "D")
    for text in (raw, f"```json\n{raw}\n```", f"Here is my plan:\n{raw}\nGood luck!",
                 f"Sure.\n```\n{raw}\n```\n"):
        reply = parse_plan(text, SPECS, "pineapple-bowl-table", backend="x")
        assert reply.tasks == ["pineapple-table-bowl", "pineapple-bowl-table"]
        assert reply.reasons == ["step C", "step D"]
        assert reply.scene_description.startswith("pineapple")
        assert reply.backend == "x" and reply.raw == text


def test_parse_plan_paper_style_keys_and_lowercase_letters():
    raw = json.dumps({"description": "scene", "actions": [
        {"action": "take the pineapple out of the bowl", "action_letter": "d", "reasoning": "undo first"},
        {"action": "put it back", "action_letter": "(c)", "reasoning": "target"}]})
    reply = parse_plan(raw, SPECS, "pineapple-table-bowl")
    assert reply.tasks == ["pineapple-bowl-table", "pineapple-table-bowl"]
    assert reply.reasons == ["undo first", "target"] and reply.scene_description == "scene"


def test_parse_plan_by_action_text_without_letter():
    raw = json.dumps({"scene_description": "", "actions": [{"action": SPECS[0].instruction.upper()}]})
    assert parse_plan(raw, SPECS, NAMES[0]).tasks == [NAMES[0]]


@pytest.mark.parametrize(("raw", "message"), [
    ("I think the robot should move the pineapple.", "not valid JSON"),
    ("{\"actions\": [", "not valid JSON"),
    ("", "empty"),
    ("[1, 2]", "must be a JSON object"),
    (json.dumps({"scene_description": "s", "actions": []}), "schema"),
    (json.dumps({"scene_description": "s"}), "'actions' is a required property"),
    (json.dumps({"scene_description": "s", "actions": "A"}), "schema"),
    (json.dumps({"scene_description": 3, "actions": [{"letter": "A"}]}), "scene_description"),
    (json.dumps({"actions": [{"reason": "no letter, no text"}]}), "schema"),
    (json.dumps({"actions": [{"letter": 1}]}), "schema"),
    (json.dumps({"actions": [{"letter": "Z"}]}), "unknown letter 'Z'"),
    (json.dumps({"actions": [{"action": "juggle the pineapple"}]}), "not one of the offered actions"),
    (json.dumps({"actions": [{"letter": "A", "action": SPECS[1].instruction}]}), "but its text names"),
    (json.dumps({"actions": [{"letter": "B"}]}), "not the target"),
    (json.dumps({"actions": [{"letter": "A"}, {"letter": "B"}]}), "not the target 'pineapple-table-shelf'"),
])
def test_parse_plan_rejects(raw: str, message: str):
    with pytest.raises(PlannerError, match=re.escape(message)):
        parse_plan(raw, SPECS, "pineapple-table-shelf")


def test_parse_plan_only_offered_tasks_count():
    offered = SPECS[:2]  # A, B only: "C" is not offered even though the task exists
    with pytest.raises(PlannerError, match="unknown letter 'C'"):
        parse_plan(json.dumps({"actions": [{"letter": "C"}, {"letter": "A"}]}), offered, NAMES[0])


def test_parse_verdict():
    v = parse_verdict('Thinking...\n```json\n{"reasoning": "moved", "completed": true}\n```', backend="g")
    assert v.success is True and v.reasoning == "moved" and v.backend == "g"
    assert parse_verdict('{"reasoning": "fell", "completed": false}').success is False


@pytest.mark.parametrize(("raw", "message"), [
    ("yes it worked", "not valid JSON"),
    ('{"reasoning": "ok", "completed": "true"}', "completed"),
    ('{"reasoning": "ok", "completed": 1}', "completed"),
    ('{"completed": true}', "'reasoning' is a required property"),
    ('{"reasoning": "ok"}', "'completed' is a required property"),
    ('{"reasoning": ["a"], "completed": true}', "reasoning"),
])
def test_parse_verdict_rejects(raw: str, message: str):
    with pytest.raises(EvaluatorError, match=re.escape(message)):
        parse_verdict(raw)


# --- images and retry policy ------------------------------------------------------------------------


def test_downscale_and_encode_round_trip():
    big = image(0, 960, 1280)
    small = vlm_images.downscale(big, 640)
    assert small.shape == (480, 640, 3) and small.dtype == np.uint8
    assert vlm_images.downscale(image(1), 640).shape == (48, 64, 3)  # never enlarged
    data, mime = vlm_images.encode(small, "png")
    assert mime == "image/png" and np.array_equal(vlm_images.decode(data), small)
    data, mime = vlm_images.encode(small, "jpeg")
    assert mime == "image/jpeg" and vlm_images.decode(data).shape == small.shape
    with pytest.raises(ValueError, match="uint8"):
        vlm_images.downscale(np.zeros((4, 4, 3), np.float32))


def test_retry_policy_backoff_grows_and_is_capped():
    policy = RetryPolicy(max_attempts=6, base_delay=1.0, max_delay=5.0, jitter=0.5)
    rng = random.Random(0)
    delays = [policy.delay(n, rng) for n in range(1, 6)]
    assert 1.0 <= delays[0] <= 1.5 and 2.0 <= delays[1] <= 3.0
    assert max(delays) <= 5.0 and delays[-1] == 5.0
    with pytest.raises(ValueError):
        RetryPolicy(max_attempts=0)


# --- fake servers -----------------------------------------------------------------------------------


@dataclass
class Reply:
    status: int = 200
    body: Any = None
    delay: float = 0.0


@dataclass
class Received:
    path: str
    headers: dict[str, str]
    body: Any


@dataclass
class FakeServer:
    """A scripted JSON server: each request gets the next scripted reply (then ``default``)."""

    route: re.Pattern[str]
    script: list[Reply]
    default: Reply
    received: list[Received] = field(default_factory=list)
    max_requests: int = 20
    stop: threading.Event = field(default_factory=threading.Event)
    lock: threading.Lock = field(default_factory=threading.Lock)
    url: str = ""

    def next_reply(self, path: str) -> Reply:
        with self.lock:
            if not self.route.fullmatch(path):
                return Reply(404, {"error": {"code": 404, "message": f"no route {path}"}})
            if len(self.received) > self.max_requests:  # a runaway client loop ends here
                return Reply(400, {"error": {"code": 400, "message": "too many requests in test"}})
            return self.script.pop(0) if self.script else self.default


def _handler(fake: FakeServer) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        def do_POST(self) -> None:  # http.server's naming
            length = int(self.headers.get("Content-Length") or 0)
            raw = self.rfile.read(length)
            with fake.lock:
                fake.received.append(Received(self.path, {k.lower(): v for k, v in self.headers.items()},
                                              json.loads(raw or b"null")))
            reply = fake.next_reply(self.path)
            if reply.delay and fake.stop.wait(reply.delay):
                return
            data = json.dumps(reply.body).encode()
            try:
                self.send_response(reply.status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)
            except (BrokenPipeError, ConnectionResetError):  # the client gave up (timeout test)
                pass

        def log_message(self, format: str, *args: Any) -> None:  # quiet test output
            pass

    return Handler


@pytest.fixture
def serve() -> Iterator[Any]:
    """``serve(route, script, default)`` starts a fake server; all are stopped at test end."""
    servers: list[tuple[ThreadingHTTPServer, FakeServer]] = []

    def start(route: str, script: list[Reply], default: Reply) -> FakeServer:
        fake = FakeServer(re.compile(route), list(script), default)
        httpd = ThreadingHTTPServer(("127.0.0.1", 0), _handler(fake))
        httpd.daemon_threads = True
        threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True).start()
        fake.url = f"http://127.0.0.1:{httpd.server_address[1]}"
        servers.append((httpd, fake))
        return fake

    yield start
    for httpd, fake in servers:
        fake.stop.set()
        httpd.shutdown()
        httpd.server_close()


GEMINI_ROUTE = r"/v1(beta)?/models/([^/:]+):generateContent"
OPENAI_ROUTE = r"/v1/chat/completions"


def gemini_text(text: str) -> Reply:
    return Reply(200, {"candidates": [{"content": {"role": "model", "parts": [{"text": text}]},
                                       "finishReason": "STOP", "index": 0}],
                       "modelVersion": MODEL})


def gemini_error(code: int, status: str) -> Reply:
    return Reply(code, {"error": {"code": code, "message": f"fake {status}", "status": status}})


def openai_text(text: str) -> Reply:
    return Reply(200, {"id": "chatcmpl-1", "object": "chat.completion", "created": 0, "model": "fake-vlm",
                       "choices": [{"index": 0, "finish_reason": "stop",
                                    "message": {"role": "assistant", "content": text}}]})


def openai_error(code: int) -> Reply:
    return Reply(code, {"error": {"message": f"fake {code}", "type": "fake", "code": str(code)}})


def gemini(fake: FakeServer, retry: RetryPolicy = FAST, sleeps: list[float] | None = None) -> GeminiClient:
    return GeminiClient(api_key="test-key", base_url=fake.url, retry=retry,
                        sleep=(sleeps.append if sleeps is not None else None))


def openai_client(fake: FakeServer, retry: RetryPolicy = FAST,
                  sleeps: list[float] | None = None) -> OpenAIClient:
    return OpenAIClient("fake-vlm", api_key="test-key", base_url=fake.url + "/v1", retry=retry,
                        sleep=(sleeps.append if sleeps is not None else None))


def gemini_parts(received: Received) -> list[dict[str, Any]]:
    (content,) = received.body["contents"]
    return content["parts"]


def gemini_images(received: Received) -> list[np.ndarray]:
    out = []
    for part in gemini_parts(received):
        blob = part.get("inlineData") or part.get("inline_data")
        if blob:
            assert (blob.get("mimeType") or blob.get("mime_type")) == "image/png"
            out.append(vlm_images.decode(base64.urlsafe_b64decode(blob["data"])))  # the SDK sends url-safe
    return out


def openai_images(received: Received) -> list[np.ndarray]:
    (message,) = received.body["messages"]
    urls = [p["image_url"]["url"] for p in message["content"] if p["type"] == "image_url"]
    assert all(u.startswith("data:image/png;base64,") for u in urls)
    return [vlm_images.decode(base64.b64decode(u.split(",", 1)[1])) for u in urls]


# --- Gemini over the real google-genai SDK ---------------------------------------------------------------


@needs_genai
def test_gemini_plan_round_trip_sends_prompt_images_and_thinking(serve):
    fake = serve(GEMINI_ROUTE, [gemini_text(f"```json\n{plan_json('C', 'D')}\n```")], gemini_error(500, "X"))
    obs = {"right": image(2), "left": image(1, 960, 1280)}
    planner = VLMPlanner(gemini(fake), thinking_budget=0)
    reply = planner.plan(obs, "pineapple-bowl-table", SPECS)
    assert reply.tasks == ["pineapple-table-bowl", "pineapple-bowl-table"] and reply.backend == "gemini"
    assert planner.name == "gemini"
    (req,) = fake.received
    assert req.path == f"/v1/models/{MODEL}:generateContent"
    assert req.headers["x-goog-api-key"] == "test-key"
    texts = [p["text"] for p in gemini_parts(req) if "text" in p]
    assert texts[-1] == planner.last_prompt and "Target action: D." in texts[-1]
    assert texts[0].startswith("Current scene - left camera")  # left before right, each labelled
    sent = gemini_images(req)
    assert sent[0].shape == (480, 640, 3)  # downscaled from 1280x960
    assert np.array_equal(sent[1], obs["right"])  # small images arrive bit-exact
    thinking = req.body["generationConfig"]["thinkingConfig"]
    assert thinking.get("thinkingBudget", thinking.get("thinking_budget")) == 0


@needs_genai
def test_gemini_eval_round_trip_six_images(serve):
    fake = serve(GEMINI_ROUTE, [gemini_text('{"reasoning": "on the shelf now", "completed": true}')],
                 gemini_error(500, "X"))
    before = {c: image(i) for i, c in enumerate(("wrist", "left", "right"))}
    after = {c: image(10 + i) for i, c in enumerate(("wrist", "left", "right"))}
    evaluator = VLMEvaluator(gemini(fake))
    verdict = evaluator.evaluate(before, after, SPECS[0])
    assert verdict.success is True and verdict.reasoning == "on the shelf now" and verdict.backend == "gemini"
    (req,) = fake.received
    sent = gemini_images(req)
    order = ("left", "right", "wrist")
    expected = [before[c] for c in order] + [after[c] for c in order]
    assert len(sent) == 6 and all(np.array_equal(a, b) for a, b in zip(sent, expected, strict=True))
    texts = [p["text"] for p in gemini_parts(req) if "text" in p]
    assert texts[0].startswith("Image 1: BEFORE - left") and texts[5].startswith("Image 6: AFTER - wrist")
    assert SPECS[0].instruction in texts[-1]
    thinking = req.body["generationConfig"]["thinkingConfig"]
    assert thinking.get("thinkingBudget", thinking.get("thinking_budget")) == 4096


@needs_genai
@pytest.mark.parametrize("status", [429, 500, 503])
def test_gemini_retries_transient_status_then_succeeds(serve, status: int):
    err = gemini_error(status, "RESOURCE_EXHAUSTED" if status == 429 else "INTERNAL")
    fake = serve(GEMINI_ROUTE, [err, gemini_text("hello")], gemini_error(500, "X"))
    sleeps: list[float] = []
    assert gemini(fake, sleeps=sleeps).generate("hi", [], thinking_budget=None, timeout_s=5) == "hello"
    assert len(fake.received) == 2 and len(sleeps) == 1


@needs_genai
def test_gemini_persistent_429_gives_up_after_max_attempts(serve):
    fake = serve(GEMINI_ROUTE, [], gemini_error(429, "RESOURCE_EXHAUSTED"))
    sleeps: list[float] = []
    with pytest.raises(VLMHTTPError, match=r"HTTP 429\) after 3 attempt") as info:
        gemini(fake, sleeps=sleeps).generate("hi", [], thinking_budget=None, timeout_s=5)
    assert info.value.status == 429 and info.value.attempts == 3
    assert len(fake.received) == 3 and len(sleeps) == 2 and sleeps[1] > sleeps[0] * 0.99


@needs_genai
def test_gemini_does_not_retry_other_4xx(serve):
    fake = serve(GEMINI_ROUTE, [], gemini_error(400, "INVALID_ARGUMENT"))
    with pytest.raises(VLMHTTPError, match="after 1 attempt") as info:
        gemini(fake).generate("hi", [], thinking_budget=None, timeout_s=5)
    assert info.value.status == 400 and len(fake.received) == 1


@needs_genai
def test_gemini_timeout_is_retried_then_fails(serve):
    fake = serve(GEMINI_ROUTE, [], Reply(200, {}, delay=3.0))
    client = gemini(fake, retry=RetryPolicy(max_attempts=2, base_delay=0.001, max_delay=0.001))
    with pytest.raises(VLMTimeoutError, match="after 2 attempt") as info:
        client.generate("hi", [], thinking_budget=None, timeout_s=0.25)
    assert info.value.attempts == 2 and len(fake.received) == 2


@needs_genai
def test_gemini_timeout_then_success(serve):
    script = [Reply(200, {}, delay=3.0), gemini_text("late but fine")]
    fake = serve(GEMINI_ROUTE, script, gemini_error(500, "X"))
    assert gemini(fake).generate("hi", [], thinking_budget=None, timeout_s=0.25) == "late but fine"


@needs_genai
def test_gemini_empty_reply_is_an_error(serve):
    blocked = Reply(200, {"candidates": [{"finishReason": "SAFETY"}]})
    fake = serve(GEMINI_ROUTE, [blocked], gemini_error(500, "X"))
    with pytest.raises(VLMReplyError, match="no text"):
        gemini(fake).generate("hi", [], thinking_budget=None, timeout_s=5)


@needs_genai
def test_gemini_missing_key_is_a_clear_error():
    with pytest.raises(VLMConfigError, match="GEMINI_API_KEY"):
        GeminiClient()


@needs_genai
def test_gemini_key_from_environment_is_sent_but_never_shown(serve, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("GEMINI_API_KEY", "env-secret-key")
    fake = serve(GEMINI_ROUTE, [], gemini_error(403, "PERMISSION_DENIED"))
    client = GeminiClient(base_url=fake.url, retry=FAST)
    assert "env-secret-key" not in repr(client)
    with pytest.raises(VLMHTTPError) as info:
        client.generate("hi", [], thinking_budget=None, timeout_s=5)
    assert fake.received[0].headers["x-goog-api-key"] == "env-secret-key"
    assert "env-secret-key" not in str(info.value)


# --- OpenAI-compatible server over the real openai SDK ------------------------------------------------


@needs_openai
def test_openai_plan_round_trip(serve):
    fake = serve(OPENAI_ROUTE, [openai_text(f"My plan:\n{plan_json('A')}")], openai_error(500))
    obs = {"left": image(3), "right": image(4)}
    planner = make_planner("openai", model="fake-vlm", api_key="test-key", base_url=fake.url + "/v1",
                           retry=FAST)
    reply = planner.plan(obs, NAMES[0], SPECS)
    assert reply.tasks == [NAMES[0]] and reply.backend == "openai" and planner.name == "openai"
    (req,) = fake.received
    assert req.headers["authorization"] == "Bearer test-key"
    assert req.body["model"] == "fake-vlm"
    (message,) = req.body["messages"]
    texts = [p["text"] for p in message["content"] if p["type"] == "text"]
    assert texts[-1] == planner.last_prompt and "A. " + SPECS[0].instruction in texts[-1]
    sent = openai_images(req)
    assert np.array_equal(sent[0], obs["left"]) and np.array_equal(sent[1], obs["right"])


@needs_openai
def test_openai_eval_round_trip(serve):
    fake = serve(OPENAI_ROUTE, [openai_text('{"reasoning": "bowl knocked over", "completed": false}')],
                 openai_error(500))
    before = {c: image(20 + i) for i, c in enumerate(("left", "right", "wrist"))}
    after = {c: image(30 + i) for i, c in enumerate(("left", "right", "wrist"))}
    evaluator = make_evaluator("openai", model="fake-vlm", base_url=fake.url + "/v1", retry=FAST)
    verdict = evaluator.evaluate(before, after, SPECS[2])
    assert verdict.success is False and verdict.reasoning == "bowl knocked over"
    (req,) = fake.received
    assert req.headers["authorization"] == "Bearer not-needed"  # loopback server: dummy key allowed
    assert len(openai_images(req)) == 6


@needs_openai
@pytest.mark.parametrize("status", [429, 500])
def test_openai_retries_transient_status_then_succeeds(serve, status: int):
    fake = serve(OPENAI_ROUTE, [openai_error(status), openai_text("ok")], openai_error(500))
    sleeps: list[float] = []
    assert openai_client(fake, sleeps=sleeps).generate("hi", [("x", image(5))], thinking_budget=None,
                                                       timeout_s=5) == "ok"
    assert len(fake.received) == 2 and len(sleeps) == 1


@needs_openai
def test_openai_persistent_429_and_no_retry_on_401(serve):
    fake = serve(OPENAI_ROUTE, [], openai_error(429))
    with pytest.raises(VLMHTTPError, match="after 3 attempt") as info:
        openai_client(fake).generate("hi", [], thinking_budget=None, timeout_s=5)
    assert info.value.status == 429 and len(fake.received) == 3
    fake401 = serve(OPENAI_ROUTE, [], openai_error(401))
    with pytest.raises(VLMHTTPError, match="after 1 attempt") as info:
        openai_client(fake401).generate("hi", [], thinking_budget=None, timeout_s=5)
    assert info.value.status == 401 and len(fake401.received) == 1


@needs_openai
def test_openai_timeout_is_retried_then_fails(serve):
    fake = serve(OPENAI_ROUTE, [], Reply(200, {}, delay=3.0))
    client = openai_client(fake, retry=RetryPolicy(max_attempts=2, base_delay=0.001, max_delay=0.001))
    with pytest.raises(VLMTimeoutError, match="after 2 attempt") as info:
        client.generate("hi", [], thinking_budget=None, timeout_s=0.25)
    assert info.value.attempts == 2 and len(fake.received) == 2


@needs_openai
def test_openai_connection_refused_is_retried():
    with socket.socket() as sock:  # reserve a free port, then close it: nobody listens there
        sock.bind(("127.0.0.1", 0))
        dead = f"http://127.0.0.1:{sock.getsockname()[1]}/v1"
    sleeps: list[float] = []
    client = OpenAIClient("fake-vlm", base_url=dead, retry=FAST, sleep=sleeps.append)
    with pytest.raises(VLMConnectionError, match="after 3 attempt") as info:
        client.generate("hi", [], thinking_budget=None, timeout_s=2)
    assert info.value.attempts == 3 and len(sleeps) == 2


@needs_openai
def test_openai_missing_key_or_model_is_a_clear_error(monkeypatch: pytest.MonkeyPatch):
    with pytest.raises(VLMConfigError, match="OPENAI_API_KEY"):
        OpenAIClient("some-model", base_url="https://api.example.com/v1")
    with pytest.raises(VLMConfigError, match="OPENAI_MODEL"):
        OpenAIClient(base_url="http://127.0.0.1:1/v1")
    monkeypatch.setenv("OPENAI_MODEL", "env-model")
    monkeypatch.setenv("OPENAI_BASE_URL", "http://localhost:8000/v1")
    client = OpenAIClient()
    assert client.model == "env-model" and client.base_url == "http://localhost:8000/v1"
    assert OpenAIClient(base_url="https://api.example.com/v1", allow_no_key=True).model == "env-model"


# --- backends never let a failure escape as anything but PlannerError / EvaluatorError -----------------


class BrokenClient:
    name = "broken"

    def __init__(self, exc: Exception | None = None, text: str = "") -> None:
        self.exc, self.text = exc, text

    def generate(self, prompt, images, *, thinking_budget, timeout_s) -> str:
        if self.exc:
            raise self.exc
        return self.text


@pytest.mark.parametrize("client", [
    BrokenClient(RuntimeError("socket exploded")),
    BrokenClient(VLMHTTPError("HTTP 503", status=503, attempts=4)),
    BrokenClient(text="no json here"),
    BrokenClient(text=plan_json("B")),  # wrong target last
])
def test_planner_failures_become_planner_error(client):
    with pytest.raises(PlannerError, match="broken planner"):
        VLMPlanner(client).plan({"left": image(0)}, NAMES[0], SPECS)


def test_planner_bad_inputs_become_planner_error():
    planner = VLMPlanner(BrokenClient(text=plan_json("A")))
    with pytest.raises(PlannerError, match="not among the offered"):
        planner.plan({"left": image(0)}, "juggle", SPECS)
    with pytest.raises(PlannerError, match="no camera images"):
        planner.plan({}, NAMES[0], SPECS)
    with pytest.raises(PlannerError, match="uint8"):
        planner.plan({"left": np.zeros((4, 4), np.float64)}, NAMES[0], SPECS)


@pytest.mark.parametrize("client", [
    BrokenClient(RuntimeError("boom")),
    BrokenClient(VLMTimeoutError("timed out", attempts=4)),
    BrokenClient(text='{"reasoning": "x", "completed": "yes"}'),
])
def test_evaluator_failures_become_evaluator_error(client):
    with pytest.raises(EvaluatorError, match="broken evaluator"):
        VLMEvaluator(client).evaluate({"left": image(0)}, {"left": image(1)}, SPECS[0])
    with pytest.raises(EvaluatorError, match="at least one image"):
        VLMEvaluator(client).evaluate({}, {"left": image(1)}, SPECS[0])


@needs_genai
def test_persistent_server_error_becomes_planner_error(serve):
    fake = serve(GEMINI_ROUTE, [], gemini_error(503, "UNAVAILABLE"))
    planner = make_planner("gemini", api_key="k", base_url=fake.url, retry=FAST, timeout_s=5)
    with pytest.raises(PlannerError, match=r"HTTP 503\) after 3 attempt"):
        planner.plan({"left": image(0)}, NAMES[0], SPECS)


def test_factories():
    with pytest.raises(ValueError, match="unknown VLM backend"):
        make_planner("symbolic")
    client = BrokenClient(text="{}")
    ev = make_evaluator("gemini", client=client, thinking_budget=128)
    assert ev.client is client and ev.thinking_budget == 128
    assert make_planner("gemini", client=client).thinking_budget == 0
    with pytest.raises(VLMConfigError):
        make_evaluator("gemini")
