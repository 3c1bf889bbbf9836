"""VLM-backed :class:`Planner` and :class:`Evaluator` for the play loop.

They build the prompt, shrink and label the camera images, ask the client, and parse the reply.
Every failure (service, timeout, bad reply, bad input) leaves as :class:`PlannerError` or
:class:`EvaluatorError`, which the play loop catches to fall back: a flaky VLM must never end
hours of unattended play.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from tether.interfaces import (
    EvaluatorError,
    Images,
    PlannerError,
    PlanReply,
    Verdict,
)
from tether.tasks import TaskSpec
from tether.vlm.clients import GeminiClient, LabelledImages, OpenAIClient, VLMClient, VLMError
from tether.vlm.images import DEFAULT_MAX_SIDE, downscale, select
from tether.vlm.parsing import parse_plan, parse_verdict
from tether.vlm.prompts import camera_label, evaluator_prompt, planner_prompt, verdict_image_labels

CLIENTS: dict[str, type[GeminiClient] | type[OpenAIClient]] = {"gemini": GeminiClient, "openai": OpenAIClient}
_BACKEND_KEYS = frozenset({"thinking_budget", "timeout_s", "max_side", "cameras"})


class _VLMBackend:
    """What planner and evaluator share: the client, its request settings, the last prompt."""

    privileged = False

    def __init__(
        self,
        client: VLMClient,
        *,
        thinking_budget: int | None,
        timeout_s: float,
        max_side: int | None = DEFAULT_MAX_SIDE,
        cameras: Sequence[str] | None = None,
    ) -> None:
        self.client = client
        self.name = client.name
        self.thinking_budget = thinking_budget
        self.timeout_s = timeout_s
        self.max_side = max_side
        self.cameras = None if cameras is None else tuple(cameras)
        self.last_prompt = ""


class VLMPlanner(_VLMBackend):
    """Plans with a VLM. Thinking is off by default (budget 0), as in the paper: planning is easy."""

    def __init__(self, client: VLMClient, *, thinking_budget: int | None = 0, timeout_s: float = 60.0,
                 **kw: Any) -> None:
        super().__init__(client, thinking_budget=thinking_budget, timeout_s=timeout_s, **kw)

    def plan(self, images: Images, target: str, tasks: list[TaskSpec]) -> PlanReply:
        """A validated plan ending in ``target``; :class:`PlannerError` on any failure."""
        try:
            cams = select(images, self.cameras)
            if not cams:
                raise PlannerError("no camera images to plan from")
            prompt = planner_prompt(target, tasks, cams)
            labelled: LabelledImages = [
                (f"Current scene - {camera_label(c)}:", downscale(images[c], self.max_side)) for c in cams
            ]
            self.last_prompt = prompt
            raw = self.client.generate(prompt, labelled, thinking_budget=self.thinking_budget,
                                       timeout_s=self.timeout_s)
            return parse_plan(raw, tasks, target, backend=self.name)
        except PlannerError as exc:
            raise PlannerError(f"{self.name} planner: {exc}") from exc
        except VLMError as exc:
            raise PlannerError(f"{self.name} planner: {exc}") from exc
        except Exception as exc:  # anything else must not end the play loop either
            raise PlannerError(f"{self.name} planner failed: {type(exc).__name__}: {exc}") from exc


class VLMEvaluator(_VLMBackend):
    """Judges success from first and last frames of every camera; thinks (budget 4096) as in the paper."""

    def __init__(self, client: VLMClient, *, thinking_budget: int | None = 4096, timeout_s: float = 120.0,
                 **kw: Any) -> None:
        super().__init__(client, thinking_budget=thinking_budget, timeout_s=timeout_s, **kw)

    def evaluate(self, before: Images, after: Images, task: TaskSpec) -> Verdict:
        """A validated verdict for ``task``; :class:`EvaluatorError` on any failure."""
        try:
            cams_before = select(before, self.cameras)
            cams_after = select(after, self.cameras)
            if not cams_before or not cams_after:
                raise EvaluatorError("need at least one image before and one after the attempt")
            labels = verdict_image_labels(cams_before, cams_after)
            arrays = [before[c] for c in cams_before] + [after[c] for c in cams_after]
            labelled: LabelledImages = [
                (f"Image {i + 1}: {label}", downscale(a, self.max_side))
                for i, (label, a) in enumerate(zip(labels, arrays, strict=True))
            ]
            prompt = evaluator_prompt(task, labels)
            self.last_prompt = prompt
            raw = self.client.generate(prompt, labelled, thinking_budget=self.thinking_budget,
                                       timeout_s=self.timeout_s)
            return parse_verdict(raw, backend=self.name)
        except EvaluatorError as exc:
            raise EvaluatorError(f"{self.name} evaluator: {exc}") from exc
        except VLMError as exc:
            raise EvaluatorError(f"{self.name} evaluator: {exc}") from exc
        except Exception as exc:  # anything else must not end the play loop either
            raise EvaluatorError(f"{self.name} evaluator failed: {type(exc).__name__}: {exc}") from exc


def _split(name: str, kw: dict[str, Any]) -> tuple[VLMClient, dict[str, Any]]:
    """The client (given as ``client=`` or built from the remaining keywords) and the backend keywords."""
    if name not in CLIENTS:
        raise ValueError(f"unknown VLM backend {name!r}; choose one of {', '.join(CLIENTS)}")
    backend_kw = {k: kw.pop(k) for k in list(kw) if k in _BACKEND_KEYS}
    client = kw.pop("client", None)
    if client is not None:
        if kw:
            raise ValueError(f"client settings {sorted(kw)} given together with a ready client")
        return client, backend_kw
    return CLIENTS[name](**kw), backend_kw


def make_planner(name: str, **kw: Any) -> VLMPlanner:
    """``make_planner("gemini", model=..., thinking_budget=0)``; client keywords go to the client class.

    Raises ``ValueError`` for an unknown name and :class:`VLMConfigError` for a missing key or model,
    at start-up rather than mid-play.
    """
    client, backend_kw = _split(name, dict(kw))
    return VLMPlanner(client, **backend_kw)


def make_evaluator(name: str, **kw: Any) -> VLMEvaluator:
    """Like :func:`make_planner`, for the success evaluator."""
    client, backend_kw = _split(name, dict(kw))
    return VLMEvaluator(client, **backend_kw)
