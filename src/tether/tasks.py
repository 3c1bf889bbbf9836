"""Tasks as the method sees them: an instruction, and a precondition/effect on an abstract scene.

The scene is abstracted to where each role's object is: the fruit on the ``table``, the
``shelf`` or in the container (location ``bowl``); the container on the ``table`` or the
``shelf``. Preconditions and effects on that abstract state let planners search, let judges and
the drop-off check know what a task should leave behind, and let users define their own task
library in TOML. A world decides how these words map onto its objects (the simulator's
predicates, a person at a real cell).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from tether.config_fields import read_toml
from tether.errors import ConfigError

AbstractState = tuple[tuple[str, str], ...]  # sorted (role, location) pairs
ROLES = ("fruit", "container")
IN_CONTAINER = "bowl"  # the fruit's location when it lies in the container
SURFACES = ("table", "shelf")


def state_of(locations: dict[str, str]) -> AbstractState:
    return tuple(sorted(locations.items()))


@dataclass(frozen=True)
class TaskSpec:
    """A task: its instruction, and its precondition/effect on the abstract scene state.

    ``preconditions`` and ``effects`` map an object role ("fruit", "container") to a location
    ("table", "shelf", "bowl"); ``requires_empty_container`` marks tasks that move the container.
    """

    name: str
    instruction: str
    preconditions: dict[str, str] = field(default_factory=dict)
    effects: dict[str, str] = field(default_factory=dict)
    requires_empty_container: bool = False

    @property
    def role(self) -> str | None:
        """The role whose object the task moves (the one its effect names), if exactly one."""
        return next(iter(self.effects)) if len(self.effects) == 1 else None

    @property
    def source(self) -> str | None:
        role = self.role
        return self.preconditions.get(role) if role else None

    @property
    def target(self) -> str | None:
        role = self.role
        return self.effects.get(role) if role else None

    @property
    def places_on_surface(self) -> bool:
        """The task ends by setting its object on a fixed surface (table, shelf), not into a container."""
        return self.target in SURFACES


def _play_task(obj: str, role: str, source: str, target: str, where: str) -> TaskSpec:
    pre = {role: source}
    if role == "fruit" and IN_CONTAINER in (source, target):
        pre["container"] = "table"
    return TaskSpec(f"{obj}-{source}-{target}",
                    f"pick up the {obj} from the {source} and place it {where}",
                    pre, {role: target}, requires_empty_container=role == "container")


# The paper's six play tasks; the simulator implements their predicates (``tether.sim.tasks``).
PLAY_TASKS: tuple[TaskSpec, ...] = (
    _play_task("pineapple", "fruit", "table", "shelf", "on the shelf"),
    _play_task("pineapple", "fruit", "shelf", "table", "on the table"),
    _play_task("pineapple", "fruit", "table", "bowl", "in the bowl"),
    _play_task("pineapple", "fruit", "bowl", "table", "on the table"),
    _play_task("bowl", "container", "table", "shelf", "on the shelf"),
    _play_task("bowl", "container", "shelf", "table", "on the table"),
)
PLAY_TASK_NAMES: tuple[str, ...] = tuple(t.name for t in PLAY_TASKS)


@dataclass
class TaskLibrary:
    specs: dict[str, TaskSpec]
    demos: dict[str, list[str]]  # task -> demo sources ("path" or "path#episode"), informational

    @classmethod
    def of(cls, specs: Iterable[TaskSpec]) -> TaskLibrary:
        d = {s.name: s for s in specs}
        return cls(d, {n: [] for n in d})

    @classmethod
    def default(cls) -> TaskLibrary:
        return cls.of(PLAY_TASKS)

    @classmethod
    def from_toml(cls, path: str | Path) -> TaskLibrary:
        p = Path(path)
        data = read_toml(p, "task library")
        tasks = data.get("tasks")
        if not isinstance(tasks, dict) or not tasks:
            raise ConfigError(f"{p}: [tasks] must define at least one task")
        specs, demos = {}, {}
        for name, d in tasks.items():
            where = f"tasks.{name}"
            if not isinstance(d, dict):
                raise ConfigError(f"{where}: must be a table")
            for key in ("instruction", "preconditions", "effects"):
                if key not in d:
                    raise ConfigError(f"{where}.{key}: missing required field")
            for key in ("preconditions", "effects"):
                if not isinstance(d[key], dict) or not all(isinstance(v, str) for v in d[key].values()):
                    raise ConfigError(f"{where}.{key}: must map roles to locations")
            specs[name] = TaskSpec(name, str(d["instruction"]), dict(d["preconditions"]), dict(d["effects"]),
                                   bool(d.get("requires_empty_container", False)))
            demos[name] = [str(x) for x in d.get("demos", [])]
        return cls(specs, demos)

    @property
    def names(self) -> list[str]:
        return list(self.specs)

    def get(self, name: str) -> TaskSpec:
        if name not in self.specs:
            raise ConfigError(f"unknown task {name!r}; the library has {', '.join(self.specs)}")
        return self.specs[name]

    def applicable(self, name: str, state: dict[str, str]) -> bool:
        spec = self.specs[name]
        if any(state.get(role) != loc for role, loc in spec.preconditions.items()):
            return False
        return not (spec.requires_empty_container and state.get("fruit") == IN_CONTAINER)

    def apply(self, name: str, state: dict[str, str]) -> dict[str, str]:
        out = dict(state)
        out.update(self.specs[name].effects)
        return out

    def achieved(self, name: str, state: dict[str, str]) -> bool:
        """The target's effect already holds (a plan must undo it first)."""
        return all(state.get(role) == loc for role, loc in self.specs[name].effects.items())

    def available(self, state: dict[str, str]) -> list[str]:
        return [n for n in self.specs if self.applicable(n, state)]


def default_specs() -> list[TaskSpec]:
    return list(PLAY_TASKS)
