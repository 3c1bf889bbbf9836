"""The interfaces the play loop's decision makers share: planners, judges, their replies, errors.

Planners and judges may be VLMs (Gemini, any OpenAI-compatible server), vision components that
estimate the scene from the calibrated views, or privileged simulator stand-ins; the loop treats
them alike, records which ran (``name``, ``privileged``) and survives any of them failing.
Both ``tether.play`` and ``tether.vlm`` import this module; neither imports the other's insides.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from tether.summary import DemoSummary
from tether.tasks import TaskSpec
from tether.world import Observation

Images = dict[str, NDArray[np.uint8]]  # camera name -> (H, W, 3) RGB


@dataclass(frozen=True)
class CallStats:
    """How one plan or verdict went over the network: requests, retries and why, what was sent.

    Set by backends that send requests (VLMs); ``None`` on replies of local planners and judges.
    ``failure`` is ``None`` when the call produced its reply, else why it did not ("timeout",
    "http 429", "malformed", ...); ``retry_reasons`` lists why each retry was needed, in order.
    """

    requests: int = 0  # requests sent, retries included
    retry_reasons: tuple[str, ...] = ()  # e.g. ("http 429", "timeout")
    failure: str | None = None
    images: int = 0  # images in each request
    image_bytes: int = 0  # their encoded size in each request
    bytes_sent: int = 0  # request payloads (base64 images + text) over all requests
    seconds: float = 0.0  # wall time of the call, waits between retries included

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready copy (for play logs and reports)."""
        return {"requests": self.requests, "retry_reasons": list(self.retry_reasons), "failure": self.failure,
                "images": self.images, "image_bytes": self.image_bytes, "bytes_sent": self.bytes_sent,
                "seconds": round(self.seconds, 3)}


def _retries(stats: CallStats | None) -> tuple[str, ...]:
    return stats.retry_reasons if stats is not None else ()


class _CallError(Exception):
    """An error that says how the call went (``stats``) and keeps the reply it rejected (``raw``)."""

    def __init__(self, message: str, stats: CallStats | None = None, raw: str | None = None) -> None:
        super().__init__(message)
        self.stats = stats
        self.raw = raw  # the reply text, verbatim, when one came back

    @property
    def calls(self) -> int:
        """Requests the failed call sent (0 when it failed before sending any)."""
        return self.stats.requests if self.stats is not None else 0

    @property
    def retries(self) -> tuple[str, ...]:
        """Why each retry was needed (``stats.retry_reasons``)."""
        return _retries(self.stats)


class PlannerError(_CallError):
    """The planner could not produce a valid plan (bad reply, timeout, service error)."""


class EvaluatorError(_CallError):
    """The judge could not produce a valid verdict."""


@dataclass
class PlanReply:
    """An ordered plan; the first task is executed (receding horizon), the last is the target."""

    tasks: list[str]
    scene_description: str = ""
    reasons: list[str] = field(default_factory=list)
    backend: str = ""
    privileged: bool = False  # True when the plan read the simulator's state
    raw: str = ""
    calls: int = 1  # requests it took (retries included)
    stats: CallStats | None = None  # how the request(s) went, for backends that send any

    @property
    def retries(self) -> tuple[str, ...]:
        """Why each retry was needed (``stats.retry_reasons``; empty for local backends)."""
        return _retries(self.stats)


@dataclass
class Verdict:
    success: bool
    reasoning: str = ""
    backend: str = ""
    privileged: bool = False
    raw: str = ""
    calls: int = 1  # requests it took (retries included)
    stats: CallStats | None = None  # how the request(s) went, for backends that send any

    @property
    def retries(self) -> tuple[str, ...]:
        """Why each retry was needed (``stats.retry_reasons``; empty for local backends)."""
        return _retries(self.stats)


@dataclass(frozen=True)
class JudgeContext:
    """What a judge may know about the attempt besides the two observations."""

    task: TaskSpec
    source: DemoSummary | None = None  # the demo the plan was warped from
    targets: NDArray[np.float64] | None = None  # (T, 3) the plan's warped waypoints


@runtime_checkable
class Planner(Protocol):
    name: str
    privileged: bool

    def plan(self, observation: Observation, target: str, tasks: list[TaskSpec]) -> PlanReply:
        """A plan ending in ``target`` using only ``tasks``; raises :class:`PlannerError`."""
        ...


@runtime_checkable
class Judge(Protocol):
    """Decides whether an attempt did its task.

    ``asynchronous`` judges (a VLM over the network) may run in the background while the robot
    starts the next attempt; the others are called right after the rollout, before anything moves.
    """

    name: str
    privileged: bool
    asynchronous: bool

    def judge(self, before: Observation, after: Observation, context: JudgeContext) -> Verdict:
        """Whether ``context.task`` was done between the two observations; raises :class:`EvaluatorError`."""
        ...
