"""Recording scripted demonstrations into an episode dataset."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tether.data import EpisodeDataset
from tether.data.encoded import EncodedEpisode
from tether.episode import Episode
from tether.errors import DatasetError, SimError
from tether.sim.challenge.config import scene_for
from tether.sim.config import SceneConfig
from tether.sim.expert import ScriptedExpert
from tether.sim.tasks import get_task, instruction
from tether.sim.world import SimWorld
from tether.world import Recording

if TYPE_CHECKING:
    from tether.sim.workers import SimWorkers


@dataclass
class RecordResult:
    task: str
    attempts: int
    successes: int
    episodes: list[int]

    def to_dict(self) -> dict[str, object]:
        return {
            "task": self.task,
            "attempts": self.attempts,
            "successes": self.successes,
            "episodes": self.episodes,
        }


def open_or_create(root: str | Path, world: SimWorld | SceneConfig) -> EpisodeDataset:
    """Open the dataset at ``root``, or start one with the cameras of this world (or scene config)."""
    root = Path(root)
    cfg = world.config if isinstance(world, SimWorld) else world
    names = world.camera_names if isinstance(world, SimWorld) else list(cfg.cameras)
    want = {c: (cfg.cameras[c].height, cfg.cameras[c].width) for c in names}
    if (root / "meta" / "info.json").exists():
        ds = EpisodeDataset.open(root)
        if ds.cameras != want or ds.fps != cfg.control_hz:
            raise DatasetError(
                f"{root}: existing dataset has cameras {ds.cameras} at {ds.fps} Hz, but this world "
                f"records {want} at {cfg.control_hz} Hz"
            )
        return ds
    return EpisodeDataset.create(root, cfg.control_hz, want)


def successful_demos(root: str | Path, task: str) -> int:
    """How many successful demos of ``task`` the dataset at ``root`` holds (0 if none exists)."""
    root = Path(root)
    if not (root / "meta" / "info.json").exists():
        return 0
    return sum(m["task"] == task and bool(m["success"]) for m in EpisodeDataset.open(root).episodes_meta())


def scene_mismatch(root: str | Path | EpisodeDataset, config: SceneConfig) -> str | None:
    """Why the dataset's episodes do not belong to the world of ``config``, or None.

    Episodes recorded before fingerprints existed carry none and are not held against it.
    """
    ds = root if isinstance(root, EpisodeDataset) else EpisodeDataset.open(root)
    want = config.fingerprint()
    other = sorted({fp for m in ds.episodes_meta()
                    if (fp := (m.get("metadata") or {}).get("scene")) and fp != want})
    if not other:
        return None
    return (f"{ds.root}: episodes were recorded in another world (scene {', '.join(other)}; this "
            f"config, {config.source}, is scene {want}): objects, cameras or placement changed since")


@dataclass(frozen=True)
class DemoJob:
    """Scripted demos of one task to record: ``num`` successes within ``max_attempts`` (3·num)."""

    task: str
    num: int
    seed: int
    config: SceneConfig | None = None
    variant: str | None = None
    keep_failures: bool = False
    max_attempts: int | None = None

    @property
    def limit(self) -> int:
        return self.max_attempts or 3 * self.num


def ensure_demos(task: str, num: int, seed: int, root: str | Path, **kwargs: Any) -> RecordResult | None:
    """Record the demos of ``task`` that ``root`` lacks to hold ``num`` successes.

    The k-th missing demo is seeded ``seed + k`` after those present, so topping up a dataset
    continues the sequence a single recording would have drawn. Keywords go to :func:`record_demos`.
    """
    root = Path(root)
    config = kwargs.get("config")
    if (root / "meta" / "info.json").exists():
        why = scene_mismatch(root, scene_for(task, config))
        if why is not None:
            raise DatasetError(f"{why}; record into a new folder, or delete this one to re-record")
    have = successful_demos(root, task)
    if have >= num:
        return None
    return record_demos(task, num - have, seed + have, root, **kwargs)


def ensure_demos_of(
    tasks: list[tuple[str, int]],
    num: int,
    root: str | Path,
    *,
    workers: SimWorkers,
    config: SceneConfig | None = None,
    progress: Callable[[int, int, int, bool], None] | None = None,
) -> list[RecordResult | None]:
    """:func:`ensure_demos` for several ``(task, seed)`` at once, their attempts spread over
    ``workers``; the dataset ends up as the sequential calls, one task after another, leave it.
    The tasks must share one world (a challenge task has its own scene, so its own dataset)."""
    root = Path(root)
    scenes = {task: scene_for(task, config) for task, _ in tasks}
    prints = {s.fingerprint() for s in scenes.values()}
    if len(prints) > 1:
        raise SimError(f"{root}: tasks {', '.join(sorted(scenes))} run in different scenes; "
                       "record each scene's tasks into their own dataset")
    if (root / "meta" / "info.json").exists() and scenes:
        why = scene_mismatch(root, next(iter(scenes.values())))
        if why is not None:
            raise DatasetError(f"{why}; record into a new folder, or delete this one to re-record")
    jobs, which = [], []
    for i, (task, seed) in enumerate(tasks):
        have = successful_demos(root, task)
        if have < num:
            jobs.append(DemoJob(task, num - have, seed + have, scenes[task]))
            which.append(i)
    out: list[RecordResult | None] = [None] * len(tasks)
    if jobs:
        prog = None if progress is None else (lambda j, a, k, ok: progress(which[j], a, k, ok))
        for i, res in zip(which, record_demo_jobs(jobs, root, workers, prog), strict=True):
            out[i] = res
    return out


def attempt_seed(seed: int, task: str, attempt: int) -> np.random.Generator:
    """Independent, reproducible randomness for each (seed, task, attempt)."""
    return np.random.default_rng([seed, sum(map(ord, task)), attempt])


def demo_attempt(world: SimWorld, task: str, seed: int, attempt: int) -> tuple[bool, Episode | None]:
    """One scripted demo: a fresh scene from (seed, task, attempt), the expert's plan, its verdict.

    It depends on its seeds only, not on what the world did before, so any worker records the
    same episode.
    """
    rng = attempt_seed(seed, task, attempt)
    world.truth.reset_scene(rng, task)  # a challenge task lays out its own fixtures
    world.seed_noise([seed, sum(map(ord, task)), attempt, 1])  # the cameras' noise, the light's drift
    plan = ScriptedExpert(world, rng).plan(task)
    start = world.truth.snapshot()
    out = world.execute(plan, record=Recording(
        task, instruction(task, world), {"source": "scripted_expert", "seed": seed, "attempt": attempt}))
    ok = out.completed and world.truth.evaluate(task, start).success
    if out.episode is not None:
        out.episode.success = ok
    return bool(ok), out.episode


def record_demos(
    task: str,
    num: int,
    seed: int,
    out: str | Path,
    *,
    config: SceneConfig | None = None,
    variant: str | None = None,
    keep_failures: bool = False,
    max_attempts: int | None = None,
    progress: Callable[[int, int, bool], None] | None = None,
    workers: SimWorkers | None = None,
) -> RecordResult:
    """Attempt scripted demos until ``num`` succeed (or ``max_attempts``, default 3·num).

    Successful demos are appended to the dataset at ``out``; failures too with
    ``keep_failures`` (labelled by their success flag). Each attempt re-randomises the scene.
    With ``workers`` the attempts run on Ray actors and the episodes are the same.
    """
    get_task(task)
    if num < 1:
        raise SimError(f"num must be at least 1, got {num}")
    # a challenge task brings its own scene; the job carries it, so a worker builds the same world
    job = DemoJob(task, num, seed, scene_for(task, config), variant, keep_failures, max_attempts)
    if workers is not None:
        prog = None if progress is None else (lambda _j, a, k, ok: progress(a, k, ok))
        return record_demo_jobs([job], out, workers, prog)[0]
    world = SimWorld(job.config, variant=variant)
    try:
        ds = open_or_create(out, world)
        res = RecordResult(task, 0, 0, [])
        while res.successes < num and res.attempts < job.limit:
            ok, ep = demo_attempt(world, task, seed, res.attempts)
            res.attempts += 1
            res.successes += int(ok)
            if ep is not None and (ok or keep_failures):
                res.episodes.append(ds.append(ep))
            if progress is not None:
                progress(res.attempts, res.successes, ok)
        return res
    finally:
        world.close()


def record_demo_jobs(jobs: list[DemoJob], out: str | Path, workers: SimWorkers,
                     progress: Callable[[int, int, int, bool], None] | None = None) -> list[RecordResult]:
    """Record several :class:`DemoJob` with their attempts spread over Ray ``workers``.

    Attempts run ahead of the commit (several at once, across jobs); the driver, the only writer,
    stores them in the sequential order (job by job, attempt by attempt) and stops each job where
    the sequential loop would, so the dataset is the one :func:`record_demos` writes job after job.
    A job gets an attempt more only for each failure seen, so little runs in vain.
    ``progress(job, attempts, successes, ok)`` follows the commits.
    """
    for job in jobs:
        get_task(job.task)
        if job.num < 1:
            raise SimError(f"num must be at least 1, got {job.num}")
    if len({scene_for(j.task, j.config).fingerprint() for j in jobs}) > 1:
        raise SimError(f"{out}: the jobs' tasks run in different scenes; record each scene's tasks "
                       "into their own dataset")
    ds = open_or_create(out, scene_for(jobs[0].task, jobs[0].config).with_variant(jobs[0].variant))
    results = [RecordResult(j.task, 0, 0, []) for j in jobs]
    sent = [0] * len(jobs)  # attempts dispatched per job
    # returned, not committed
    back: list[dict[int, tuple[bool, Episode | EncodedEpisode | None]]] = [{} for _ in jobs]
    wins = [0] * len(jobs)  # successes among all returned attempts (committed or not)
    returned = [0] * len(jobs)
    current = 0  # the job being committed; those before it are done

    def done(j: int) -> bool:
        return results[j].successes >= jobs[j].num or results[j].attempts >= jobs[j].limit

    def wanted(j: int) -> bool:
        return (not done(j) and sent[j] < jobs[j].limit
                and wins[j] + (sent[j] - returned[j]) < jobs[j].num)

    def dispatch() -> None:
        while workers.pool.idle():
            j = next((j for j in range(current, len(jobs)) if wanted(j)), None)
            if j is None:
                return
            workers.pool.submit((j, sent[j]), "demo", jobs[j], sent[j])
            sent[j] += 1

    try:
        dispatch()
        while current < len(jobs):
            if not workers.pool.running:
                raise SimError("demo recording stalled: no attempt is running and the jobs are not done")
            (j, attempt), _, (ok, ep) = workers.pool.next()
            returned[j] += 1
            wins[j] += int(ok)
            if j >= current and not done(j):
                back[j][attempt] = (ok, ep)
            while current < len(jobs):  # commit what the sequential order allows
                res, job = results[current], jobs[current]
                nxt = back[current].pop(res.attempts, None) if not done(current) else None
                if nxt is None:
                    if done(current):
                        back[current].clear()
                        current += 1
                        continue
                    break
                ok_c, ep_c = nxt
                res.attempts += 1
                res.successes += int(ok_c)
                if ep_c is not None and (ok_c or job.keep_failures):
                    res.episodes.append(ds.append(ep_c))
                if progress is not None:
                    progress(current, res.attempts, res.successes, ok_c)
            dispatch()
    finally:
        workers.pool.drain()  # attempts that ran ahead of a finished job are not needed
    return results
