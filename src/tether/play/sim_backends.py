"""Simulator stand-ins for the play loop's planner inputs and evaluator (privileged, offline)."""

from __future__ import annotations

from tether.play.interfaces import Images, TaskSpec, Verdict
from tether.sim import tasks as sim_tasks
from tether.sim.world import ObjectPose, SimWorld


def role_locations(world: SimWorld) -> dict[str, str]:
    """Where the fruit and the container are, in the task library's vocabulary."""
    return {"fruit": sim_tasks.location(world, world.fruit),
            "container": sim_tasks.location(world, world.container)}


class SimEvaluator:
    """Success from the simulator's predicates. ``begin`` snapshots the scene before an attempt."""

    name = "sim"

    def __init__(self, world: SimWorld) -> None:
        self.world = world
        self._start: dict[str, ObjectPose] | None = None

    def begin(self) -> None:
        self._start = self.world.object_poses()

    def evaluate(self, before: Images, after: Images, task: TaskSpec) -> Verdict:
        if self._start is None:
            raise RuntimeError("SimEvaluator.begin() must be called before the attempt")
        ok, reason = sim_tasks.evaluate(self.world, task.name, self._start)
        return Verdict(ok, f"(privileged sim state) {reason}", self.name, privileged=True)
