"""Episodes without their frames, in one small file: what a dataset is when its videos are dropped.

A play dataset is mostly video (about 10 MB an attempt); its actions, robot states, labels and
metadata take about 1 %. Saved with :func:`save_trajectories`, a run's episodes fit in a git
commit, and a simulated world can render their frames again (:mod:`tether.sim.rerender`). The file
is a NumPy ``.npz``: ``actions`` and ``state`` of all episodes end to end, ``offsets`` where each
begins, and ``episodes``, one JSON record per episode (task, instruction, fps, success, metadata,
and where it came from). No pickles: it loads with ``allow_pickle=False``.
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tether.episode import ACTION_DIM, STATE_DIM, Episode
from tether.errors import DatasetError

FORMAT = "tether-trajectories/1"


@dataclass(frozen=True)
class Trajectory:
    """A frameless episode and where it came from (``source``: dataset and episode index)."""

    episode: Episode
    source: dict[str, Any]


def save_trajectories(items: Sequence[Trajectory], path: str | os.PathLike[str]) -> Path:
    """Write ``items`` to ``path`` (an ``.npz``, compressed); their frames are not kept."""
    if not items:
        raise DatasetError("no episodes to save")
    path = Path(path)
    eps = [t.episode for t in items]
    offsets = np.cumsum([0, *(len(e) for e in eps)]).astype(np.int64)
    records = [{"task": e.task, "instruction": e.instruction, "fps": e.fps, "success": e.success,
                "metadata": e.metadata, "source": t.source} for e, t in zip(eps, items, strict=True)]
    header = {"format": FORMAT, "episodes": records}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, actions=np.concatenate([e.actions for e in eps]),
                        state=np.concatenate([e.state for e in eps]), offsets=offsets,
                        header=np.array(json.dumps(header, default=_plain)))
    tmp.replace(path)
    return path


def load_trajectories(path: str | os.PathLike[str]) -> list[Trajectory]:
    """The trajectories in ``path``, each as a frameless :class:`~tether.episode.Episode`."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such trajectory file")
    try:
        with np.load(path, allow_pickle=False) as z:
            actions, state, offsets = z["actions"], z["state"], z["offsets"]
            header = json.loads(str(z["header"]))
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
        raise DatasetError(f"{path}: not a trajectory file ({exc})") from exc
    if header.get("format") != FORMAT:
        raise DatasetError(f"{path}: format {header.get('format')!r}, expected {FORMAT!r}")
    records = header["episodes"]
    if (actions.ndim != 2 or actions.shape[1] != ACTION_DIM or state.shape != (len(actions), STATE_DIM)
            or offsets.shape != (len(records) + 1,) or offsets[0] != 0 or offsets[-1] != len(actions)
            or np.any(np.diff(offsets) < 2)):
        raise DatasetError(f"{path}: arrays do not fit together (actions {actions.shape}, state "
                           f"{state.shape}, {len(records)} episodes, offsets {offsets.shape})")
    out = []
    for r, a, b in zip(records, offsets[:-1], offsets[1:], strict=True):
        ep = Episode(task=r["task"], instruction=r["instruction"], fps=int(r["fps"]), frames={},
                     actions=actions[a:b], state=state[a:b], calibration={}, success=r["success"],
                     metadata=dict(r["metadata"]))
        out.append(Trajectory(ep, dict(r["source"])))
    return out


def dataset_trajectories(root: str | os.PathLike[str], tasks: Sequence[str] | None = None,
                         successes_only: bool = False) -> list[Trajectory]:
    """The episodes of the dataset at ``root`` (of ``tasks``; only the successes), without frames."""
    from tether.data.dataset import EpisodeDataset

    ds = EpisodeDataset.open(root)
    out = []
    for i in range(len(ds)):
        ep = ds.read(i, load_frames=False)
        if (tasks and ep.task not in tasks) or (successes_only and not ep.success):
            continue
        out.append(Trajectory(ep, {"dataset": str(root), "index": i}))
    return out


def _plain(obj: object) -> object:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"cannot store {type(obj).__name__} in a trajectory file")
