"""VLM-backed :class:`~tether.interfaces.Planner` and :class:`~tether.interfaces.Judge`.

They pick the cameras, shrink and encode the images, build the prompt, ask the client, and parse
the reply. Every reply and every failure says what the call took (``CallStats``: requests,
retries and why, images, bytes, seconds). Every failure (service, timeout, bad reply, bad input)
leaves as :class:`PlannerError` or :class:`EvaluatorError` with those counts attached, which the
play loop catches to fall back: a flaky VLM must never end hours of unattended play.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tether.interfaces import CallStats, EvaluatorError, JudgeContext, PlannerError, PlanReply, Verdict
from tether.tasks import TaskSpec
from tether.vlm.clients import GeminiClient, OpenAIClient, VLMClient
from tether.vlm.errors import VLMConfigError, VLMError
from tether.vlm.images import EncodedImage, prepare, select
from tether.vlm.parsing import parse_plan, parse_verdict
from tether.vlm.prompts import camera_label, evaluator_prompt, planner_prompt, verdict_image_labels
from tether.vlm.retry import Exchange
from tether.vlm.settings import FIELD_NAMES, JUDGE_SETTINGS, PLANNER_SETTINGS, VLMSettings
from tether.world import Observation

CLIENTS: dict[str, type[GeminiClient] | type[OpenAIClient]] = {"gemini": GeminiClient, "openai": OpenAIClient}

_CallError = type[PlannerError] | type[EvaluatorError]


class _Call:
    """Accumulates one call's counts, whichever way it ends."""

    def __init__(self) -> None:
        self.start = time.monotonic()
        self.images: list[EncodedImage] = []
        self.exchange: Exchange | None = None

    def stats(self, failure: str | None = None, error: VLMError | None = None) -> CallStats:
        ex = self.exchange
        requests = ex.requests if ex else (error.requests if error else 0)
        return CallStats(
            requests=requests,
            retry_reasons=ex.retry_reasons if ex else (error.retry_reasons if error else ()),
            failure=failure,
            images=len(self.images),
            image_bytes=sum(len(im.data) for im in self.images),
            bytes_sent=ex.bytes_sent if ex else (error.bytes_sent if error else 0),
            seconds=time.monotonic() - self.start,
        )


class _VLMBackend:
    """What planner and judge share: the client, the settings, the last prompt sent."""

    privileged = False
    role = "vlm"

    def __init__(self, client: VLMClient, settings: VLMSettings) -> None:
        if not isinstance(settings, VLMSettings):
            raise VLMConfigError(f"settings must be VLMSettings, got {type(settings).__name__}")
        self.client = client
        self.name = client.name
        self.settings = settings
        self.last_prompt = ""

    def _run(self, call: _Call, error: _CallError, build: Callable[[], tuple[str, list[EncodedImage]]],
             parse: Callable[[str], Any]) -> Any:
        """Build the request, send it, parse the reply; any failure as ``error`` with the counts."""
        who = f"{self.name} {self.role}"
        try:
            prompt, call.images = build()
        except Exception as exc:  # a missing camera, an unknown target, a bad image
            raise error(f"{who} could not build the request: {exc}", call.stats("input")) from exc
        self.last_prompt = prompt
        try:
            call.exchange = self.client.generate(prompt, call.images, self.settings)
        except VLMError as exc:
            raise error(f"{who}: {exc}", call.stats(exc.reason, exc)) from exc
        except Exception as exc:  # a client's bug must not end play either
            raise error(f"{who} failed: {type(exc).__name__}: {exc}", call.stats("error")) from exc
        try:
            return parse(call.exchange.text)
        except (PlannerError, EvaluatorError) as exc:
            raise error(f"{who}: {exc}", call.stats("malformed"), raw=call.exchange.text) from exc
        except Exception as exc:
            raise error(f"{who} could not read the reply: {type(exc).__name__}: {exc}",
                        call.stats("malformed"), raw=call.exchange.text) from exc


class VLMPlanner(_VLMBackend):
    """Plans from the current views; thinking is off by default (budget 0), as in the paper."""

    role = "planner"

    def __init__(self, client: VLMClient, settings: VLMSettings = PLANNER_SETTINGS) -> None:
        super().__init__(client, settings)

    def plan(self, observation: Observation, target: str, tasks: list[TaskSpec]) -> PlanReply:
        """A validated plan ending in ``target``; :class:`PlannerError` (with ``stats``) on any failure."""
        call = _Call()

        def build() -> tuple[str, list[EncodedImage]]:
            cams = select(observation.images, self.settings.cameras)
            if not cams:
                raise ValueError("no camera images to plan from")
            prompt = planner_prompt(target, tasks, cams)
            labelled = [(f"Current scene - {camera_label(c)}:", observation.images[c]) for c in cams]
            return prompt, prepare(labelled, self.settings)

        reply: PlanReply = self._run(call, PlannerError, build,
                                     lambda raw: parse_plan(raw, tasks, target, backend=self.name))
        reply.stats = call.stats()
        reply.calls = reply.stats.requests
        return reply


class VLMJudge(_VLMBackend):
    """Judges from the first and last views of each chosen camera; thinks (budget 4096) as in the paper.

    ``asynchronous``: it may run in the background while the robot starts the next attempt.
    """

    role = "judge"
    asynchronous = True

    def __init__(self, client: VLMClient, settings: VLMSettings = JUDGE_SETTINGS) -> None:
        super().__init__(client, settings)

    def judge(self, before: Observation, after: Observation, context: JudgeContext) -> Verdict:
        """A validated verdict for ``context.task``; :class:`EvaluatorError` (with ``stats``) if none."""
        call = _Call()

        def build() -> tuple[str, list[EncodedImage]]:
            cams_before = select(before.images, self.settings.cameras)
            cams_after = select(after.images, self.settings.cameras)
            if not cams_before or not cams_after:
                raise ValueError("need at least one image before and one after the attempt")
            labels = verdict_image_labels(cams_before, cams_after)
            arrays: list[NDArray[np.uint8]] = ([before.images[c] for c in cams_before]
                                               + [after.images[c] for c in cams_after])
            labelled = [(f"Image {i + 1}: {label}", a)
                        for i, (label, a) in enumerate(zip(labels, arrays, strict=True))]
            return evaluator_prompt(context.task, labels), prepare(labelled, self.settings)

        verdict: Verdict = self._run(call, EvaluatorError, build,
                                     lambda raw: parse_verdict(raw, backend=self.name))
        verdict.stats = call.stats()
        verdict.calls = verdict.stats.requests
        return verdict


def _split(name: str, defaults: VLMSettings, settings: VLMSettings | None, client: VLMClient | None,
           kw: dict[str, Any]) -> tuple[VLMClient, VLMSettings]:
    """The client (given, or built from the client keywords) and the settings (with any overrides)."""
    if name not in CLIENTS:
        raise ValueError(f"unknown VLM backend {name!r}; choose one of {', '.join(CLIENTS)}")
    overrides = {k: kw.pop(k) for k in list(kw) if k in FIELD_NAMES}
    base = settings or defaults
    chosen = base.with_changes(**overrides) if overrides else base
    if client is not None:
        if kw:
            raise VLMConfigError(f"client settings {sorted(kw)} given together with a ready client")
        return client, chosen
    cls = CLIENTS[name]
    accepted = set(inspect.signature(cls).parameters)
    unknown = sorted(set(kw) - accepted)
    if unknown:
        raise VLMConfigError(f"unknown setting(s) {', '.join(unknown)} for the {name} backend; VLM settings "
                             f"are {', '.join(sorted(FIELD_NAMES))}, client settings "
                             f"{', '.join(sorted(accepted))}")
    return cls(**kw), chosen


def make_planner(name: str, *, settings: VLMSettings | None = None, client: VLMClient | None = None,
                 **kw: Any) -> VLMPlanner:
    """``make_planner("gemini", model=..., timeout_s=10)``.

    Keywords that name a :class:`VLMSettings` field override ``settings`` (default
    :data:`PLANNER_SETTINGS`); the rest go to the client class (``model``, ``api_key``,
    ``base_url``, ...). Raises ``ValueError`` for an unknown backend and :class:`VLMConfigError`
    for a missing key or model or a bad setting, at start-up rather than mid-play.
    """
    c, s = _split(name, PLANNER_SETTINGS, settings, client, dict(kw))
    return VLMPlanner(c, s)


def make_judge(name: str, *, settings: VLMSettings | None = None, client: VLMClient | None = None,
               **kw: Any) -> VLMJudge:
    """Like :func:`make_planner`, for the judge (default :data:`JUDGE_SETTINGS`)."""
    c, s = _split(name, JUDGE_SETTINGS, settings, client, dict(kw))
    return VLMJudge(c, s)
