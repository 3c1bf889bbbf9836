"""VLM prompts, reply parsing, images, settings, and the planner/judge backends over fake clients.

The real google-genai and openai SDKs against the stand-in server are in test_vlm_standin.py.
"""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import numpy as np
import pytest

from tether.interfaces import CallStats, EvaluatorError, JudgeContext, PlannerError, PlanReply, Verdict
from tether.tasks import PLAY_TASKS
from tether.vlm import images as vlm_images
from tether.vlm.backends import VLMJudge, VLMPlanner, make_judge, make_planner
from tether.vlm.clients import GeminiClient, OpenAIClient
from tether.vlm.errors import VLMConfigError, VLMHTTPError, VLMTimeoutError
from tether.vlm.parsing import parse_plan, parse_verdict
from tether.vlm.prompts import evaluator_prompt, letters, planner_prompt, verdict_image_labels
from tether.vlm.retry import Exchange
from tether.vlm.settings import JUDGE_SETTINGS, PLANNER_SETTINGS, VLMSettings
from tether.world import Observation, RobotState

SPECS = list(PLAY_TASKS)
NAMES = [s.name for s in SPECS]  # A..F in this order
_ENV = ("GEMINI_API_KEY", "GOOGLE_API_KEY", "OPENAI_API_KEY", "OPENAI_BASE_URL", "OPENAI_MODEL")


def image(seed: int, h: int = 48, w: int = 64) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def observe(images: dict[str, np.ndarray], frame: str = "f") -> Observation:
    robot = RobotState(np.zeros(3), np.array([1.0, 0, 0, 0]), 0.08, False, np.zeros(7))
    return Observation(images, {}, robot, 0.0, frame)


def views(seed: int) -> Observation:
    return observe({c: image(seed + i) for i, c in enumerate(("wrist", "right", "left"))}, f"f{seed}")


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
    markup = f"[/INST] The pineapple should go [b]back[/b].\n{raw}\n[/INST]"
    for text in (raw, f"```json\n{raw}\n```", f"Here is my plan:\n{raw}\nGood luck!",
                 f"Sure.\n```\n{raw}\n```\n", markup):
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
    with pytest.raises(PlannerError, match=re.escape(message)) as info:
        parse_plan(raw, SPECS, "pineapple-table-shelf")
    assert info.value.raw == raw


def test_rejected_reply_is_quoted_whole_and_verbatim():
    long_markup = "[/INST] The pineapple should go " + "[b]on the shelf[/b] " * 40 + "\x1b[31m [INST]"
    with pytest.raises(PlannerError) as info:
        parse_plan(long_markup, SPECS, NAMES[0])
    message = str(info.value)
    assert repr(long_markup) in message  # whole, not cut into a broken tag
    assert "\x1b" not in message and "\n" not in message  # nothing that can drive a terminal
    assert info.value.raw == long_markup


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


# --- images and settings ----------------------------------------------------------------------------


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


def test_prepare_follows_the_settings():
    frame = np.zeros((720, 1280, 3), np.uint8)
    frame[200:400, 300:700] = (200, 180, 30)
    (jpeg,) = vlm_images.prepare([("a", frame)], VLMSettings(max_side=768, jpeg_quality=85))
    assert (jpeg.width, jpeg.height, jpeg.mime, jpeg.label) == (768, 432, "image/jpeg", "a")
    (png,) = vlm_images.prepare([("a", frame)], VLMSettings(max_side=None, image_format="png"))
    assert (png.width, png.height, png.mime) == (1280, 720, "image/png")
    assert np.array_equal(vlm_images.decode(png.data), frame)


def test_gemini_tile_tokens():
    assert vlm_images.gemini_image_tokens(384, 288) == 258
    assert vlm_images.gemini_image_tokens(640, 480) == 258  # one 768x768 tile
    assert vlm_images.gemini_image_tokens(768, 432) == 258
    assert vlm_images.gemini_image_tokens(1280, 720) == 516
    assert vlm_images.gemini_image_tokens(1600, 900) == 258 * 3 * 2


def test_settings_defaults_per_role_and_validation():
    assert PLANNER_SETTINGS.cameras == ("left", "right") and PLANNER_SETTINGS.thinking_budget == 0
    assert JUDGE_SETTINGS.cameras == ("left", "right", "wrist") and JUDGE_SETTINGS.thinking_budget == 4096
    for s in (PLANNER_SETTINGS, JUDGE_SETTINGS):
        assert s.image_format == "jpeg" and s.max_side == 768 and s.timeout_s <= s.budget_s
    assert VLMSettings(cameras=["left"]).cameras == ("left",)  # a list from a CLI becomes a tuple
    bad = [dict(timeout_s=0), dict(budget_s=-1), dict(max_attempts=0), dict(backoff_s=5, backoff_max_s=1),
           dict(max_side=4), dict(image_format="webp"), dict(jpeg_quality=101), dict(cameras=()),
           dict(cameras=("left", "left")), dict(thinking_budget=-5)]
    for kw in bad:
        field = next(iter(kw))
        with pytest.raises(VLMConfigError, match=field):
            VLMSettings(**kw)
    with pytest.raises(VLMConfigError, match="unknown VLM setting"):
        PLANNER_SETTINGS.with_changes(timeout=3)
    assert PLANNER_SETTINGS.with_changes(timeout_s=3).timeout_s == 3
    with pytest.raises(VLMConfigError, match="wrist"):
        JUDGE_SETTINGS.check_cameras(["left", "right"])
    JUDGE_SETTINGS.check_cameras(["left", "right", "wrist"])


# --- backends over fake clients ---------------------------------------------------------------------


class FakeClient:
    """Returns scripted text (or raises) and records what it was asked."""

    name = "fake"

    def __init__(self, text: str = "", exc: Exception | None = None, requests: int = 1,
                 retry_reasons: tuple[str, ...] = ()) -> None:
        self.text, self.exc, self.n, self.reasons = text, exc, requests, retry_reasons
        self.calls: list[tuple[str, list[vlm_images.EncodedImage], VLMSettings]] = []

    def generate(self, prompt, images, settings) -> Exchange:
        self.calls.append((prompt, list(images), settings))
        if self.exc:
            raise self.exc
        return Exchange(self.text, self.n, self.reasons, 1234 * self.n, 0.01)


def test_planner_sends_the_static_views_and_counts_the_call():
    client = FakeClient(plan_json("C", "D"), requests=2, retry_reasons=("http 429",))
    planner = VLMPlanner(client)
    assert planner.privileged is False and planner.name == "fake"
    reply = planner.plan(views(0), "pineapple-bowl-table", SPECS)
    assert isinstance(reply, PlanReply) and reply.tasks == ["pineapple-table-bowl", "pineapple-bowl-table"]
    prompt, sent, settings = client.calls[0]
    assert [im.label for im in sent] == [
        "Current scene - left camera (static, looking at the scene from the left):",
        "Current scene - right camera (static, looking at the scene from the right):"]
    assert prompt == planner.last_prompt and settings is PLANNER_SETTINGS
    st = reply.stats
    assert isinstance(st, CallStats) and reply.calls == st.requests == 2
    assert st.retry_reasons == ("http 429",) == reply.retries and st.failure is None
    assert st.images == 2 and st.image_bytes == sum(len(im.data) for im in sent) and st.bytes_sent == 2468
    assert st.as_dict()["retry_reasons"] == ["http 429"] and json.dumps(st.as_dict())


def test_judge_sends_before_and_after_of_three_cameras():
    client = FakeClient('{"reasoning": "on the shelf now", "completed": true}')
    judge = VLMJudge(client)
    assert judge.asynchronous is True and judge.privileged is False
    verdict = judge.judge(views(0), views(10), JudgeContext(SPECS[0]))
    assert isinstance(verdict, Verdict) and verdict.success is True and verdict.backend == "fake"
    _prompt, sent, settings = client.calls[0]
    assert settings is JUDGE_SETTINGS and len(sent) == 6
    assert sent[0].label.startswith("Image 1: BEFORE - left")
    assert sent[5].label.startswith("Image 6: AFTER - wrist")
    assert verdict.stats.images == 6 and verdict.calls == 1


@pytest.mark.parametrize(("client", "failure"), [
    (FakeClient(exc=RuntimeError("socket exploded")), "error"),
    (FakeClient(exc=VLMHTTPError("HTTP 503", reason="http 503", status=503, requests=3,
                                 retry_reasons=("http 503", "http 503"), bytes_sent=99)), "http 503"),
    (FakeClient(text="no json here"), "malformed"),
    (FakeClient(text=plan_json("B")), "malformed"),  # wrong target last
])
def test_planner_failures_become_planner_error_with_counts(client, failure):
    with pytest.raises(PlannerError, match="fake planner") as info:
        VLMPlanner(client).plan(views(0), NAMES[0], SPECS)
    st = info.value.stats
    assert st is not None and st.failure == failure and st.images == 2
    if failure == "http 503":
        assert info.value.calls == 3 and info.value.retries == ("http 503", "http 503")
        assert st.bytes_sent == 99
    if failure == "malformed":
        assert info.value.raw == client.text and info.value.calls == 1


def test_planner_bad_inputs_become_planner_error():
    planner = VLMPlanner(FakeClient(text=plan_json("A")))
    with pytest.raises(PlannerError, match="not among the offered") as info:
        planner.plan(views(0), "juggle", SPECS)
    assert info.value.stats.failure == "input" and info.value.calls == 0
    with pytest.raises(PlannerError, match=r"camera\(s\) right not in the observation") as info:
        planner.plan(observe({"left": image(0)}), NAMES[0], SPECS)
    assert info.value.stats.failure == "input"
    every = VLMPlanner(FakeClient(text=plan_json("A")), VLMSettings(cameras=None))
    with pytest.raises(PlannerError, match="no camera images"):
        every.plan(observe({}), NAMES[0], SPECS)
    assert every.plan(observe({"top": image(1)}), NAMES[0], SPECS).stats.images == 1


@pytest.mark.parametrize("client", [
    FakeClient(exc=RuntimeError("boom")),
    FakeClient(exc=VLMTimeoutError("timed out", requests=4, retry_reasons=("timeout",) * 3)),
    FakeClient(text='{"reasoning": "x", "completed": "yes"}'),
])
def test_judge_failures_become_evaluator_error(client):
    with pytest.raises(EvaluatorError, match="fake judge") as info:
        VLMJudge(client).judge(views(0), views(1), JudgeContext(SPECS[0]))
    assert info.value.stats is not None and info.value.stats.failure in ("error", "timeout", "malformed")
    with pytest.raises(EvaluatorError, match="wrist"):
        VLMJudge(client).judge(observe({"left": image(0)}), views(1), JudgeContext(SPECS[0]))


def test_factories_split_settings_from_client_keywords():
    with pytest.raises(ValueError, match="unknown VLM backend"):
        make_planner("symbolic")
    client = FakeClient(text="{}")
    judge = make_judge("gemini", client=client, thinking_budget=128, timeout_s=5)
    assert judge.client is client and judge.settings.thinking_budget == 128 and judge.settings.timeout_s == 5
    assert judge.settings.cameras == JUDGE_SETTINGS.cameras
    assert make_planner("gemini", client=client).settings is PLANNER_SETTINGS
    custom = VLMSettings(max_side=512)
    assert make_planner("openai", client=client, settings=custom, jpeg_quality=70).settings == \
        VLMSettings(max_side=512, jpeg_quality=70)
    with pytest.raises(VLMConfigError):
        make_judge("gemini")  # no key
    with pytest.raises(VLMConfigError, match=r"unknown setting\(s\) timeout for the openai backend"):
        make_planner("openai", model="m", base_url="http://127.0.0.1:1/v1", timeout=3)
    with pytest.raises(VLMConfigError, match="together with a ready client"):
        make_planner("openai", client=client, model="m")


def test_missing_key_or_model_is_a_clear_error(monkeypatch: pytest.MonkeyPatch):
    with pytest.raises(VLMConfigError, match="GEMINI_API_KEY"):
        GeminiClient()
    with pytest.raises(VLMConfigError, match="OPENAI_API_KEY"):
        OpenAIClient("some-model", base_url="https://api.example.com/v1")
    with pytest.raises(VLMConfigError, match="OPENAI_MODEL"):
        OpenAIClient(base_url="http://127.0.0.1:1/v1")
    monkeypatch.setenv("OPENAI_MODEL", "env-model")
    monkeypatch.setenv("OPENAI_BASE_URL", "http://localhost:8000/v1")
    client = OpenAIClient()
    assert client.model == "env-model" and client.base_url == "http://localhost:8000/v1"
    assert OpenAIClient(base_url="https://api.example.com/v1", allow_no_key=True).model == "env-model"


# --- layering and printing --------------------------------------------------------------------------


VLM_SOURCES = sorted((Path(__file__).parents[1] / "src" / "tether" / "vlm").glob("*.py"))


@pytest.mark.parametrize("path", VLM_SOURCES, ids=lambda p: p.name)
def test_vlm_imports_no_play_sim_or_rich_and_never_prints(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            mods = [node.module or ""]
        elif isinstance(node, ast.Import):
            mods = [a.name for a in node.names]
        else:
            mods = []
        for m in mods:
            banned = ("tether.play", "tether.sim", "tether.cli", "rich")
            assert not m.startswith(banned), f"{path.name} imports {m}"
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            assert node.func.id != "print", f"{path.name} calls print()"
