"""``EpisodeDataset``: a handle on a directory of tether episodes in the LeRobot v3.0 layout.

The handle keeps the committed state it last read (:class:`~tether.data.reader.Snapshot`);
reading goes through :mod:`tether.data.reader`, appending through :mod:`tether.data.writer`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tether.data import reader, writer
from tether.data.encoded import EncodedEpisode
from tether.data.files import write_json_atomic
from tether.data.schema import DEFAULT_CHUNKS_SIZE, INFO_PATH, new_info
from tether.episode import Episode
from tether.errors import DatasetError


class EpisodeDataset:
    """A LeRobot v3.0 dataset of tether episodes; use :meth:`create` or :meth:`open`."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self._root = Path(root)
        self._snap = reader.load(self._root)

    # ------------------------------------------------------------------ construction

    @classmethod
    def create(
        cls,
        root: str | os.PathLike[str],
        fps: int,
        cameras: dict[str, tuple[int, int]],
        robot_type: str = "franka_panda",
        *,
        chunks_size: int = DEFAULT_CHUNKS_SIZE,
    ) -> EpisodeDataset:
        """Start an empty dataset in ``root`` (absent or an empty directory).

        ``cameras`` maps camera name to frame size ``(height, width)``; sizes must be even for
        yuv420p video.
        """
        root = Path(root)
        if root.exists() and (not root.is_dir() or any(root.iterdir())):
            raise DatasetError(f"cannot create a dataset in {root}: it exists and is not empty")
        info = new_info(fps, cameras, robot_type, chunks_size)
        (root / "meta").mkdir(parents=True, exist_ok=True)
        write_json_atomic(root / INFO_PATH, info)
        return cls(root)

    @classmethod
    def open(cls, root: str | os.PathLike[str]) -> EpisodeDataset:
        """Open an existing dataset; raises :class:`DatasetError` saying what is wrong if not."""
        return cls(root)

    # ------------------------------------------------------------------ properties

    @property
    def root(self) -> Path:
        return self._root

    @property
    def fps(self) -> int:
        return self._snap.fps

    @property
    def robot_type(self) -> str | None:
        return self._snap.info.get("robot_type")

    @property
    def cameras(self) -> dict[str, tuple[int, int]]:
        """Camera name -> frame size ``(height, width)``."""
        return dict(self._snap.cameras)

    @property
    def tasks(self) -> list[str]:
        """tether task names of the committed episodes, in order of first appearance."""
        return self._snap.tasks

    @property
    def instructions(self) -> list[str]:
        """LeRobot's task strings (``meta/tasks.parquet``); position is the ``task_index``.

        The episodes' instructions, or their task names in datasets of older tether.
        """
        return list(self._snap.lerobot_tasks)

    @property
    def total_frames(self) -> int:
        return int(self._snap.info["total_frames"])

    @property
    def info(self) -> dict[str, Any]:
        """A copy of ``meta/info.json`` as committed."""
        return json.loads(json.dumps(self._snap.info))

    def stats(self) -> dict[str, dict[str, NDArray[np.float64]]]:
        """Aggregated per-feature stats of committed episodes (what ``meta/stats.json`` holds)."""
        return {k: {s: np.array(v) for s, v in d.items()} for k, d in self._snap.stats.items()}

    def __len__(self) -> int:
        return len(self._snap.episodes)

    def __iter__(self) -> Iterator[Episode]:
        for i in range(len(self)):
            yield self.read(i)

    def __repr__(self) -> str:
        return (
            f"EpisodeDataset({str(self._root)!r}, episodes={len(self)}, "
            f"frames={self.total_frames}, cameras={list(self._snap.cameras)})"
        )

    # ------------------------------------------------------------------ reading

    def episodes_meta(self) -> list[dict[str, Any]]:
        """Per-episode summaries without touching data or video files.

        ``task`` is tether's task name, ``task_index`` the episode's LeRobot ``task_index``
        (into :attr:`instructions`), ``tasks`` its LeRobot task strings.
        """
        return [reader.summary(self._snap, row) for row in self._snap.episodes]

    def read(self, i: int, load_frames: bool = True) -> Episode:
        """Episode ``i``; with ``load_frames=False`` its frames are empty ``(0, H, W, 3)`` arrays.

        Actions and state come back as float64 holding float32 values. An episode read without
        frames is for looking at trajectories; it fails ``validate()`` and cannot be appended.
        """
        return reader.read_episode(self._snap, i, load_frames)

    def read_frames(
        self, i: int, camera: str, indices: Sequence[int] | NDArray[np.integer] | None = None
    ) -> NDArray[np.uint8]:
        """Decode frames of one camera of episode ``i``: all, or only ``indices`` (in that order).

        Decoding stops after the last frame asked for and starts near the first (keyframe seek),
        so ``indices=[0]`` is cheap.
        """
        return reader.read_frames(self._snap, i, camera, indices)

    # ------------------------------------------------------------------ writing

    def append(self, episode: Episode | EncodedEpisode) -> int:
        """Store ``episode`` (raw frames, or videos encoded elsewhere: :mod:`tether.data.encoded`)
        and return its index; commits atomically (see :mod:`tether.data.writer`)."""
        self._snap = writer.append(self._snap, episode)
        return len(self._snap.episodes) - 1

    def discard_uncommitted(self) -> list[Path]:
        """Delete leftovers of killed writers now and return them.

        tether ignores them anyway and its next append deletes them, but LeRobot globs every
        parquet file, so call this before handing a dataset with a crash in its past to LeRobot.
        """
        self._snap, removed = writer.discard_uncommitted(self._snap)
        return removed
