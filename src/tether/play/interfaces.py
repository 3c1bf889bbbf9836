"""The small interfaces the play loop talks to: task specs, planners and evaluators.

Planners and evaluators may be VLMs (Gemini, any OpenAI-compatible server) or privileged
simulator stand-ins; the loop treats them alike and survives any of them failing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

Images = dict[str, NDArray[np.uint8]]  # camera name -> (H, W, 3) RGB


class PlannerError(Exception):
    """The planner could not produce a valid plan (bad reply, timeout, service error)."""


class EvaluatorError(Exception):
    """The evaluator could not produce a valid verdict."""


@dataclass(frozen=True)
class TaskSpec:
    """A task in the library: its instruction, and its precondition/effect on the scene state.

    ``preconditions`` and ``effects`` map an object role ("fruit", "container") to a location
    ("table", "shelf", "bowl"); ``requires_empty_container`` marks tasks that move the container.
    """

    name: str
    instruction: str
    preconditions: dict[str, str] = field(default_factory=dict)
    effects: dict[str, str] = field(default_factory=dict)
    requires_empty_container: bool = False


@dataclass
class PlanReply:
    """An ordered plan; the first task is executed (receding horizon), the last is the target."""

    tasks: list[str]
    scene_description: str = ""
    reasons: list[str] = field(default_factory=list)
    backend: str = ""
    privileged: bool = False  # True when the plan read the simulator's state
    raw: str = ""


@dataclass
class Verdict:
    success: bool
    reasoning: str = ""
    backend: str = ""
    privileged: bool = False
    raw: str = ""


@runtime_checkable
class Planner(Protocol):
    name: str

    def plan(self, images: Images, target: str, tasks: list[TaskSpec]) -> PlanReply:
        """A plan ending in ``target`` using only ``tasks``; raises :class:`PlannerError`."""
        ...


@runtime_checkable
class Evaluator(Protocol):
    name: str

    def evaluate(self, before: Images, after: Images, task: TaskSpec) -> Verdict:
        """Whether ``task`` was done between the two observations; raises :class:`EvaluatorError`."""
        ...
