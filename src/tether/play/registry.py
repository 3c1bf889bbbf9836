"""Planners, judges and intervention detectors by name: one ``make_*`` each.

Factories receive a :class:`BuildContext` (the task library, the world, the world's truth handle
when it has one, the policy's matcher, and the user's options) and take what they need. Worlds
register their privileged components when they are loaded (``tether.sim`` registers the
``symbolic`` planner, the ``sim`` judge and the ``sim`` detector); VLM backends are imported
only when asked for.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Generic, TypeVar

from tether.correspondence.base import Matcher
from tether.errors import TetherError
from tether.interfaces import Judge, Planner
from tether.perception.estimator import SceneEstimator
from tether.play.interventions import InterventionDetector
from tether.tasks import TaskLibrary
from tether.world import World

T = TypeVar("T")


class UnknownComponentError(TetherError, ValueError):
    """No planner / judge / detector is registered under the requested name."""


@dataclass
class BuildContext:
    library: TaskLibrary
    world: World
    truth: Any | None = None  # the world's privileged handle (SimWorld.truth), when it has one
    matcher: Callable[[], Matcher] | None = None  # the policy's matcher, built on first use
    estimator: Callable[[], SceneEstimator] | None = None  # the scene-state estimator, when the cell has one
    options: dict[str, Any] = field(default_factory=dict)

    def require_truth(self, what: str) -> Any:
        if self.truth is None:
            raise TetherError(f"{what} reads the simulator's truth, which this world does not have")
        return self.truth


class Registry(Generic[T]):
    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._factories: dict[str, Callable[[BuildContext], T]] = {}
        self._privileged: set[str] = set()

    def register(self, name: str, factory: Callable[[BuildContext], T], *, privileged: bool = False,
                 overwrite: bool = False) -> None:
        """``privileged``: the component reads the world's truth (only then does its context hold it)."""
        if name in self._factories and not overwrite:
            raise ValueError(f"a {self.kind} named {name!r} is already registered (pass overwrite=True)")
        self._factories[name] = factory
        if privileged:
            self._privileged.add(name)
        else:
            self._privileged.discard(name)

    def names(self) -> tuple[str, ...]:
        return tuple(self._factories)

    def is_privileged(self, name: str) -> bool:
        return name in self._privileged

    def make(self, name: str, ctx: BuildContext) -> T:
        factory = self._factories.get(name)
        if factory is None:
            raise UnknownComponentError(
                f"unknown {self.kind} {name!r}; known: {', '.join(sorted(self._factories))} "
                "(simulator components register when tether.sim is imported)")
        if name not in self._privileged:
            ctx = replace(ctx, truth=None)  # a non-privileged component never receives the truth
        return factory(ctx)


PLANNERS: Registry[Planner] = Registry("planner")
JUDGES: Registry[Judge] = Registry("judge")
DETECTORS: Registry[InterventionDetector] = Registry("intervention detector")


def make_planner(name: str, ctx: BuildContext) -> Planner:
    return PLANNERS.make(name, ctx)


def make_judge(name: str, ctx: BuildContext) -> Judge:
    return JUDGES.make(name, ctx)


def make_detector(name: str, ctx: BuildContext) -> InterventionDetector:
    return DETECTORS.make(name, ctx)


def _correspondence(ctx: BuildContext) -> Judge:
    from tether.play.judges import CorrespondenceJudge

    if ctx.matcher is None:
        raise TetherError("the correspondence judge needs the policy's matcher")
    return CorrespondenceJudge(ctx.matcher(), **ctx.options)


def _vlm_planner(backend: str) -> Callable[[BuildContext], Planner]:
    def make(ctx: BuildContext) -> Planner:
        from tether.vlm import make_planner as vlm_planner

        return vlm_planner(backend, **ctx.options)

    return make


def _vlm_judge(backend: str) -> Callable[[BuildContext], Judge]:
    def make(ctx: BuildContext) -> Judge:
        from tether.vlm import make_judge as vlm_judge

        return vlm_judge(backend, **ctx.options)

    return make


JUDGES.register("correspondence", _correspondence)
for _backend in ("gemini", "openai"):
    PLANNERS.register(_backend, _vlm_planner(_backend))
    JUDGES.register(_backend, _vlm_judge(_backend))


class NoDetector:
    """No automatic intervention detection: a person watching the cell resets it when needed."""

    name = "none"
    privileged = False

    def detect(self, after, recent, progress):
        return None


DETECTORS.register("none", lambda ctx: NoDetector())
