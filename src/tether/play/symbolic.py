"""The offline planner: breadth-first search over task preconditions and effects.

It reads the abstract scene state from the simulator, so it is privileged; every plan it makes
is labelled so in reports.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

from tether.play.interfaces import Images, PlannerError, PlanReply, TaskSpec
from tether.play.library import TaskLibrary, state_of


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


class SymbolicPlanner:
    """Plans from privileged simulator state (the locations of the fruit and container)."""

    name = "symbolic"

    def __init__(self, library: TaskLibrary, read_state: Callable[[], dict[str, str]]) -> None:
        self.library = library
        self.read_state = read_state

    def plan(self, images: Images, target: str, tasks: list[TaskSpec]) -> PlanReply:
        state = self.read_state()
        steps = bfs_plan(self.library, state, target)
        reasons = [f"{s} is applicable and leads towards {target}" for s in steps]
        desc = ", ".join(f"{role} on {loc}" if loc != "bowl" else f"{role} in the bowl"
                         for role, loc in sorted(state.items()))
        return PlanReply(steps, f"(privileged sim state) {desc}", reasons, self.name, privileged=True)
