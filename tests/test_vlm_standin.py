"""Every fault case through the real openai and google-genai SDKs against tether's stand-in server.

The stand-in (``tether.vlm.standin``) runs on 127.0.0.1 for each test and answers like an
imperfect VLM, then misbehaves on purpose: 429 then OK, 5xx, malformed content, bracketed
llama-style markup, an HTTP body that is not JSON, a hang past the client's timeout.
Each case checks the outcome and that it was counted (requests, retry reasons, failure).
"""

from __future__ import annotations

import functools
import importlib.util
import json
import socket
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from tether.interfaces import EvaluatorError, JudgeContext, PlannerError
from tether.tasks import PLAY_TASKS
from tether.vlm import images as vlm_images
from tether.vlm.backends import VLMJudge, VLMPlanner, make_judge, make_planner
from tether.vlm.clients import GeminiClient, OpenAIClient
from tether.vlm.errors import VLMConnectionError, VLMHTTPError
from tether.vlm.settings import VLMSettings
from tether.vlm.standin import Fault, PlanQuestion, StandinVLM
from tether.world import Observation, RobotState


def _installed(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


APIS = [pytest.param("openai", marks=pytest.mark.skipif(not _installed("openai"), reason="no openai")),
        pytest.param("gemini", marks=pytest.mark.skipif(not _installed("google.genai"), reason="no genai"))]
SPECS = list(PLAY_TASKS)
TARGET = "pineapple-table-bowl"  # letter C
FAST = dict(timeout_s=2.0, budget_s=6.0, max_attempts=3, backoff_s=0.01, backoff_max_s=0.02)
_ENV = ("GEMINI_API_KEY", "GOOGLE_API_KEY", "GOOGLE_GENAI_API_VERSION", "GOOGLE_GENAI_USE_VERTEXAI",
        "GOOGLE_GENAI_USE_ENTERPRISE", "GOOGLE_CLOUD_PROJECT", "GOOGLE_CLOUD_LOCATION", "OPENAI_API_KEY",
        "OPENAI_BASE_URL", "OPENAI_MODEL", "HTTP_PROXY", "HTTPS_PROXY", "ALL_PROXY", "http_proxy",
        "https_proxy", "all_proxy")


@pytest.fixture(autouse=True)
def clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in _ENV:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")


@pytest.fixture
def standin() -> Iterator[StandinVLM]:
    with StandinVLM(hang_s=10.0, keep_images=True) as server:
        yield server


@functools.cache
def scene(seed: int, scale: int = 4) -> Observation:
    """Smooth noisy frames; ``scale=1`` gives the simulator's sizes (static 640x480, wrist 320x240),
    the default a quarter of that (fault cases need no more)."""
    rng = np.random.default_rng(seed)
    def frame(h: int, w: int) -> np.ndarray:
        y, x = np.mgrid[0:h, 0:w]
        base = np.stack([x * 255 // w, y * 255 // h, np.full_like(x, 90)], axis=-1)
        return np.clip(base + rng.integers(-8, 9, (h, w, 3)), 0, 255).astype(np.uint8)
    images = {"left": frame(480 // scale, 640 // scale), "right": frame(480 // scale, 640 // scale),
              "wrist": frame(240 // scale, 320 // scale)}
    robot = RobotState(np.zeros(3), np.array([1.0, 0, 0, 0]), 0.08, False, np.zeros(7))
    return Observation(images, {}, robot, float(seed), f"frame-{seed}")


def client_kw(api: str, server: StandinVLM) -> dict[str, Any]:
    if api == "openai":
        return {"model": "standin", "base_url": server.openai_base_url}
    return {"api_key": "test-key", "base_url": server.gemini_base_url}


def planner(api: str, server: StandinVLM, **settings: Any) -> VLMPlanner:
    return make_planner(api, **client_kw(api, server), **{**FAST, **settings})


def judge(api: str, server: StandinVLM, **settings: Any) -> VLMJudge:
    return make_judge(api, **client_kw(api, server), **{**FAST, **settings})


# --- answers without faults -------------------------------------------------------------------------


@pytest.mark.parametrize("api", APIS)
def test_plan_and_verdict_round_trip_with_the_default_settings(api, standin):
    reply = make_planner(api, **client_kw(api, standin)).plan(scene(0, 1), TARGET, SPECS)
    assert reply.tasks == [TARGET] and reply.backend == api and reply.calls == 1
    j = make_judge(api, **client_kw(api, standin))
    verdict = j.judge(scene(0, 1), scene(1, 1), JudgeContext(SPECS[2]))
    assert verdict.success is True and verdict.calls == 1
    plan_req, verdict_req = standin.requests
    assert plan_req.api == verdict_req.api == api
    assert (plan_req.question, plan_req.images, plan_req.image_types) == ("plan", 2, ("image/jpeg",) * 2)
    assert plan_req.image_sizes == ((640, 480), (640, 480))
    assert verdict_req.question == "verdict" and verdict_req.images == 6
    assert verdict_req.image_sizes[2] == (320, 240) and verdict_req.image_sizes[5] == (320, 240)
    if api == "gemini":
        assert plan_req.path.endswith("/models/gemini-robotics-er-1.5-preview:generateContent")
        assert (plan_req.thinking_budget, verdict_req.thinking_budget) == (0, 4096)
        assert plan_req.auth == "x-goog-api-key"
    else:
        assert plan_req.model == "standin" and plan_req.auth == "bearer"
    for stats, req in ((reply.stats, plan_req), (verdict.stats, verdict_req)):
        assert stats.images == req.images and stats.image_bytes == sum(len(d) for d in req.image_data)
        assert abs(stats.bytes_sent - req.body_bytes) / req.body_bytes < 0.02  # our count ~ the HTTP body


@pytest.mark.parametrize("api", APIS)
def test_png_full_size_arrives_bit_exact(api, standin):
    obs = scene(3)
    planner(api, standin, image_format="png", max_side=None).plan(obs, TARGET, SPECS)
    (req,) = standin.requests
    assert req.image_types == ("image/png",) * 2
    sent = [vlm_images.decode(d) for d in req.image_data]
    assert np.array_equal(sent[0], obs.images["left"]) and np.array_equal(sent[1], obs.images["right"])


def test_stand_in_plans_with_a_given_function(standin):
    standin.plan_fn = lambda q: ["D", q.target]  # undo first, then the target
    reply = planner("openai", standin).plan(scene(0), TARGET, SPECS)
    assert reply.tasks == ["pineapple-bowl-table", TARGET]


# --- faults -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("api", APIS)
def test_429_then_ok_succeeds_and_the_retry_is_counted(api, standin):
    standin.push("429")
    reply = planner(api, standin).plan(scene(0), TARGET, SPECS)
    assert reply.tasks == [TARGET] and reply.calls == 2
    assert reply.stats.retry_reasons == ("http 429",) and reply.stats.failure is None
    assert [r.answered for r in standin.requests] == ["429", "ok"]


@pytest.mark.parametrize("api", APIS)
def test_retry_after_is_honoured(api, standin):
    standin.push(Fault("429", seconds=0.4))
    p = planner(api, standin)
    t0 = time.monotonic()
    reply = p.plan(scene(0), TARGET, SPECS)
    first, second = standin.requests
    assert second.received_at - first.received_at >= 0.4 and time.monotonic() - t0 < 3
    assert reply.stats.retry_reasons == ("http 429",)


@pytest.mark.parametrize("api", APIS)
def test_server_errors_are_retried_then_give_up(api, standin):
    standin.push("500", "503")
    reply = judge(api, standin).judge(scene(0), scene(1), JudgeContext(SPECS[0]))
    assert reply.success is True and reply.stats.retry_reasons == ("http 500", "http 503")
    standin.push("500", "500", "500")
    with pytest.raises(EvaluatorError, match=r"after 3 attempt\(s\)") as info:
        judge(api, standin).judge(scene(0), scene(1), JudgeContext(SPECS[0]))
    st = info.value.stats
    assert info.value.calls == 3 and st.failure == "http 500" and st.retry_reasons == ("http 500", "http 500")
    assert st.images == 6 and st.bytes_sent > 0 and standin.pending() == 0


@pytest.mark.parametrize("api", APIS)
def test_other_4xx_is_not_retried(api, standin):
    standin.push("400")
    with pytest.raises(PlannerError) as info:
        planner(api, standin).plan(scene(0), TARGET, SPECS)
    assert info.value.calls == 1 and info.value.stats.failure == "http 400" and len(standin.requests) == 1


@pytest.mark.parametrize("api", APIS)
def test_malformed_content_is_an_error_naming_it(api, standin):
    standin.push("malformed", to="plan")
    standin.push("malformed", to="verdict")
    with pytest.raises(PlannerError, match="not valid JSON") as info:
        planner(api, standin).plan(scene(0), TARGET, SPECS)
    assert info.value.stats.failure == "malformed" and info.value.calls == 1
    assert "I think the robot should move the pineapple" in info.value.raw
    with pytest.raises(EvaluatorError, match="not valid JSON") as info:
        judge(api, standin).judge(scene(0), scene(1), JudgeContext(SPECS[0]))
    assert info.value.stats.failure == "malformed" and info.value.calls == 1


@pytest.mark.parametrize("api", APIS)
def test_bracketed_markup_is_parsed_or_rejected_cleanly_and_kept_verbatim(api, standin):
    standin.push("markup", "markup-only")
    p = planner(api, standin)
    reply = p.plan(scene(0), TARGET, SPECS)  # markup around a valid answer: parsed
    assert reply.tasks == [TARGET]
    assert reply.raw.startswith("[/INST] The pineapple should go [b]on the shelf[/b]")
    with pytest.raises(PlannerError) as info:  # markup and no answer: rejected, quoted whole
        p.plan(scene(1), TARGET, SPECS)
    text = "[/INST] The pineapple should go [b]on the shelf[/b], I think. [INST]"
    assert info.value.raw == text and repr(text) in str(info.value)
    assert info.value.stats.failure == "malformed"


@pytest.mark.parametrize("api", APIS)
@pytest.mark.parametrize("kind", ["bad-body", "bad-json"])
def test_body_that_is_not_json_is_retried_and_counted(api, kind, standin):
    standin.push(kind)
    reply = planner(api, standin).plan(scene(0), TARGET, SPECS)
    assert reply.tasks == [TARGET] and reply.stats.retry_reasons == ("bad body",)
    standin.push(kind, kind, kind)
    with pytest.raises(PlannerError, match="not the API's JSON") as info:
        planner(api, standin).plan(scene(0), TARGET, SPECS)
    assert info.value.stats.failure == "bad body" and info.value.calls == 3


@pytest.mark.parametrize("api", APIS)
def test_empty_answer_is_an_error(api, standin):
    standin.push("empty")
    with pytest.raises(EvaluatorError, match="no text") as info:
        judge(api, standin).judge(scene(0), scene(1), JudgeContext(SPECS[0]))
    assert info.value.stats.failure == "empty" and info.value.calls == 1


@pytest.mark.parametrize("api", APIS)
def test_hang_past_the_timeout_then_ok(api, standin):
    standin.push("hang")
    p = planner(api, standin, timeout_s=0.5)
    t0 = time.monotonic()
    reply = p.plan(scene(0), TARGET, SPECS)
    assert reply.stats.retry_reasons == ("timeout",) and reply.calls == 2
    assert 0.5 <= time.monotonic() - t0 < 2.5


@pytest.mark.parametrize("api", APIS)
def test_hang_every_time_fails_within_the_total_budget(api, standin):
    standin.push(*["hang"] * 10)
    p = planner(api, standin, timeout_s=0.5, budget_s=1.2, max_attempts=10)
    obs = scene(0)
    t0 = time.monotonic()
    with pytest.raises(PlannerError, match="budget") as info:
        p.plan(obs, TARGET, SPECS)
    took = time.monotonic() - t0
    assert 1.1 <= took < 1.2 + 0.8  # a third request gets what is left, not a full timeout
    st = info.value.stats
    assert st.failure == "timeout" and st.requests == 3 and st.retry_reasons == ("timeout", "timeout")


def test_connection_refused_is_retried_and_counted():
    with socket.socket() as sock:  # reserve a free port, then close it: nobody listens there
        sock.bind(("127.0.0.1", 0))
        dead = f"http://127.0.0.1:{sock.getsockname()[1]}/v1"
    p = VLMPlanner(OpenAIClient("standin", base_url=dead), VLMSettings(**FAST))
    with pytest.raises(PlannerError, match="connection") as info:
        p.plan(scene(0), TARGET, SPECS)
    assert info.value.calls == 3 and info.value.stats.retry_reasons == ("connection", "connection")


def test_client_errors_carry_counts_and_never_the_key(standin, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("GEMINI_API_KEY", "env-secret-key")
    client = GeminiClient(base_url=standin.gemini_base_url)
    assert "env-secret-key" not in repr(client)
    standin.push("429", "429", "429")
    with pytest.raises(VLMHTTPError) as info:
        client.generate("hi", [], VLMSettings(**FAST))
    assert info.value.status == 429 and info.value.requests == 3 and info.value.reason == "http 429"
    assert "env-secret-key" not in str(info.value) and standin.requests[0].auth == "x-goog-api-key"
    assert client.generate("hi", [], VLMSettings(**FAST)).text.startswith("This is tether's stand-in")
    with pytest.raises(VLMConnectionError):
        OpenAIClient("m", base_url="http://127.0.0.1:9/v1").generate("hi", [], VLMSettings(**FAST))


# --- the stand-in itself ----------------------------------------------------------------------------


def test_stand_in_rejects_bad_requests_and_names_unknown_faults(standin):
    def post(path: str, body: Any) -> tuple[int, dict[str, Any]]:
        req = urllib.request.Request(standin.url + path, json.dumps(body).encode(), method="POST")
        try:
            with urllib.request.urlopen(req, timeout=5) as r:
                return r.status, json.loads(r.read())
        except urllib.error.HTTPError as exc:
            return exc.code, json.loads(exc.read())

    bad_image = {"messages": [{"role": "user", "content": [
        {"type": "image_url", "image_url": {"url": "data:image/png;base64,bm90IGFuIGltYWdl"}}]}]}
    status, body = post("/v1/chat/completions", bad_image)
    assert status == 400 and "image 1 is not a decodable image" in body["error"]["message"]
    assert post("/v1/nowhere", {})[0] == 404
    assert post("/v1/chat/completions", {"messages": []})[0] == 400
    with urllib.request.urlopen(standin.url + "/", timeout=5) as r:
        assert b"not a model" in r.read()
    with pytest.raises(ValueError, match="unknown stand-in fault 'explode'"):
        standin.push("explode")
    with pytest.raises(ValueError, match="queue"):
        standin.push("429", to="elsewhere")
    assert Fault.parse("hang:2.5") == Fault("hang", 2.5) and Fault.parse("503").status == 503


def test_per_question_queues_keep_overlapping_calls_deterministic(standin):
    standin.push("500", to="verdict")
    reply = planner("openai", standin).plan(scene(0), TARGET, SPECS)  # the verdict's fault is not used
    assert reply.calls == 1 and standin.pending() == 1
    verdict = judge("openai", standin).judge(scene(0), scene(1), JudgeContext(SPECS[0]))
    assert verdict.stats.retry_reasons == ("http 500",) and standin.pending() == 0


def test_stand_in_stops_promptly_while_a_request_hangs():
    server = StandinVLM(["hang"], hang_s=60.0).start()
    p = planner("openai", server, timeout_s=0.3, budget_s=0.5, max_attempts=1)
    with pytest.raises(PlannerError):
        p.plan(scene(0), TARGET, SPECS)
    t0 = time.monotonic()
    server.stop()
    assert time.monotonic() - t0 < 2.0
    assert isinstance(PlanQuestion("C", {"C": "x"}, 2).actions, dict)


def test_a_failing_answer_function_is_a_500_not_a_hang_up(standin):
    def broken(_q: PlanQuestion) -> list[str]:
        raise KeyError("no such scene")

    standin.plan_fn = broken
    with pytest.raises(PlannerError, match="stand-in answer failed") as info:
        planner("openai", standin).plan(scene(0), TARGET, SPECS)
    assert info.value.stats.failure == "http 500" and info.value.calls == 3
