"""The task library: task name → instruction, demo set, and precondition/effect on the scene.

The scene is abstracted to where each role's object is: the fruit on the ``table``, ``shelf`` or in
the ``bowl``; the container on the ``table`` or ``shelf``. Preconditions and effects on that
abstract state let the symbolic planner search, and a config file lets users define their own.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from tether.errors import ConfigError
from tether.play.interfaces import TaskSpec
from tether.sim.tasks import TASKS

AbstractState = tuple[tuple[str, str], ...]  # sorted (role, location) pairs


def state_of(locations: dict[str, str]) -> AbstractState:
    return tuple(sorted(locations.items()))


def default_specs() -> list[TaskSpec]:
    """The six play tasks, with the preconditions the simulator's predicates use."""
    specs = []
    for t in TASKS.values():
        pre = {t.role: t.source}
        eff = {t.role: t.target}
        if t.role == "fruit" and t.target == "bowl":
            pre["container"] = "table"
        if t.role == "fruit" and t.source == "bowl":
            pre["container"] = "table"
        moves_container = t.role == "container"
        specs.append(TaskSpec(t.name, t.instruction, pre, eff, requires_empty_container=moves_container))
    return specs


@dataclass
class TaskLibrary:
    specs: dict[str, TaskSpec]
    demos: dict[str, list[str]]  # task -> demo sources ("path" or "path#episode"), informational

    @classmethod
    def default(cls) -> TaskLibrary:
        specs = {s.name: s for s in default_specs()}
        return cls(specs, {n: [] for n in specs})

    @classmethod
    def from_toml(cls, path: str | Path) -> TaskLibrary:
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"task library not found: {p}")
        try:
            data = tomllib.loads(p.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{p}: not valid TOML: {exc}") from exc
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

    def applicable(self, name: str, state: dict[str, str]) -> bool:
        spec = self.specs[name]
        if any(state.get(role) != loc for role, loc in spec.preconditions.items()):
            return False
        return not (spec.requires_empty_container and state.get("fruit") == "bowl")

    def apply(self, name: str, state: dict[str, str]) -> dict[str, str]:
        out = dict(state)
        out.update(self.specs[name].effects)
        return out

    def achieved(self, name: str, state: dict[str, str]) -> bool:
        """The target's effect already holds (a plan must undo it first)."""
        return all(state.get(role) == loc for role, loc in self.specs[name].effects.items())

    def available(self, state: dict[str, str]) -> list[str]:
        return [n for n in self.specs if self.applicable(n, state)]
