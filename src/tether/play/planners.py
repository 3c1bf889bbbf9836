"""Planning over the task library: breadth-first search on preconditions and effects.

The search is the same whatever says where things are; what differs is the input. The
simulator's ``symbolic`` planner reads the true scene (privileged); a vision planner reads a
state estimated from the calibrated views. A VLM planner (``tether.vlm``) looks at the images.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

from tether.interfaces import PlannerError, PlanReply
from tether.tasks import TaskLibrary, TaskSpec, state_of
from tether.world import Observation

StateReader = Callable[[Observation], dict[str, str]]  # observation -> role -> location


def bfs_plan(library: TaskLibrary, state: dict[str, str], target: str, max_depth: int = 6) -> list[str]:
    """Shortest task sequence from ``state`` whose last step is ``target``.

    If the target's effect already holds, the plan first changes the scene so that the target
    can run again (the search then has to pass through a state where it is applicable).
    """
    if target not in library.specs:
        raise PlannerError(f"target {target!r} is not in the task library")
    start = dict(state)
    queue: deque[tuple[dict[str, str], list[str]]] = deque([(start, [])])
    seen = {state_of(start)}
    while queue:
        s, path = queue.popleft()
        if library.applicable(target, s):
            return [*path, target]
        if len(path) >= max_depth:
            continue
        for name in library.available(s):
            nxt = library.apply(name, s)
            key = state_of(nxt)
            if key not in seen:
                seen.add(key)
                queue.append((nxt, [*path, name]))
    raise PlannerError(f"no plan reaches {target!r} from {state}")


def describe(state: dict[str, str]) -> str:
    return ", ".join(f"{role} on {loc}" if loc != "bowl" else f"{role} in the bowl"
                     for role, loc in sorted(state.items()))


class SearchPlanner:
    """Plans by search from the abstract state ``read_state`` gives for an observation."""

    def __init__(self, library: TaskLibrary, read_state: StateReader, *, name: str, privileged: bool) -> None:
        self.library = library
        self.read_state = read_state
        self.name = name
        self.privileged = privileged

    def plan(self, observation: Observation, target: str, tasks: list[TaskSpec]) -> PlanReply:
        state = self.read_state(observation)
        steps = bfs_plan(self.library, state, target)
        reasons = [f"{s} is applicable and leads towards {target}" for s in steps]
        tag = "(privileged sim state) " if self.privileged else ""
        return PlanReply(steps, f"{tag}{describe(state)}", reasons, self.name, privileged=self.privileged)
