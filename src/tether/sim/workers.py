"""Simulated worlds on Ray workers: evaluation trials, scripted demos and pictured rollouts.

``--workers N`` (``tether eval``, ``tether demos record``, ``tether quickstart``,
``benchmarks/policy_table.py``) starts N :class:`SimWorker` actors, each a process with its own
worlds and policies. Trials and demo attempts depend on their seeds only, so the work can go to
any worker in any order; the driver puts the results back in order and is the only writer of
every dataset.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from tether.cluster import ActorPool, cpu_seconds, one_core
from tether.episode import Episode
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
        self._demo: tuple[tuple[SceneConfig | None, str | None], SimWorld] | None = None

    def trial(self, cell: EvalCell, seed: int, trial: int) -> tuple[int, tuple[TrialResult, Episode | None]]:
        if self._cell is None or self._cell[0] != cell:
            if self._cell is not None:
                self._cell[1].close()
            self._cell = None
            self._cell = (cell, TrialRunner(cell))
        return trial, self._cell[1].run(seed, trial)

    def demo(self, job: DemoJob, attempt: int) -> tuple[bool, Episode | None]:
        key = (job.config, job.variant)
        if self._demo is None or self._demo[0] != key:
            if self._demo is not None:
                self._demo[1].close()
            self._demo = None
            self._demo = (key, SimWorld(job.config, variant=job.variant))
        return demo_attempt(self._demo[1], job.task, job.seed, attempt)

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
               ) -> Iterator[tuple[int, tuple[TrialResult, Episode | None]]]:
        """(trial, (result, episode)) for trials 0..trials-1, as they finish."""
        for _, result in self.pool.imap("trial", [(cell, seed, t) for t in range(trials)]):
            yield result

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
