"""Turning VLM replies into :class:`PlanReply` and :class:`Verdict`, or a clear error.

Models wrap JSON in markdown fences, add prose around it, pick letters in lower case, or invent
actions. Everything is checked here (JSON Schema for shape, then the plan's meaning against the
offered tasks), because a wrong plan or verdict silently corrupts the play data; the play loop
catches :class:`PlannerError` / :class:`EvaluatorError` and falls back.

Errors quote a rejected reply whole, as a Python string literal: nothing is cut off (a cut can
leave half a tag such as ``[/INST``), control characters cannot reach a terminal, and the exact
text stays on the error's ``raw``. The text is plain, never markup: print it verbatim.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from typing import Any

import jsonschema

from tether.interfaces import EvaluatorError, PlannerError, PlanReply, Verdict
from tether.tasks import TaskSpec
from tether.vlm.prompts import letters

MAX_PLAN_LENGTH = 12
_MAX_OBJECT_STARTS = 64  # bounded search for an embedded object in long prose

PLAN_SCHEMA: dict[str, Any] = {
    "type": "object",
    "required": ["actions"],
    "properties": {
        "scene_description": {"type": "string"},
        "actions": {
            "type": "array",
            "minItems": 1,
            "maxItems": MAX_PLAN_LENGTH,
            "items": {
                "type": "object",
                "anyOf": [{"required": ["letter"]}, {"required": ["action"]}],
                "properties": {
                    "action": {"type": "string"},
                    "letter": {"type": "string"},
                    "reason": {"type": "string"},
                },
            },
        },
    },
}

VERDICT_SCHEMA: dict[str, Any] = {
    "type": "object",
    "required": ["reasoning", "completed"],
    "properties": {"reasoning": {"type": "string"}, "completed": {"type": "boolean"}},
}

# Other spellings models use for the same fields (the paper's own keys among them).
_PLAN_ALIASES = {"description": "scene_description", "plan": "actions"}
_ACTION_ALIASES = {"action_letter": "letter", "reasoning": "reason", "task": "action"}

_FENCE = re.compile(r"```[ \t]*(?:json|JSON)?[ \t]*\r?\n?(.*?)```", re.DOTALL)


class ReplyError(ValueError):
    """A reply failed a check; converted to PlannerError / EvaluatorError by the public parsers."""


def quote(text: str) -> str:
    """``text`` whole, as a one-line string literal that is safe to print anywhere."""
    return repr(text)


def extract_json(raw: str) -> Any:
    """The JSON value in ``raw``: the whole text, else a fenced block, else the first embedded object."""
    text = raw.strip()
    if not text:
        raise ReplyError("reply is empty")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        first_error = exc
    for block in _FENCE.findall(text):
        try:
            return json.loads(block.strip())
        except json.JSONDecodeError:
            continue
    decoder = json.JSONDecoder()
    starts = [m.start() for m in re.finditer(r"\{", text)][:_MAX_OBJECT_STARTS]
    for start in starts:
        try:
            value, _ = decoder.raw_decode(text, start)
        except json.JSONDecodeError:
            continue
        if isinstance(value, dict):
            return value
    raise ReplyError(f"reply is not valid JSON ({first_error.msg}); the reply was {quote(raw)}")


def _validate(value: Any, schema: dict[str, Any], what: str) -> None:
    if not isinstance(value, dict):
        raise ReplyError(f"{what} must be a JSON object, got {type(value).__name__}")
    error = jsonschema.exceptions.best_match(jsonschema.Draft202012Validator(schema).iter_errors(value))
    if error is not None:
        where = "/".join(str(p) for p in error.absolute_path) or "top level"
        raise ReplyError(f"{what} does not match the schema at {where}: {error.message}")


def _rename(obj: dict[str, Any], aliases: dict[str, str]) -> dict[str, Any]:
    out = dict(obj)
    for alias, key in aliases.items():
        if alias in out and key not in out:
            out[key] = out.pop(alias)
    return out


def _norm(text: str) -> str:
    return " ".join(re.sub(r"[^a-z0-9]+", " ", text.lower()).split())


def _resolve(step: dict[str, Any], index: int, tasks: Sequence[TaskSpec], lettered: dict[str, str]) -> str:
    """The task a plan step names: by its letter (which must be offered), else by its text."""
    by_text = {_norm(t.instruction): t.name for t in tasks} | {_norm(t.name): t.name for t in tasks}
    letter_raw = step.get("letter")
    text_raw = step.get("action")
    from_text = by_text.get(_norm(text_raw)) if text_raw is not None else None
    if letter_raw is None:
        if from_text is None:
            raise ReplyError(f"action {index + 1}: {text_raw!r} is not one of the offered actions")
        return from_text
    single = re.match(r"\W*([A-Za-z])(?![A-Za-z])", letter_raw)
    from_letter = lettered.get(single.group(1).upper()) if single else by_text.get(_norm(letter_raw))
    if from_letter is None:
        raise ReplyError(f"action {index + 1}: unknown letter {letter_raw!r}; offered {', '.join(lettered)}")
    if from_text is not None and from_text != from_letter:
        raise ReplyError(
            f"action {index + 1}: letter {letter_raw!r} is {from_letter!r} but its text names {from_text!r}"
        )
    return from_letter


def plan_from_reply(raw: str, tasks: Sequence[TaskSpec], target: str) -> PlanReply:
    """Check a planner reply against the offered ``tasks`` and ``target``; :class:`ReplyError` if bad."""
    value = extract_json(raw)
    if isinstance(value, dict):
        value = _rename(value, _PLAN_ALIASES)
        if isinstance(value.get("actions"), list):
            value["actions"] = [_rename(s, _ACTION_ALIASES) if isinstance(s, dict) else s
                                for s in value["actions"]]
    _validate(value, PLAN_SCHEMA, "plan")
    lettered = letters(tasks)
    steps = value["actions"]
    names = [_resolve(step, i, tasks, lettered) for i, step in enumerate(steps)]
    if names[-1] != target:
        raise ReplyError(f"the plan's last action is {names[-1]!r}, not the target {target!r}")
    return PlanReply(
        tasks=names,
        scene_description=value.get("scene_description", ""),
        reasons=[step.get("reason", "") for step in steps],
        raw=raw,
    )


def verdict_from_reply(raw: str) -> Verdict:
    """Check an evaluator reply; :class:`ReplyError` if bad. ``completed`` must be a real boolean."""
    value = extract_json(raw)
    _validate(value, VERDICT_SCHEMA, "verdict")
    return Verdict(success=value["completed"], reasoning=value["reasoning"], raw=raw)


def parse_plan(raw: str, tasks: Sequence[TaskSpec], target: str, backend: str = "") -> PlanReply:
    """Public parser: a valid :class:`PlanReply`, or :class:`PlannerError` naming the problem."""
    try:
        reply = plan_from_reply(raw, tasks, target)
    except ReplyError as exc:
        raise PlannerError(str(exc), raw=raw) from exc
    reply.backend = backend
    return reply


def parse_verdict(raw: str, backend: str = "") -> Verdict:
    """Public parser: a valid :class:`Verdict`, or :class:`EvaluatorError` naming the problem."""
    try:
        verdict = verdict_from_reply(raw)
    except ReplyError as exc:
        raise EvaluatorError(str(exc), raw=raw) from exc
    verdict.backend = backend
    return verdict
