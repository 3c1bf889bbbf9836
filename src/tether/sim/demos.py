"""Recording scripted demonstrations into an episode dataset."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tether.data import EpisodeDataset
from tether.errors import DatasetError, SimError
from tether.sim.config import SceneConfig, load_config
from tether.sim.expert import ScriptedExpert
from tether.sim.layout import sample_layout
from tether.sim.tasks import get_task, instruction
from tether.sim.world import SimWorld
from tether.world import Recording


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


def open_or_create(root: str | Path, world: SimWorld) -> EpisodeDataset:
    """Open the dataset at ``root``, or start one with this world's cameras."""
    root = Path(root)
    if (root / "meta" / "info.json").exists():
        ds = EpisodeDataset.open(root)
        want = {c: (world.config.cameras[c].height, world.config.cameras[c].width)
                for c in world.camera_names}
        if ds.cameras != want or ds.fps != world.config.control_hz:
            raise DatasetError(
                f"{root}: existing dataset has cameras {ds.cameras} at {ds.fps} Hz, but this world "
                f"records {want} at {world.config.control_hz} Hz"
            )
        return ds
    cams = {c: (world.config.cameras[c].height, world.config.cameras[c].width)
            for c in world.camera_names}
    return EpisodeDataset.create(root, world.config.control_hz, cams)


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


def ensure_demos(task: str, num: int, seed: int, root: str | Path, **kwargs: Any) -> RecordResult | None:
    """Record the demos of ``task`` that ``root`` lacks to hold ``num`` successes.

    The k-th missing demo is seeded ``seed + k`` after those present, so topping up a dataset
    continues the sequence a single recording would have drawn. Keywords go to :func:`record_demos`.
    """
    root = Path(root)
    config = kwargs.get("config")
    if (root / "meta" / "info.json").exists():
        why = scene_mismatch(root, config or load_config())
        if why is not None:
            raise DatasetError(f"{why}; record into a new folder, or delete this one to re-record")
    have = successful_demos(root, task)
    if have >= num:
        return None
    return record_demos(task, num - have, seed + have, root, **kwargs)


def attempt_seed(seed: int, task: str, attempt: int) -> np.random.Generator:
    """Independent, reproducible randomness for each (seed, task, attempt)."""
    return np.random.default_rng([seed, sum(map(ord, task)), attempt])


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
) -> RecordResult:
    """Attempt scripted demos until ``num`` succeed (or ``max_attempts``, default 3·num).

    Successful demos are appended to the dataset at ``out``; failures too with
    ``keep_failures`` (labelled by their success flag). Each attempt re-randomises the scene.
    """
    get_task(task)
    if num < 1:
        raise SimError(f"num must be at least 1, got {num}")
    limit = max_attempts or 3 * num
    world = SimWorld(config, variant=variant)
    try:
        ds = open_or_create(out, world)
        res = RecordResult(task, 0, 0, [])
        while res.successes < num and res.attempts < limit:
            rng = attempt_seed(seed, task, res.attempts)
            world.reset(sample_layout(world, rng, task))
            plan = ScriptedExpert(world, rng).plan(task)
            start = world.truth.snapshot()
            out = world.execute(plan, record=Recording(
                task, instruction(task, world),
                {"source": "scripted_expert", "seed": seed, "attempt": res.attempts}))
            ok = out.completed and world.truth.evaluate(task, start).success
            ep = out.episode
            if ep is not None:
                ep.success = ok
            res.attempts += 1
            res.successes += int(ok)
            if ep is not None and (ok or keep_failures):
                res.episodes.append(ds.append(ep))
            if progress is not None:
                progress(res.attempts, res.successes, ok)
        return res
    finally:
        world.close()
