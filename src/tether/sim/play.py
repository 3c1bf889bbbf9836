"""The simulator's privileged play components, and what a person does at a real cell.

* ``symbolic`` planner: the task library searched from the true scene state;
* ``sim`` judge: the task's predicate;
* ``sim`` intervention detector: the true causes that need a person, plus "no task can run" and
  "no progress";
* :class:`SimReset`: the reset a person would do (a fresh random scene from which a task of the
  library can run).

All of them read ``SimWorld.truth`` and say so (``privileged = True``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tether.errors import TetherError
from tether.interfaces import JudgeContext, Verdict
from tether.play.config import PlayConfig
from tether.play.interventions import no_progress
from tether.play.loop import PlayLoop
from tether.play.parallel import WorldParts
from tether.play.planners import SearchPlanner
from tether.play.record import AttemptRecord
from tether.play.registry import DETECTORS, JUDGES, PLANNERS, BuildContext
from tether.sim.config import SceneConfig
from tether.sim.truth import SimTruth
from tether.tasks import TaskLibrary
from tether.world import Observation

if TYPE_CHECKING:
    from tether.play.parallel import ParallelPlayLoop
    from tether.sim.workers import SimWorkers


class SimJudge:
    """Success from the simulator's predicates, relative to the scene at ``before``."""

    name = "sim"
    privileged = True
    asynchronous = False  # it reads the world as it is right after the rollout

    def __init__(self, truth: SimTruth) -> None:
        self.truth = truth

    def judge(self, before: Observation, after: Observation, context: JudgeContext) -> Verdict:
        o = self.truth.evaluate(context.task.name, before.frame_id)
        return Verdict(o.success, f"(privileged sim state) {o.reason}", self.name, privileged=True)


class SimInterventionDetector:
    """The true causes (``SimTruth.needs_intervention``), no applicable task, or no progress."""

    name = "sim"
    privileged = True

    def __init__(self, truth: SimTruth, library: TaskLibrary) -> None:
        self.truth = truth
        self.library = library

    def detect(self, after: Observation, recent: Sequence[AttemptRecord], progress: bool) -> str | None:
        cause = self.truth.needs_intervention()
        if cause is None and not self.library.available(self.truth.role_locations()):
            cause = "no task of the library can run from this scene"
        if cause is None and self.stuck(recent, progress):
            cause = "no progress in 8 attempts"
        return cause

    def stuck(self, recent: Sequence[AttemptRecord], progress: bool) -> bool:
        window = list(recent[-7:])
        positions = [None if r.truth is None or r.truth.scene is None else
                     {n: np.asarray(p["position"], float) for n, p in r.truth.scene.items()} for r in window]
        now = {n: np.asarray(p["position"], float) for n, p in self.truth.object_state().items()}
        succeeded = [r.success or bool(r.truth and r.truth.success) for r in window]
        resets = [r.intervention is not None for r in window]
        return no_progress([*positions, now], [*succeeded, progress], [*resets, False])


class SimReset:
    """A fresh random scene from which at least one task of the library can run."""

    def __init__(self, truth: SimTruth, library: TaskLibrary, tries: int = 50) -> None:
        self.truth = truth
        self.library = library
        self.tries = tries

    def __call__(self, rng: np.random.Generator, cause: str) -> None:
        for _ in range(self.tries):
            self.truth.reset_scene(rng)
            if self.library.available(self.truth.role_locations()):
                return
        raise TetherError("no scene layout lets any task of the library run; check its preconditions")


def world_info(truth: SimTruth) -> dict[str, str]:
    """What identifies the simulated world in a run's saved settings."""
    w = truth.world
    return {"kind": "sim", "scene": w.config.fingerprint(), "variant": w.variant,
            "config": str(w.config.source)}


def _symbolic(ctx: BuildContext) -> SearchPlanner:
    truth: SimTruth = ctx.require_truth("the symbolic planner")
    return SearchPlanner(ctx.library, lambda _obs: truth.role_locations(), name="symbolic", privileged=True)


PLANNERS.register("symbolic", _symbolic, privileged=True)
JUDGES.register("sim", lambda ctx: SimJudge(ctx.require_truth("the sim judge")), privileged=True)
DETECTORS.register("sim", lambda ctx: SimInterventionDetector(ctx.require_truth("the sim detector"),
                                                              ctx.library), privileged=True)


def record_play_demos(config: PlayConfig, scene: SceneConfig, log: Callable[[str], None],
                      workers: SimWorkers | None = None) -> Path:
    """Demos of every library task for play: ``config.demos`` checked, or scripted ones recorded
    under ``<out>/demos`` (topped up to ``demos_per_task``; on ``workers`` when given)."""
    from tether.sim.demos import ensure_demos, ensure_demos_of, scene_mismatch, successful_demos

    library = TaskLibrary.from_toml(config.library) if config.library else TaskLibrary.default()
    if config.demos is not None:
        if (why := scene_mismatch(config.demos, scene)) is not None:
            log(f"warning: {why}; their warped plans may miss")
        return Path(config.demos)
    root = Path(config.out) / "demos"
    seeds = [(task, config.seed * 1000 + i * 100) for i, task in enumerate(library.names)]
    missing = [task for task, _ in seeds if successful_demos(root, task) < config.demos_per_task]
    if workers is not None and missing:
        log(f"recording demos of {', '.join(missing)} on {len(workers)} workers")
        ensure_demos_of(seeds, config.demos_per_task, root, workers=workers, config=scene)
        return root
    for task, seed in seeds:
        if task in missing:
            log(f"recording demos of {task}")
        ensure_demos(task, config.demos_per_task, seed, root, config=scene)
    return root


@dataclass(frozen=True)
class SimPlayWorlds:
    """Builds simulated play world ``i`` with its reset, truth and cell set-up (sent to each Ray
    worker); world ``i``'s camera noise is seeded ``i``, world 0's as the sequential loop's."""

    scene: SceneConfig
    variant: str | None = None
    library: Path | None = None

    def __call__(self, world_id: int = 0) -> WorldParts:
        from tether.sim.perception import cell_setup
        from tether.sim.world import SimWorld

        world = SimWorld(self.scene, variant=self.variant, noise_seed=world_id)
        library = TaskLibrary.from_toml(self.library) if self.library else TaskLibrary.default()
        return WorldParts(world, SimReset(world.truth, library), world.truth, world_info(world.truth),
                          SimInterventionDetector(world.truth, library), cell_setup(world))


def sim_play_loop(config: PlayConfig, scene: SceneConfig | None = None, *, variant: str | None = None,
                  allow_changed: bool = False, on_attempt: Callable[..., None] | None = None,
                  log: Callable[[str], None] | None = None, workers: int = 1,
                  address: str | None = None) -> PlayLoop | ParallelPlayLoop:
    """Play in the simulated world: the world, its demos, the person's reset, the truth as scorer.

    With ``workers`` > 1 (or a Ray ``address``), that many worlds play on Ray workers into the
    one dataset (:class:`~tether.play.parallel.ParallelPlayLoop`); missing demos are recorded on
    them too.
    """
    from tether.sim.config import load_config
    from tether.sim.world import SimWorld

    scene = scene or load_config()
    say = log or (lambda _m: None)
    if workers > 1 or address is not None:
        from tether.play.parallel import ParallelPlayLoop
        from tether.sim.workers import SimWorkers

        if config.demos is None:
            with SimWorkers(workers, address) as pool:
                demos = record_play_demos(config, scene, say, pool)
        else:
            demos = record_play_demos(config, scene, say)
        config = replace(config, demos=demos)
        return ParallelPlayLoop(SimPlayWorlds(scene, variant, config.library), config, workers=workers,
                                address=address, allow_changed=allow_changed, on_attempt=on_attempt, log=log)
    demos = record_play_demos(config, scene, say)
    config = replace(config, demos=demos)
    world = SimWorld(scene, variant=variant)
    from tether.sim.perception import cell_setup

    library = TaskLibrary.from_toml(config.library) if config.library else TaskLibrary.default()
    try:
        return PlayLoop(world, config, reset=SimReset(world.truth, library), truth=world.truth,
                        truth_detector=SimInterventionDetector(world.truth, library), cell=cell_setup(world),
                        world_info=world_info(world.truth), allow_changed=allow_changed,
                        on_attempt=on_attempt, log=log)
    except BaseException:
        world.close()
        raise
