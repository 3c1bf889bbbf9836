"""The LeRobot v3.0 schema tether writes and accepts: paths, features, ``meta/info.json`` and
``meta/tasks.parquet``, and the checks that what is on disk is a tether-readable dataset.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from tether.data.codec import VIDEO_CODEC_NAME, VIDEO_CRF, VIDEO_GOP, VIDEO_PIX_FMT, VIDEO_PRESET
from tether.data.files import read_parquet
from tether.episode import ACTION_DIM, ACTION_NAMES, STATE_DIM, STATE_NAMES
from tether.errors import DatasetError

CODEBASE_VERSION = "v3.0"
DEFAULT_CHUNKS_SIZE = 1000
DATA_FILES_SIZE_IN_MB = 100
VIDEO_FILES_SIZE_IN_MB = 200
INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"
EPISODES_DIR = "meta/episodes"
CHUNK_FILE = "chunk-{chunk_index:03d}/file-{file_index:03d}"
EPISODES_PATH = EPISODES_DIR + "/" + CHUNK_FILE + ".parquet"
DATA_PATH = "data/" + CHUNK_FILE + ".parquet"
VIDEO_PATH = "videos/{video_key}/" + CHUNK_FILE + ".mp4"
IMAGE_KEY_PREFIX = "observation.images."
ACTION_KEY = "action"
STATE_KEY = "observation.state"

DEFAULT_FEATURES: dict[str, dict[str, Any]] = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}
_INFO_KEYS = (
    "codebase_version",
    "fps",
    "features",
    "total_episodes",
    "total_frames",
    "total_tasks",
    "chunks_size",
    "data_path",
)
_CAMERA_RE = re.compile(r"[A-Za-z0-9_\-]+")


def video_key(camera: str) -> str:
    """The LeRobot feature key of a camera's video."""
    return IMAGE_KEY_PREFIX + camera


def new_info(
    fps: int, cameras: dict[str, tuple[int, int]], robot_type: str, chunks_size: int
) -> dict[str, Any]:
    """``meta/info.json`` of an empty dataset; raises :class:`DatasetError` on bad arguments."""
    if isinstance(fps, bool) or not isinstance(fps, int | np.integer) or fps <= 0:
        raise DatasetError(f"fps must be a positive integer, got {fps!r}")
    if int(chunks_size) <= 0:
        raise DatasetError(f"chunks_size must be positive, got {chunks_size}")
    sizes: dict[str, tuple[int, int]] = {}
    for cam, size in cameras.items():
        if not isinstance(cam, str) or not _CAMERA_RE.fullmatch(cam):
            raise DatasetError(f"camera name {cam!r} must be letters, digits, '_' or '-'")
        try:
            h, w = (int(v) for v in size)
        except (TypeError, ValueError) as exc:
            raise DatasetError(f"camera {cam!r}: size must be (height, width)") from exc
        if h <= 0 or w <= 0 or h % 2 or w % 2:
            raise DatasetError(
                f"camera {cam!r}: frame size {h}x{w} must be positive and even (yuv420p)"
            )
        sizes[cam] = (h, w)
    return {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": robot_type,
        "total_episodes": 0,
        "total_frames": 0,
        "total_tasks": 0,
        "chunks_size": int(chunks_size),
        "data_files_size_in_mb": DATA_FILES_SIZE_IN_MB,
        "video_files_size_in_mb": VIDEO_FILES_SIZE_IN_MB,
        "fps": int(fps),
        "splits": {},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH,
        "features": _features(sizes, int(fps)),
    }


def _features(cameras: dict[str, tuple[int, int]], fps: int) -> dict[str, Any]:
    features: dict[str, Any] = {
        ACTION_KEY: {"dtype": "float32", "shape": [ACTION_DIM], "names": list(ACTION_NAMES)},
        STATE_KEY: {"dtype": "float32", "shape": [STATE_DIM], "names": list(STATE_NAMES)},
    }
    for cam, (h, w) in cameras.items():
        features[video_key(cam)] = {
            "dtype": "video",
            "shape": [h, w, 3],
            "names": ["height", "width", "channels"],
            "info": {
                "video.height": h,
                "video.width": w,
                "video.codec": VIDEO_CODEC_NAME,
                "video.pix_fmt": VIDEO_PIX_FMT,
                "video.fps": fps,
                "video.channels": 3,
                "video.g": VIDEO_GOP,
                "video.crf": VIDEO_CRF,
                "video.preset": VIDEO_PRESET,
                "is_depth_map": False,
                "has_audio": False,
            },
        }
    features.update(json.loads(json.dumps(DEFAULT_FEATURES)))
    return features


def read_info(root: Path) -> dict[str, Any]:
    """``meta/info.json`` of ``root``, checked to be a LeRobot v3 info with sane counters."""
    path = root / INFO_PATH
    if not path.is_file():
        raise DatasetError(f"{root} is not a LeRobot dataset: {path} not found")
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"corrupt {path}: {exc}") from exc
    if not isinstance(info, dict):
        raise DatasetError(f"corrupt {path}: expected a JSON object")
    version = info.get("codebase_version")
    if not isinstance(version, str):
        raise DatasetError(f"{path} has no codebase_version; not a LeRobot dataset")
    if not version.startswith("v3."):
        hint = (
            " (convert it with LeRobot's convert_dataset_v21_to_v30 script)"
            if version.startswith("v2")
            else ""
        )
        raise DatasetError(f"{root} is a LeRobot {version} dataset; tether reads v3.0 only{hint}")
    for key in _INFO_KEYS:
        if key not in info:
            raise DatasetError(f"corrupt {path}: missing key {key!r}")
    for key in ("fps", "total_episodes", "total_frames", "total_tasks", "chunks_size"):
        value = info[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise DatasetError(f"corrupt {path}: {key} must be a non-negative integer")
    if info["fps"] == 0 or info["chunks_size"] == 0:
        raise DatasetError(f"corrupt {path}: fps and chunks_size must be positive")
    if not isinstance(info["features"], dict) or not isinstance(info["data_path"], str):
        raise DatasetError(f"corrupt {path}: features must be an object, data_path a string")
    return info


def tether_cameras(info: dict[str, Any], path: Path) -> dict[str, tuple[int, int]]:
    """Check the features are tether's schema; return camera -> (height, width)."""
    features = info["features"]
    for key, dim in ((ACTION_KEY, ACTION_DIM), (STATE_KEY, STATE_DIM)):
        ft = features.get(key)
        if not isinstance(ft, dict) or list(ft.get("shape") or []) != [dim]:
            got = ft.get("shape") if isinstance(ft, dict) else None
            raise DatasetError(
                f"{path}: feature {key!r} must have shape [{dim}] for a tether dataset, got {got}"
            )
    for key in DEFAULT_FEATURES:
        if key not in features:
            raise DatasetError(f"{path}: missing feature {key!r}")
    cameras: dict[str, tuple[int, int]] = {}
    for key, ft in features.items():
        dtype = ft.get("dtype") if isinstance(ft, dict) else None
        if dtype == "image":
            raise DatasetError(
                f"{path}: feature {key!r} stores images in parquet; tether reads video features"
            )
        if dtype != "video":
            continue
        if not key.startswith(IMAGE_KEY_PREFIX):
            raise DatasetError(f"{path}: video feature {key!r} is not observation.images.<cam>")
        shape = list(ft.get("shape") or [])
        names = ft.get("names")
        if names is not None and list(names)[:1] == ["channels"] and len(shape) == 3:
            shape = [shape[1], shape[2], shape[0]]  # channel-first declaration
        if len(shape) != 3 or shape[2] != 3:
            raise DatasetError(f"{path}: video feature {key!r} has shape {shape}, want [h, w, 3]")
        cameras[key[len(IMAGE_KEY_PREFIX) :]] = (int(shape[0]), int(shape[1]))
    if cameras and not isinstance(info.get("video_path"), str):
        raise DatasetError(f"corrupt {path}: video features but no video_path")
    return cameras


def tasks_table(tasks: list[str]) -> pa.Table:
    """``meta/tasks.parquet`` as pandas writes a DataFrame indexed by task (LeRobot reads it so)."""
    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [
            {
                "name": None,
                "field_name": None,
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": {"encoding": "UTF-8"},
            }
        ],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {
                "name": "task",
                "field_name": "task",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": None,
            },
        ],
        "attributes": {},
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    table = pa.table(
        {
            "task_index": pa.array(range(len(tasks)), pa.int64()),
            "task": pa.array(tasks, pa.string()),
        }
    )
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})


def read_tasks(path: Path, total: int | None) -> list[str]:
    """Tasks by task_index; ``total`` drops uncommitted ones and checks none is missing."""
    if not path.is_file():
        raise DatasetError(f"{path} is missing")
    table = read_parquet(path, "tasks file")
    names = table.column_names
    task_col = "task" if "task" in names else None
    if task_col is None and table.schema.pandas_metadata:
        idx_cols = [
            c for c in table.schema.pandas_metadata.get("index_columns", []) if isinstance(c, str)
        ]
        task_col = idx_cols[0] if idx_cols else None
    if task_col is None or "task_index" not in names:
        raise DatasetError(f"{path} must have columns 'task' and 'task_index', has {names}")
    by_index: dict[int, str] = {}
    for t, ti in zip(table[task_col].to_pylist(), table["task_index"].to_pylist(), strict=True):
        if total is None or ti < total:
            by_index[int(ti)] = str(t)
    n = len(by_index) if total is None else total
    if sorted(by_index) != list(range(n)):
        raise DatasetError(f"{path} does not hold task indices 0..{n - 1}")
    return [by_index[i] for i in range(n)]
