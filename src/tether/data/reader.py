"""Reading what is committed: the episodes metadata, an episode's rows, its video frames.

Only episodes below ``total_episodes`` of ``meta/info.json`` exist (the commit point, see
:mod:`tether.data.writer`); files of later episodes are a killed writer's leftovers and are not
read. Files may hold several episodes, as LeRobot writes them.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from numpy.typing import NDArray

from tether.data.codec import decode_video
from tether.data.files import read_parquet
from tether.data.schema import (
    ACTION_KEY,
    EPISODES_DIR,
    IMAGE_KEY_PREFIX,
    INFO_PATH,
    STATE_KEY,
    TASKS_PATH,
    read_info,
    read_tasks,
    tether_cameras,
    video_key,
)
from tether.data.stats import Stats, stats_from_rows
from tether.episode import ACTION_DIM, STATE_DIM, Episode
from tether.errors import CalibrationError, DatasetError, EpisodeError
from tether.geometry import CameraCalibration

# Episode metadata LeRobot has no column for. TASK_COLUMN holds tether's task name (slug); the
# LeRobot task string (``tasks``, meta/tasks.parquet) is the natural-language instruction.
# Datasets written before TASK_COLUMN existed have the slug as LeRobot task string.
SUCCESS_COLUMN = "tether/success"
TASK_COLUMN = "tether/task"
INSTRUCTION_COLUMN = "tether/instruction"
CALIBRATION_COLUMN = "tether/calibration"
METADATA_COLUMN = "tether/metadata"


@dataclass(frozen=True)
class EpisodeRow:
    """One committed row of ``meta/episodes``: its columns as stored and the files they name."""

    columns: dict[str, Any]
    meta_path: Path
    data_path: Path
    video_paths: dict[str, Path]  # video feature key -> mp4 holding the episode's frames

    @property
    def index(self) -> int:
        return int(self.columns["episode_index"])

    @property
    def length(self) -> int:
        return int(self.columns["length"])

    @property
    def tasks(self) -> list[str]:
        """The LeRobot task strings of the episode."""
        return list(self.columns["tasks"])

    @property
    def lerobot_task(self) -> str:
        tasks = self.columns["tasks"]
        return tasks[0] if tasks else ""

    @property
    def task(self) -> str:
        """tether's task name; the LeRobot task string in datasets without ``tether/task``."""
        return self.columns.get(TASK_COLUMN) or self.lerobot_task

    @property
    def instruction(self) -> str:
        return self.columns.get(INSTRUCTION_COLUMN) or self.lerobot_task

    @property
    def slug_is_lerobot_task(self) -> bool:
        """Written by tether before the instruction became the LeRobot task string."""
        return INSTRUCTION_COLUMN in self.columns and TASK_COLUMN not in self.columns

    def location(self, prefix: str) -> tuple[int, int]:
        """(chunk, file) of the episode's ``prefix`` file: "data/", "meta/episodes/", ..."""
        return int(self.columns[prefix + "chunk_index"]), int(self.columns[prefix + "file_index"])

    def files(self) -> list[Path]:
        return [self.data_path, self.meta_path, *self.video_paths.values()]

    def json_column(self, name: str, default: Any) -> Any:
        """A JSON ``tether/*`` column decoded; corrupt JSON is a :class:`DatasetError`."""
        text = self.columns.get(name)
        if text is None:
            return default
        try:
            return json.loads(text)
        except (TypeError, json.JSONDecodeError) as exc:
            raise DatasetError(
                f"episode {self.columns.get('episode_index')}: corrupt {name} in "
                f"{self.meta_path}: {exc}"
            ) from exc


@dataclass(frozen=True)
class Snapshot:
    """A dataset's committed state as one read of its files saw it."""

    root: Path
    info: dict[str, Any]
    cameras: dict[str, tuple[int, int]]  # camera -> (height, width)
    lerobot_tasks: list[str]  # meta/tasks.parquet: LeRobot task strings by task_index
    episodes: tuple[EpisodeRow, ...] = ()
    stats: Stats = field(default_factory=dict)

    @property
    def fps(self) -> int:
        return int(self.info["fps"])

    @property
    def tasks(self) -> list[str]:
        """tether task names in order of first appearance."""
        return list(dict.fromkeys(r.task for r in self.episodes))

    @property
    def slug_tasks(self) -> bool:
        """Whether LeRobot task strings are tether task names (datasets of older tether)."""
        return bool(self.episodes) and self.episodes[0].slug_is_lerobot_task

    def row(self, i: int) -> EpisodeRow:
        n = len(self.episodes)
        if not -n <= i < n:
            raise IndexError(f"episode {i} out of range; dataset has {n} episodes")
        return self.episodes[i % n]


def load(root: Path) -> Snapshot:
    """Read and check the committed state of the dataset at ``root``."""
    if not root.exists():
        raise DatasetError(f"dataset directory {root} does not exist")
    if not root.is_dir():
        raise DatasetError(f"dataset path {root} is not a directory")
    info = read_info(root)
    cameras = tether_cameras(info, root / INFO_PATH)
    total = info["total_episodes"]
    tasks = read_tasks(root / TASKS_PATH, info["total_tasks"]) if info["total_tasks"] else []
    rows = _load_episode_rows(root, info, cameras, total)
    frames = sum(r.length for r in rows)
    if frames != info["total_frames"]:
        raise DatasetError(
            f"{root / INFO_PATH} says total_frames={info['total_frames']} but the committed "
            f"episodes hold {frames} frames"
        )
    for r in rows:
        for path in (r.data_path, *r.video_paths.values()):
            if not path.is_file():
                raise DatasetError(f"episode {r.index}: file {path} is missing")
    return Snapshot(root, info, cameras, tasks, tuple(rows), stats_from_rows([r.columns for r in rows]))


def refreshed(snap: Snapshot) -> Snapshot:
    """``snap``, reloaded if another writer committed since it was read."""
    info = read_info(snap.root)
    if (info["total_episodes"], info["total_tasks"]) != (
        snap.info["total_episodes"],
        snap.info["total_tasks"],
    ):
        return load(snap.root)
    return snap


def _load_episode_rows(
    root: Path, info: dict[str, Any], cameras: dict[str, tuple[int, int]], total: int
) -> list[EpisodeRow]:
    """Rows of episodes 0..total-1, reading meta files in order until all are found."""
    found: dict[int, EpisodeRow] = {}
    meta_dir = root / EPISODES_DIR
    files = sorted(meta_dir.glob("chunk-*/file-*.parquet")) if meta_dir.is_dir() else []
    for path in files:
        if len(found) == total:
            break  # the rest can only be uncommitted leftovers
        table = read_parquet(path, "episode metadata file")
        for raw in table.to_pylist():
            idx = raw.get("episode_index")
            if not isinstance(idx, int):
                raise DatasetError(f"episode metadata file {path} has no episode_index")
            if idx >= total:
                continue
            if idx in found:
                raise DatasetError(f"episode {idx} appears twice in {meta_dir}")
            found[idx] = episode_row(raw, path, root, info, cameras)
    missing = sorted(set(range(total)) - set(found))
    if missing:
        shown = ", ".join(map(str, missing[:10])) + (" ..." if len(missing) > 10 else "")
        raise DatasetError(
            f"{root / INFO_PATH} says total_episodes={total} but {meta_dir} has no "
            f"metadata for episode(s) {shown}"
        )
    rows = [found[i] for i in range(total)]
    expected = 0
    for r in rows:
        span = (r.columns["dataset_from_index"], r.columns["dataset_to_index"])
        if span != (expected, expected + r.length):
            raise DatasetError(
                f"episode {r.index} in {r.meta_path} covers frames "
                f"[{span[0]}, {span[1]}) but should cover [{expected}, {expected + r.length})"
            )
        expected += r.length
    return rows


def episode_row(
    raw: dict[str, Any],
    meta_path: Path,
    root: Path,
    info: dict[str, Any],
    cameras: dict[str, tuple[int, int]],
) -> EpisodeRow:
    """Check one episode-metadata row and resolve its file paths."""
    required = [
        "tasks",
        "length",
        "data/chunk_index",
        "data/file_index",
        "dataset_from_index",
        "dataset_to_index",
    ]
    for cam in cameras:
        key = video_key(cam)
        required += [
            f"videos/{key}/{c}" for c in ("chunk_index", "file_index", "from_timestamp", "to_timestamp")
        ]
    for col in required:
        if raw.get(col) is None:
            raise DatasetError(f"episode {raw.get('episode_index')} in {meta_path} lacks column {col!r}")
    columns = dict(raw)
    columns["tasks"] = list(raw["tasks"]) if isinstance(raw["tasks"], list) else [raw["tasks"]]
    try:
        data_path = root / info["data_path"].format(
            chunk_index=int(raw["data/chunk_index"]), file_index=int(raw["data/file_index"])
        )
        video_paths = {}
        for cam in cameras:
            key = video_key(cam)
            video_paths[key] = root / info["video_path"].format(
                video_key=key,
                chunk_index=int(raw[f"videos/{key}/chunk_index"]),
                file_index=int(raw[f"videos/{key}/file_index"]),
            )
    except (KeyError, IndexError, ValueError, TypeError) as exc:
        raise DatasetError(
            f"episode {raw.get('episode_index')} in {meta_path}: cannot resolve its files "
            f"with data_path/video_path of {root / INFO_PATH}: {exc!r}"
        ) from exc
    chunk, file = _chunk_file(meta_path)
    columns.setdefault("meta/episodes/chunk_index", chunk)
    columns.setdefault("meta/episodes/file_index", file)
    return EpisodeRow(columns, meta_path, data_path, video_paths)


def _chunk_file(path: Path) -> tuple[int, int]:
    try:
        return int(path.parent.name.split("-")[1]), int(path.stem.split("-")[1])
    except (IndexError, ValueError):
        return 0, 0


def summary(snap: Snapshot, row: EpisodeRow) -> dict[str, Any]:
    """What ``EpisodeDataset.episodes_meta`` lists for one episode."""
    lerobot_task = row.lerobot_task
    return {
        "index": row.columns["episode_index"],
        "task": row.task,
        "task_index": (
            snap.lerobot_tasks.index(lerobot_task) if lerobot_task in snap.lerobot_tasks else None
        ),
        "tasks": row.tasks,
        "instruction": row.instruction,
        "length": row.columns["length"],
        "success": row.columns.get(SUCCESS_COLUMN),
        "metadata": row.json_column(METADATA_COLUMN, {}),
        "dataset_from_index": row.columns["dataset_from_index"],
        "dataset_to_index": row.columns["dataset_to_index"],
    }


def read_episode(snap: Snapshot, i: int, load_frames: bool = True) -> Episode:
    """Episode ``i``; without frames its frames are empty ``(0, H, W, 3)`` arrays."""
    row = snap.row(i)
    n = row.length
    table = _episode_table(row)
    actions = _vector_column(table, ACTION_KEY, ACTION_DIM, row.data_path)
    state = _vector_column(table, STATE_KEY, STATE_DIM, row.data_path)
    frames: dict[str, NDArray[np.uint8]] = {}
    for cam, (h, w) in snap.cameras.items():
        frames[cam] = read_frames(snap, i, cam) if load_frames else np.zeros((0, h, w, 3), np.uint8)
    calib_raw = row.json_column(CALIBRATION_COLUMN, {})
    try:
        calibration = {cam: CameraCalibration.from_dict(d) for cam, d in calib_raw.items()}
    except (CalibrationError, AttributeError) as exc:
        raise DatasetError(
            f"episode {row.index}: bad {CALIBRATION_COLUMN} in {row.meta_path}: {exc}"
        ) from exc
    # Episode.validate wants one frame per row; without frames, validate against tiny
    # stand-ins and swap the empty arrays in afterwards.
    init_frames = (
        frames if load_frames else {cam: np.zeros((n, 1, 1, 3), np.uint8) for cam in snap.cameras}
    )
    try:
        ep = Episode(
            task=row.task,
            instruction=row.instruction,
            fps=snap.fps,
            frames=init_frames,
            actions=actions,
            state=state,
            calibration=calibration,
            success=None if row.columns.get(SUCCESS_COLUMN) is None else bool(row.columns[SUCCESS_COLUMN]),
            metadata=row.json_column(METADATA_COLUMN, {}),
        )
    except EpisodeError as exc:
        raise DatasetError(f"episode {row.index} is inconsistent: {exc}") from exc
    ep.frames = frames
    return ep


def read_frames(
    snap: Snapshot, i: int, camera: str, indices: Sequence[int] | NDArray[np.integer] | None = None
) -> NDArray[np.uint8]:
    """Decode frames of one camera of episode ``i``: all, or only ``indices`` (in that order)."""
    row = snap.row(i)
    cam = camera[len(IMAGE_KEY_PREFIX) :] if camera.startswith(IMAGE_KEY_PREFIX) else camera
    if cam not in snap.cameras:
        raise KeyError(f"no camera {camera!r}; dataset cameras: {list(snap.cameras)}")
    n = row.length
    if indices is None:
        want = np.arange(n)
    else:
        want = np.asarray(indices, dtype=np.int64).reshape(-1)
        want = np.where(want < 0, want + n, want)
        if want.size and (want.min() < 0 or want.max() >= n):
            raise IndexError(f"frame indices {list(indices)} out of range for {n} frames")
    h, w = snap.cameras[cam]
    if want.size == 0:
        return np.zeros((0, h, w, 3), np.uint8)
    key = video_key(cam)
    first, last = int(want.min()), int(want.max())
    start_s = float(row.columns[f"videos/{key}/from_timestamp"]) + first / snap.fps
    decoded = decode_video(row.video_paths[key], last - first + 1, start_s, snap.fps, (h, w))
    return decoded[want - first]


def _episode_table(row: EpisodeRow) -> pa.Table:
    """The data rows of one episode, also from files holding several episodes."""
    path = row.data_path
    columns = [ACTION_KEY, STATE_KEY, "episode_index", "frame_index"]
    table = read_parquet(path, "data file", columns=columns)
    # Filter after reading: pushdown filters would make a missing column a silent empty read.
    table = table.filter(pc.equal(table["episode_index"], row.columns["episode_index"]))
    table = table.sort_by("frame_index")
    if table.num_rows != row.length:
        raise DatasetError(
            f"data file {path} has {table.num_rows} rows for episode "
            f"{row.index}, episode metadata says {row.length}"
        )
    return table


def _vector_column(table: pa.Table, name: str, dim: int, path: Path) -> NDArray[np.float64]:
    col = table[name].combine_chunks()
    lists = (pa.types.is_list, pa.types.is_fixed_size_list, pa.types.is_large_list)
    if col.null_count or not any(is_list(col.type) for is_list in lists):
        raise DatasetError(f"data file {path}: column {name!r} must be non-null lists")
    flat = np.asarray(col.flatten().to_numpy(zero_copy_only=False), dtype=np.float64)
    if flat.size != len(col) * dim:
        raise DatasetError(f"data file {path}: column {name!r} rows are not of length {dim}")
    return flat.reshape(len(col), dim)
