"""Crash-safe appends: one episode at a time, under a lock, with a single commit point.

Every file is written under a temporary name and moved into place (:mod:`tether.data.files`);
``meta/info.json`` is replaced last and its ``total_episodes`` is the commit point. Files of
episodes at or past ``total_episodes`` are leftovers of a killed writer: readers ignore them and
the next append (or :func:`discard_uncommitted`) deletes them. LeRobot does not know this rule
and loads every parquet file it finds, so hand it datasets with no leftovers. Appends from
several processes are serialised with an ``flock`` on ``meta/.tether-write.lock``; each append
first reloads what other writers committed. ``meta/stats.json`` is rewritten just before the
commit, so after a crash it may count the lost episode until the next append; the reader
always pools the per-episode stats of committed episodes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from tether.data.codec import encode_videos
from tether.data.encoded import EncodedEpisode
from tether.data.files import TMP_MARK, replace, tmp_path, write_json_atomic, write_parquet_atomic
from tether.data.reader import (
    CALIBRATION_COLUMN,
    INSTRUCTION_COLUMN,
    METADATA_COLUMN,
    SUCCESS_COLUMN,
    TASK_COLUMN,
    Snapshot,
    episode_row,
    refreshed,
)
from tether.data.schema import (
    ACTION_KEY,
    DEFAULT_FEATURES,
    EPISODES_DIR,
    EPISODES_PATH,
    INFO_PATH,
    STATE_KEY,
    STATS_PATH,
    TASKS_PATH,
    read_tasks,
    tasks_table,
    video_key,
)
from tether.data.stats import Stats, image_stats, merge_stats, stats_columns, stats_to_json, vector_stats
from tether.episode import ACTION_DIM, STATE_DIM, Episode
from tether.errors import DatasetError

try:  # POSIX only; without it appends from several processes are not serialised.
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

LOCK_PATH = "meta/.tether-write.lock"
_FILE_RE = re.compile(r"file-\d+\.(parquet|mp4)")
_CHUNK_RE = re.compile(r"chunk-\d+")

# Test seam: called as ``hook(stage, episode_index)`` at each step of an append, so tests can kill
# the writer at a precise point. Stages: "videos", "data", "episode_meta", "tasks", "stats".
_append_hook: Callable[[str, int], None] | None = None


def append(snap: Snapshot, episode: Episode | EncodedEpisode) -> Snapshot:
    """Store ``episode`` after the episodes committed on disk; return the state it committed.

    The new episode is the last of the returned snapshot's episodes. An
    :class:`~tether.data.encoded.EncodedEpisode` brings its videos encoded: they are written as
    they are.
    """
    episode.validate()
    _check_episode(snap, episode)
    try:
        metadata_json = json.dumps(episode.metadata, default=_json_default)
        calibration_json = json.dumps({cam: c.to_dict() for cam, c in episode.calibration.items()})
    except (TypeError, ValueError) as exc:
        raise DatasetError(f"episode metadata is not JSON-serialisable: {exc}") from exc
    with write_lock(snap.root):
        snap = refreshed(snap)
        remove_orphans(snap)
        return _append_locked(snap, episode, metadata_json, calibration_json)


def discard_uncommitted(snap: Snapshot) -> tuple[Snapshot, list[Path]]:
    """Delete leftovers of killed writers; return the current state and the files removed."""
    with write_lock(snap.root):
        snap = refreshed(snap)
        return snap, remove_orphans(snap)


@contextlib.contextmanager
def write_lock(root: Path) -> Iterator[None]:
    """Hold the dataset's exclusive write lock (released when the descriptor closes)."""
    fd = os.open(root / LOCK_PATH, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the flock


def _append_locked(snap: Snapshot, ep: Episode | EncodedEpisode, metadata_json: str,
                   calibration_json: str) -> Snapshot:
    root, info0 = snap.root, snap.info
    idx = len(snap.episodes)
    n = len(ep)
    fps = snap.fps
    start = int(info0["total_frames"])
    # LeRobot's task string is what its language-conditioned policies read: the instruction.
    # Datasets that older tether filled with task names keep them, so that their episode
    # metadata files keep one set of columns (LeRobot loads them as one table).
    lerobot_task = ep.task if snap.slug_tasks else (ep.instruction or ep.task)
    tasks = list(snap.lerobot_tasks)
    if lerobot_task not in tasks:
        tasks.append(lerobot_task)
    task_index = tasks.index(lerobot_task)
    row: dict[str, Any] = {
        "episode_index": idx,
        "tasks": [lerobot_task],
        "length": n,
    }
    data_chunk, data_file = _next_location(snap, "data/")
    row["data/chunk_index"], row["data/file_index"] = data_chunk, data_file
    row["dataset_from_index"], row["dataset_to_index"] = start, start + n
    ep_stats: Stats = {}
    referenced = _referenced(snap)

    # 1. videos, all cameras encoded at once (or written as they came, encoded)
    videos: dict[Path, tuple[str, Path]] = {}  # temporary name -> (camera, final path)
    for cam in snap.cameras:
        key = video_key(cam)
        chunk, file = _next_location(snap, f"videos/{key}/")
        path = root / info0["video_path"].format(video_key=key, chunk_index=chunk, file_index=file)
        _check_unreferenced(path, referenced)
        path.parent.mkdir(parents=True, exist_ok=True)
        videos[tmp_path(path)] = (cam, path)
        row[f"videos/{key}/chunk_index"] = chunk
        row[f"videos/{key}/file_index"] = file
        row[f"videos/{key}/from_timestamp"] = 0.0
        row[f"videos/{key}/to_timestamp"] = n / fps
        ep_stats[key] = (ep.videos[cam].stats if isinstance(ep, EncodedEpisode)
                         else image_stats(ep.frames[cam]))
    try:
        if isinstance(ep, EncodedEpisode):
            for tmp, (cam, _) in videos.items():
                tmp.write_bytes(ep.videos[cam].mp4)
        else:
            encode_videos({tmp: ep.frames[cam] for tmp, (cam, _) in videos.items()}, fps)
        for tmp, (_, path) in videos.items():
            replace(tmp, path)
    finally:
        for tmp in videos:
            tmp.unlink(missing_ok=True)
    _call_hook("videos", idx)

    # 2. per-frame data
    frame_index = np.arange(n, dtype=np.int64)
    columns = {
        ACTION_KEY: _fixed_list(ep.actions, ACTION_DIM),
        STATE_KEY: _fixed_list(ep.state, STATE_DIM),
        "timestamp": pa.array((frame_index / fps).astype(np.float32)),
        "frame_index": pa.array(frame_index),
        "episode_index": pa.array(np.full(n, idx, np.int64)),
        "index": pa.array(start + frame_index),
        "task_index": pa.array(np.full(n, task_index, np.int64)),
    }
    data_path = root / info0["data_path"].format(chunk_index=data_chunk, file_index=data_file)
    _check_unreferenced(data_path, referenced)
    write_parquet_atomic(data_path, pa.table(columns))
    ep_stats[ACTION_KEY] = vector_stats(ep.actions.astype(np.float32))
    ep_stats[STATE_KEY] = vector_stats(ep.state.astype(np.float32))
    for name in DEFAULT_FEATURES:
        ep_stats[name] = vector_stats(columns[name].to_numpy()[:, None])
    _call_hook("data", idx)

    # 3. episode metadata row
    meta_chunk, meta_file = _next_location(snap, "meta/episodes/")
    row[SUCCESS_COLUMN] = None if ep.success is None else bool(ep.success)  # None: unjudged
    if not snap.slug_tasks:
        row[TASK_COLUMN] = ep.task
    row[INSTRUCTION_COLUMN] = ep.instruction
    row[CALIBRATION_COLUMN] = calibration_json
    row[METADATA_COLUMN] = metadata_json
    row.update(stats_columns(ep_stats))
    row["meta/episodes/chunk_index"] = meta_chunk
    row["meta/episodes/file_index"] = meta_file
    meta_path = root / EPISODES_PATH.format(chunk_index=meta_chunk, file_index=meta_file)
    _check_unreferenced(meta_path, referenced)
    write_parquet_atomic(meta_path, pa.Table.from_pylist([row]))
    _call_hook("episode_meta", idx)

    # 4. tasks, stats, then the commit: info.json
    if len(tasks) != len(snap.lerobot_tasks):
        write_parquet_atomic(root / TASKS_PATH, tasks_table(tasks))
    _call_hook("tasks", idx)
    stats = merge_stats(snap.stats, ep_stats)
    write_json_atomic(root / STATS_PATH, stats_to_json(stats))
    _call_hook("stats", idx)
    info = json.loads(json.dumps(info0))
    info["total_episodes"] = idx + 1
    info["total_frames"] = start + n
    info["total_tasks"] = len(tasks)
    info["splits"] = {"train": f"0:{idx + 1}"}
    write_json_atomic(root / INFO_PATH, info)  # the commit point

    committed = episode_row(row, meta_path, root, info, snap.cameras)
    return dataclasses.replace(
        snap, info=info, lerobot_tasks=tasks, stats=stats, episodes=(*snap.episodes, committed)
    )


def remove_orphans(snap: Snapshot) -> list[Path]:
    """Delete files a killed writer left behind (call with the write lock held)."""
    root = snap.root
    removed: list[Path] = []
    keep = _referenced(snap)
    last = snap.episodes[-1].columns if snap.episodes else {}
    # Writers only put files after the last committed episode's files, so chunks before
    # the last one in use cannot hold leftovers.
    dirs = {root / "data": "data/", root / EPISODES_DIR: "meta/episodes/"}
    for cam in snap.cameras:
        key = video_key(cam)
        dirs[root / "videos" / key] = f"videos/{key}/"
    for base, prefix in dirs.items():
        if not base.is_dir():
            continue
        first_chunk = int(last.get(prefix + "chunk_index", 0))
        for chunk in base.iterdir():
            if not (chunk.is_dir() and _CHUNK_RE.fullmatch(chunk.name)):
                continue
            if int(chunk.name.split("-")[1]) < first_chunk:
                continue
            for f in chunk.iterdir():
                orphan = TMP_MARK in f.name or (_FILE_RE.fullmatch(f.name) is not None and f not in keep)
                if orphan and f.is_file():
                    f.unlink(missing_ok=True)
                    removed.append(f)
    for f in (root / "meta").iterdir():
        if TMP_MARK in f.name and f.is_file():
            f.unlink(missing_ok=True)
            removed.append(f)
    path = root / TASKS_PATH
    if path.exists():
        try:
            stale = read_tasks(path, None) != snap.lerobot_tasks
        except DatasetError:
            stale = True
        if stale and snap.lerobot_tasks:
            write_parquet_atomic(path, tasks_table(snap.lerobot_tasks))
        elif stale:
            path.unlink()
            removed.append(path)
    return removed


def _check_episode(snap: Snapshot, ep: Episode | EncodedEpisode) -> None:
    if ep.fps != snap.fps:
        raise DatasetError(f"episode fps {ep.fps} differs from dataset fps {snap.fps}")
    sizes = ep.frame_sizes()
    if set(sizes) != set(snap.cameras):
        raise DatasetError(
            f"episode cameras {sorted(sizes)} differ from dataset cameras {sorted(snap.cameras)}"
        )
    for cam, (h, w) in snap.cameras.items():
        if sizes[cam] != (h, w):
            raise DatasetError(
                f"camera {cam!r}: frames are {sizes[cam]}, dataset expects {(h, w)} (height, width)"
            )


def _next_location(snap: Snapshot, prefix: str) -> tuple[int, int]:
    """(chunk, file) after the last committed episode's ``prefix`` file ("data/", ...)."""
    if not snap.episodes:
        return 0, 0
    chunk, file = snap.episodes[-1].location(prefix)
    if file + 1 >= int(snap.info["chunks_size"]):
        return chunk + 1, 0
    return chunk, file + 1


def _referenced(snap: Snapshot) -> set[Path]:
    return {path for row in snap.episodes for path in row.files()}


def _check_unreferenced(path: Path, referenced: set[Path]) -> None:
    if path in referenced:
        raise DatasetError(f"refusing to overwrite {path}: it holds committed episodes")


def _fixed_list(values: NDArray[np.float64], dim: int) -> pa.FixedSizeListArray:
    flat = pa.array(np.ascontiguousarray(values, dtype=np.float32).reshape(-1))
    return pa.FixedSizeListArray.from_arrays(flat, dim)


def _json_default(obj: Any) -> Any:
    """JSON for numpy values in episode metadata."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"{type(obj).__name__} {obj!r} is not JSON-serialisable")


def _call_hook(stage: str, idx: int) -> None:
    if _append_hook is not None:
        _append_hook(stage, idx)
