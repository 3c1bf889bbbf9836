"""Simulated worlds on Ray workers: evaluation trials, scripted demos and pictured rollouts.

``--workers N`` (``tether eval``, ``tether demos record``, ``tether quickstart``,
``benchmarks/policy_table.py``) starts N :class:`SimWorker` actors, each a process with its own
worlds and policies. Trials and demo attempts depend on their seeds only, so the work can go to
any worker in any order; the driver puts the results back in order and is the only writer of
every dataset. Episodes come back with their videos encoded (:mod:`tether.data.encoded`), so
the driver only writes files.
"""

from __future__ import annotations

import tempfile
import time
from collections import deque
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from tether.cluster import ActorPool, cpu_seconds, one_core
from tether.data.encoded import EncodedEpisode, encode_episode
from tether.sim.challenge.config import scene_for
from tether.sim.config import SceneConfig
from tether.sim.demos import DemoJob, demo_attempt
from tether.sim.evaluation import EvalCell, TrialResult, TrialRunner
from tether.sim.world import SimWorld


class SimWorker:
    """One worker process; it keeps the world and policy of the last cell (and the last demo
    world) it used, so a run of jobs of one kind builds them once."""

    def __init__(self) -> None:
        one_core()
        self._cell: tuple[EvalCell, TrialRunner] | None = None
        self._demo: tuple[tuple[SceneConfig, str | None], SimWorld] | None = None

    def trial(self, cell: EvalCell, seed: int, trial: int
              ) -> tuple[int, tuple[TrialResult, EncodedEpisode | None]]:
        if self._cell is None or self._cell[0] != cell:
            if self._cell is not None:
                self._cell[1].close()
            self._cell = None
            self._cell = (cell, TrialRunner(cell))
        result, ep = self._cell[1].run(seed, trial)
        return trial, (result, None if ep is None else encode_episode(ep))

    def demo(self, job: DemoJob, attempt: int) -> tuple[bool, EncodedEpisode | None]:
        """One attempt of ``job``; its episode only where the driver may keep it."""
        cfg = scene_for(job.task, job.config)  # a challenge task brings its own scene
        key = (cfg, job.variant)
        if self._demo is None or self._demo[0] != key:
            if self._demo is not None:
                self._demo[1].close()
            self._demo = None
            self._demo = (key, SimWorld(cfg, variant=job.variant))
        ok, ep = demo_attempt(self._demo[1], job.task, job.seed, attempt)
        keep = ep is not None and (ok or job.keep_failures)
        return ok, encode_episode(ep) if keep else None

    def usage(self) -> float:
        """CPU seconds this worker has used (benchmarks/scale.py)."""
        return cpu_seconds()

    def rollout(self, task: str, demos: str, kwargs: dict[str, Any]
                ) -> tuple[dict[str, Any], dict[str, bytes]]:
        """:func:`~tether.sim.evaluation.run_with_pictures`, its files returned as bytes (the
        worker may be another machine)."""
        from tether.sim.evaluation import run_with_pictures

        with tempfile.TemporaryDirectory() as tmp:
            report = run_with_pictures(task, demos, tmp, **kwargs)
            files = {str(p.relative_to(tmp)): p.read_bytes() for p in Path(tmp).rglob("*") if p.is_file()}
        return report, files


class SimWorkers:
    """A pool of :class:`SimWorker` actors, on a local Ray instance or a cluster (``address``)."""

    def __init__(self, workers: int, address: str | None = None) -> None:
        self.pool = ActorPool(SimWorker, [() for _ in range(workers)], address=address)

    def __len__(self) -> int:
        return len(self.pool)

    def trials(self, cell: EvalCell, seed: int, trials: int
               ) -> Iterator[tuple[int, tuple[TrialResult, EncodedEpisode | None]]]:
        """(trial, (result, episode)) for trials 0..trials-1, as they finish."""
        for _, result in self.pool.imap("trial", [(cell, seed, t) for t in range(trials)]):
            yield result

    def cell_trials(self, jobs: Sequence[tuple[EvalCell, int, int]]
                    ) -> Iterator[tuple[int, int, tuple[TrialResult, EncodedEpisode | None], float]]:
        """(job, trial, (result, episode), seconds since the job's first trial started) for every
        trial of every job ``(cell, seed, trials)``, as they finish.

        A worker keeps to its cell while the cell has trials left (it builds each cell's world and
        policy once); a free worker takes the first cell nobody works on, and when there is none it
        helps with the cell that has the most trials left.
        """
        pending = [deque(range(n)) for _, _, n in jobs]
        on: dict[int, int] = {}  # actor -> the job it works on
        started: dict[int, float] = {}
        pool = self.pool

        def pick(actor: int) -> int | None:
            mine = on.get(actor)
            if mine is not None and pending[mine]:
                return mine
            taken = {j for a, j in on.items() if a != actor}
            fresh = [j for j, left in enumerate(pending) if left and j not in taken]
            if fresh:
                return fresh[0]
            most = max(range(len(jobs)), key=lambda j: len(pending[j]), default=None)
            return most if most is not None and pending[most] else None

        try:
            while True:
                for actor in pool.idle():
                    j = pick(actor)
                    if j is None:
                        break
                    cell, seed, _ = jobs[j]
                    on[actor] = j
                    started.setdefault(j, time.perf_counter())
                    pool.submit(j, "trial", cell, seed, pending[j].popleft(), actor=actor)
                if not pool.running:
                    return
                j, _, (trial, result) = pool.next()
                yield j, trial, result, time.perf_counter() - started[j]
        finally:
            pool.drain()

    def rollouts(self, jobs: list[tuple[str, str, dict[str, Any]]]
                 ) -> Iterator[tuple[int, tuple[dict[str, Any], dict[str, bytes]]]]:
        """(job index, (report, files)) of each pictured rollout, as they finish."""
        return self.pool.imap("rollout", jobs)

    def close(self) -> None:
        self.pool.close()

    def __enter__(self) -> SimWorkers:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def sim_workers(workers: int, address: str | None = None) -> SimWorkers | None:
    """A pool when more than one worker (or a cluster) is asked for; None means run in-process."""
    if workers < 1:
        from tether.errors import TetherError

        raise TetherError(f"--workers must be at least 1, got {workers}")
    return SimWorkers(workers, address) if workers > 1 or address is not None else None
