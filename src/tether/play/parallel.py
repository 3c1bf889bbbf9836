"""Play in many worlds at once: Ray actors run attempts, one driver keeps what play shares.

Each worker is a Ray actor holding one world (built by a picklable factory; the simulator's is
``tether.sim.play.SimPlayWorlds``) and an :class:`~tether.play.loop.AttemptRunner` for it: its
planner, policies, judge, detector and reset. The driver, :class:`ParallelPlayLoop`, is the same
:class:`~tether.play.loop.PlayDriver` the sequential loop is: it checks the saved settings, draws
each attempt's target, owns the UCB bandit, the demo library and the one dataset writer, and
commits finished attempts (episode, then log line) in the order they arrive. Resume is the
sequential one: whatever was committed is kept, nothing twice; indices left out by a kill (an
attempt still running elsewhere) are run first.

What changes against one world: an attempt starts from the success counts and the bandit as they
are when it is handed out, so the N-1 attempts still running elsewhere are not in them; their
updates are applied when they arrive, before the next hand-out. With one worker and a
synchronous judge that is the sequential algorithm exactly; the sequential loop with a
background judge already runs one attempt ahead of its update.
"""

from __future__ import annotations

import contextlib
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tether.cluster import ActorPool, WorkerLostError, cpu_seconds, one_core, require_ray
from tether.data.encoded import encode_episode
from tether.episode import Episode
from tether.errors import ConfigError
from tether.perception.cell import CellSetup
from tether.play.bandit import UCBBandit
from tether.play.config import PlayConfig, settings_diff
from tether.play.interventions import InterventionDetector, Resetter
from tether.play.loop import AttemptRunner, FinishedAttempt, PlayDriver, PlayTruth, open_play_dataset
from tether.play.record import AttemptRecord
from tether.play.stats import PlayStats
from tether.summary import DemoSummary
from tether.tasks import TaskLibrary
from tether.world import Observation, World


@dataclass
class WorldParts:
    """What a worker needs of its world: the world and the person's reset; the privileged truth
    handle (and its intervention scorer), the cell's set-up for vision, and the description for
    the run's saved settings, when the world has them."""

    world: World
    reset: Resetter
    truth: PlayTruth | None = None
    info: dict[str, Any] = field(default_factory=dict)
    truth_detector: InterventionDetector | None = None
    cell: CellSetup | None = None


WorldFactory = Callable[[int], WorldParts]  # world id -> its parts; picklable: sent to every worker


class PlayWorker:
    """A Ray actor: one world and the runner of its attempts."""

    def __init__(self, worlds: WorldFactory, world_id: int) -> None:
        one_core()
        self.parts = worlds(world_id)
        self.world_id = world_id
        self.runner: AttemptRunner | None = None
        self.history: list[AttemptRecord] = []
        self.messages: list[str] = []

    def describe(self) -> tuple[dict[str, Any], Observation, float]:
        """The world's description (for the settings check), an observation (its cameras), its rate."""
        world = self.parts.world
        return self.parts.info, world.observe(), world.control_hz

    def start(self, config: PlayConfig, summaries: dict[str, list[DemoSummary]],
              arms: dict[str, dict[str, int]], history: list[AttemptRecord]
              ) -> tuple[dict[str, str], list[str]]:
        """Build the runner over the driver's library and set the scene as this world left it;
        returns the names of its components and what it had to say."""
        library = TaskLibrary.from_toml(config.library) if config.library else TaskLibrary.default()
        self.runner = AttemptRunner(self.parts.world, config, reset=self.parts.reset, library=library,
                                    summaries=summaries, arms=arms, truth=self.parts.truth,
                                    truth_detector=self.parts.truth_detector, cell=self.parts.cell,
                                    world_id=self.world_id, log=self.messages.append)
        self.runner.start(history)
        self.history = list(history)
        said, self.messages[:] = list(self.messages), []
        return {"planner": self.runner.planner.name, "evaluator": self.runner.judge.name,
                "detector": self.runner.detector.name}, said

    def run(self, index: int, target: str, rng: np.random.Generator, bandit: UCBBandit,
            additions: list[tuple[str, str, int, DemoSummary]]) -> tuple[FinishedAttempt, list[str]]:
        """One attempt, judged: the driver's bandit as of hand-out, the library's new demos. Its
        episode goes back encoded, so the driver, which commits every world's attempts, only
        writes files (its time is ``timings["encode"]``)."""
        if self.runner is None:
            raise RuntimeError("PlayWorker.start was not called")
        for task, arm, pid, summary in additions:
            self.runner.add_demo(task, arm, pid, summary)
        self.messages.clear()
        finished = self.runner.finish(self.runner.attempt(index, target, rng, bandit, self.history))
        self.history.append(finished.rec)
        if isinstance(finished.episode, Episode):
            t = time.perf_counter()
            encoded = encode_episode(finished.episode)
            rec = replace(finished.rec, timings={**finished.rec.timings, "encode": time.perf_counter() - t})
            finished = replace(finished, rec=rec, episode=encoded)
        return finished, list(self.messages)

    def usage(self) -> float:
        """CPU seconds this worker has used (benchmarks/scale.py)."""
        return cpu_seconds()

    def close(self) -> None:
        if self.runner is not None:
            self.runner.close()
        close = getattr(self.parts.world, "close", None)
        if close is not None:
            close()


class ParallelPlayLoop(PlayDriver):
    """Play with ``workers`` worlds on Ray (local, or the cluster at ``address``); see the module."""

    def __init__(
        self,
        worlds: WorldFactory,
        config: PlayConfig,
        *,
        workers: int,
        address: str | None = None,
        allow_changed: bool = False,
        on_attempt: Callable[[AttemptRecord, PlayStats], None] | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        if workers < 1:
            raise ConfigError(f"workers: must be >= 1, got {workers}")
        self.pool = ActorPool(PlayWorker, [(worlds, w) for w in range(workers)], address=address, retry=False)
        try:
            described = self.pool.call_all("describe")
            infos = [d[0] for d in described]
            for w, info in enumerate(infos[1:], start=1):
                diff = settings_diff(infos[0], info)
                if diff:
                    raise ConfigError(f"worker {w} has another world than worker 0: {'; '.join(diff)}")
            super().__init__(config, world_info=infos[0], allow_changed=allow_changed, on_attempt=on_attempt,
                             log=log)
            _, observation, hz = described[0]
            self.play_ds = open_play_dataset(self.out / "play", observation, hz)
            self._added: list[tuple[str, str, int, DemoSummary]] = []
            self._resume()
            ray = require_ray()
            library = ray.put(self.summaries)  # one copy in the object store for every worker
            refs = [a.start.remote(config, library, self.arms, self.history(w))
                    for w, a in enumerate(self.pool.actors)]
            started = self.pool.get(refs)
            self.components: dict[str, str] = started[0][0]
            for w, (_, said) in enumerate(started):
                for m in said:
                    self.log(f"world {w}: {m}")
        except BaseException:
            self.pool.close()
            raise
        self._added = []  # the workers got the library as it is now
        self._sent = [0] * workers  # how many of the additions each worker has

    def _add_demo(self, task: str, arm: str, pid: int, summary: DemoSummary) -> None:
        super()._add_demo(task, arm, pid, summary)
        self._added.append((task, arm, pid, summary))

    def _dispatch(self, worker: int, todo: deque[int]) -> None:
        if not todo:
            return
        index = todo.popleft()
        target, rng = self._target(index)
        additions = self._added[self._sent[worker]:]
        self._sent[worker] = len(self._added)
        # the bandit is serialised now: the worker ranks demos with it as it is at hand-out
        self.pool.submit(index, "run", index, target, rng, self.bandit, additions, actor=worker)

    def run(self, attempts: int | None = None) -> PlayStats:
        """Play until ``attempts`` (the config's by default) are committed in total."""
        total = attempts if attempts is not None else self.cfg.attempts
        todo = deque(self.todo(total))
        for w in self.pool.idle():
            self._dispatch(w, todo)
        while self.pool.running:
            try:
                _, w, (finished, messages) = self.pool.next()
            except WorkerLostError as lost:
                self.log(f"world {lost.actor} was lost ({lost.__cause__}); attempt {lost.tag} runs again")
                todo.appendleft(lost.tag)
                for w in self.pool.idle():
                    self._dispatch(w, todo)
                continue
            for m in messages:
                self.log(f"world {w}: {m}")
            self._commit(finished)
            self._dispatch(w, todo)
        return self.stats

    def close(self) -> None:
        """Stop the workers (their worlds go with them)."""
        ray = require_ray()
        alive = [a for a, ok in zip(self.pool.actors, self.pool.alive, strict=True) if ok]
        with contextlib.suppress(Exception):  # a worker that cannot close is killed anyway
            ray.get([a.close.remote() for a in alive], timeout=30)
        self.pool.close()
