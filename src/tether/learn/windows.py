"""Which episodes a policy trains on, and the (observation, action-chunk) windows cut from them.

:func:`select_episodes` picks the committed episodes of one task (successful ones by default)
from one or more datasets and checks that they agree: same control rate, every camera the
policy uses present at one frame size, the action and state layouts tether writes. What it picked
is a list of :class:`EpisodeRef`, saved with the checkpoint, so a run resumed while a play
dataset keeps growing trains on the same episodes.

A window for time ``t`` holds observations ``t - obs_steps + 1 .. t`` and the ``horizon`` actions
from ``t - obs_steps + 1`` on; indices before the start or past the end repeat the first or last
row (the last row of an episode is its hold action), as in Diffusion Policy.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tether.data import EpisodeDataset
from tether.episode import ACTION_NAMES, STATE_NAMES
from tether.errors import DatasetError
from tether.learn.cache import episode_items
from tether.learn.config import DataConfig
from tether.learn.encoders import Encoder
from tether.learn.errors import LearnError
from tether.learn.normalize import Normalizer, Stats
from tether.learn.representation import PROPRIO_MIN_SPAN, actions_to_model, state_to_proprio


@dataclass(frozen=True)
class EpisodeRef:
    dataset: str  # absolute dataset root
    index: int
    length: int
    task: str

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _check_layout(ds: EpisodeDataset) -> None:
    feats = ds.info.get("features", {})
    for key, names in (("action", ACTION_NAMES), ("observation.state", STATE_NAMES)):
        f = feats.get(key)
        if f is None:
            raise LearnError(f"{ds.root}: dataset has no {key!r} feature")
        if list(f.get("shape", [])) != [len(names)]:
            raise LearnError(f"{ds.root}: {key!r} has shape {f.get('shape')}, the policy needs "
                             f"[{len(names)}] ({', '.join(names)})")
        got = f.get("names")
        if got is not None and list(got) != list(names):
            raise LearnError(f"{ds.root}: {key!r} is laid out as {got}, the policy needs {list(names)}")


def select_episodes(roots: Sequence[str | Path], task: str, cfg: DataConfig) -> tuple[list[EpisodeRef], int]:
    """The episodes of ``task`` to train on and the datasets' control rate; clear errors otherwise."""
    if not roots:
        raise LearnError("no training data: pass at least one dataset (--data DIR)")
    refs: list[EpisodeRef] = []
    fps: int | None = None
    sizes: dict[str, tuple[int, int]] = {}
    found: list[str] = []
    for root in roots:
        try:
            ds = EpisodeDataset.open(root)
        except DatasetError as exc:
            raise LearnError(f"cannot read training data {root}: {exc}") from exc
        _check_layout(ds)
        if fps is not None and ds.fps != fps:
            raise LearnError(f"{ds.root} runs at {ds.fps} Hz but an earlier dataset at {fps} Hz")
        fps = ds.fps
        for cam in cfg.cameras:
            if cam not in ds.cameras:
                raise LearnError(f"{ds.root} has no camera {cam!r} (it has {', '.join(ds.cameras) or 'none'})"
                                 f"; pick cameras it has")
            if cam in sizes and sizes[cam] != ds.cameras[cam]:
                raise LearnError(f"camera {cam!r} is {ds.cameras[cam]} (h, w) in {ds.root} but "
                                 f"{sizes[cam]} in an earlier dataset")
            sizes[cam] = ds.cameras[cam]
        metas = ds.episodes_meta()
        mine = [m for m in metas if m["task"] == task and (bool(m["success"]) or not cfg.success_only)]
        tally: dict[str, list[int]] = {}
        for m in metas:
            tally.setdefault(m["task"], [0, 0])
            tally[m["task"]][0] += 1
            tally[m["task"]][1] += int(bool(m["success"]))
        found.append(f"{ds.root}: " + (", ".join(f"{t} {s}/{n} successful" for t, (n, s) in tally.items())
                                       or "no episodes"))
        refs += [EpisodeRef(str(Path(ds.root).resolve()), int(m["index"]), int(m["length"]), task)
                 for m in mine]
    if cfg.max_episodes is not None:
        refs = refs[: cfg.max_episodes]
    if not refs:
        what = "successful episodes" if cfg.success_only else "episodes"
        raise LearnError(f"no {what} of task {task!r} to train on; found " + "; ".join(found))
    assert fps is not None
    return refs, fps


class TrainingData:
    """The selected episodes in memory (frames or embeddings memory-mapped) and a batch sampler."""

    def __init__(self, refs: Sequence[EpisodeRef], cfg: DataConfig, encoder: Encoder,
                 stats: Stats | None = None, progress: Callable[[int, int], None] | None = None) -> None:
        self.cfg = cfg
        self.refs = list(refs)
        self.actions: list[NDArray[np.float64]] = []
        self.proprio: list[NDArray[np.float64]] = []
        self.items: list[list[NDArray]] = []  # per episode, per camera (T, *item_shape)
        datasets: dict[str, EpisodeDataset] = {}
        for k, ref in enumerate(self.refs):
            if ref.dataset not in datasets:
                datasets[ref.dataset] = EpisodeDataset.open(ref.dataset)
            ds = datasets[ref.dataset]
            ep = ds.read(ref.index, load_frames=False)
            if len(ep) != ref.length:
                raise LearnError(f"{ref.dataset} episode {ref.index} has {len(ep)} rows, the selection "
                                 f"recorded {ref.length}: the dataset changed under the checkpoint")
            self.actions.append(actions_to_model(ep.actions))
            self.proprio.append(state_to_proprio(ep.state))
            self.items.append([episode_items(ds, ref.index, cam, encoder, ep.actions) for cam in cfg.cameras])
            if progress is not None:
                progress(k + 1, len(self.refs))
        self.stats = stats or Stats(Normalizer.fit(np.concatenate(self.actions)),
                                    Normalizer.fit(np.concatenate(self.proprio), PROPRIO_MIN_SPAN))
        self._nactions = [self.stats.action.normalize(a).astype(np.float32) for a in self.actions]
        self._nproprio = [self.stats.proprio.normalize(p).astype(np.float32) for p in self.proprio]
        self.index = np.array([(e, t) for e, a in enumerate(self.actions) for t in range(len(a))], np.int64)

    def __len__(self) -> int:
        return len(self.index)

    @property
    def frames(self) -> int:
        return int(sum(len(a) for a in self.actions))

    def window(self, e: int, t: int) -> tuple[list[NDArray], NDArray[np.float32], NDArray[np.float32]]:
        """Stored items per camera (obs_steps, ...), proprio (obs_steps, P), actions (horizon, A)."""
        c = self.cfg
        n = len(self.actions[e])
        first = t - c.obs_steps + 1
        obs_idx = np.clip(np.arange(first, t + 1), 0, n - 1)
        act_idx = np.clip(np.arange(first, first + c.horizon), 0, n - 1)
        items = [np.asarray(cam[obs_idx]) for cam in self.items[e]]
        return items, self._nproprio[e][obs_idx], self._nactions[e][act_idx]

    def sample(self, batch: int, rng: np.random.Generator) -> dict[str, NDArray]:
        """A batch: ``items`` (B, obs_steps, cameras, *item), ``proprio`` (B, obs_steps, P), ``action``."""
        picks = self.index[rng.integers(0, len(self.index), size=batch)]
        items, prop, act = [], [], []
        for e, t in picks:
            i, p, a = self.window(int(e), int(t))
            items.append(np.stack(i, axis=1))
            prop.append(p)
            act.append(a)
        return {"items": np.stack(items), "proprio": np.stack(prop), "action": np.stack(act)}
