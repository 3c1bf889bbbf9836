"""Teleoperation in the simulated world: what the simulator adds to an operator's episode.

The operator marks success; :class:`SimEpisodeNotes` also records the simulator's own verdict
(``sim_success``, privileged and labelled so) and the scene record every sim rollout carries
(variant, scene fingerprint, roles, object poses before and after), so a teleoperated demo is as
usable by privileged scorers as a scripted one. :func:`reset_for` is the person's reset between
episodes: a fresh random layout from which the task can run, arm at home.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from tether.sim.truth import SimTruth
from tether.world import Observation


class SimEpisodeNotes:
    """Teleop episode notes from the simulator's truth (satisfies ``tether.robot.teleop.EpisodeNotes``)."""

    privileged = True

    def __init__(self, truth: SimTruth, task: str) -> None:
        self.truth = truth
        self.task = task
        self._start: str | None = None
        self._initial: dict[str, Any] = {}

    def start(self, observation: Observation) -> None:
        self._start = self.truth.snapshot()  # kept apart from the last 256 observations
        self._initial = self.truth.object_state()

    def finish(self, observation: Observation) -> dict[str, Any]:
        if self._start is None:
            raise RuntimeError("SimEpisodeNotes.finish before start")
        w = self.truth.world
        o = self.truth.evaluate(self.task, self._start)
        return {
            "variant": w.variant,
            "scene": w.config.fingerprint(),
            "roles": {"fruit": w.fruit, "container": w.container},
            "initial_objects": self._initial,
            "final_objects": self.truth.object_state(),
            "sim_success": bool(o.success),
            "sim_reason": f"(privileged sim state) {o.reason}",
        }


def reset_for(truth: SimTruth, task: str, seed: int = 0) -> Callable[[int], None]:
    """The reset between episodes k and k+1: a new layout for ``task`` (seeded by k)."""

    def reset(k: int) -> None:
        truth.reset_scene(np.random.default_rng([seed, k + 1]), task)

    return reset
