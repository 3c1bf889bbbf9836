"""tether.data.schema: the files match LeRobot v3.0; bad info.json and tasks files are named."""

from __future__ import annotations

import json
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from data_helpers import FPS, make_episode
from tether.data import EpisodeDataset
from tether.episode import ACTION_NAMES, STATE_NAMES
from tether.errors import DatasetError
from tether.geometry import CameraCalibration


def test_layout_matches_lerobot_v3(ds_copy: Path) -> None:
    info = json.loads((ds_copy / "meta/info.json").read_text())
    assert set(info) == {
        "codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks",
        "chunks_size", "data_files_size_in_mb", "video_files_size_in_mb", "fps", "splits",
        "data_path", "video_path", "features",
    }  # fmt: skip
    e0, e1 = make_episode(0), make_episode(1)
    assert info["codebase_version"] == "v3.0"
    assert info["total_episodes"] == 2 and info["total_tasks"] == 2
    assert info["total_frames"] == len(e0) + len(e1)
    assert info["chunks_size"] == 1000 and info["fps"] == FPS
    assert info["splits"] == {"train": "0:2"}
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert (
        info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    )
    feats = info["features"]
    assert feats["action"] == {"dtype": "float32", "shape": [8], "names": list(ACTION_NAMES)}
    assert feats["observation.state"] == {
        "dtype": "float32", "shape": [15], "names": list(STATE_NAMES)
    }  # fmt: skip
    cam = feats["observation.images.front"]
    assert cam["dtype"] == "video" and cam["shape"] == [60, 80, 3]
    assert cam["names"] == ["height", "width", "channels"]
    assert cam["info"]["video.codec"] == "h264" and cam["info"]["video.pix_fmt"] == "yuv420p"
    assert cam["info"]["video.fps"] == FPS and cam["info"]["video.height"] == 60
    for key, dtype in [
        ("timestamp", "float32"),
        ("frame_index", "int64"),
        ("episode_index", "int64"),
        ("index", "int64"),
        ("task_index", "int64"),
    ]:
        assert feats[key] == {"dtype": dtype, "shape": [1], "names": None}

    # per-frame data
    data = pq.read_table(ds_copy / "data/chunk-000/file-001.parquet")
    assert data.column_names == [
        "action", "observation.state", "timestamp", "frame_index", "episode_index", "index",
        "task_index",
    ]  # fmt: skip
    assert data.schema.field("action").type == pa.list_(pa.float32(), 8)
    assert data.schema.field("observation.state").type == pa.list_(pa.float32(), 15)
    assert data.schema.field("timestamp").type == pa.float32()
    np.testing.assert_allclose(data["timestamp"].to_numpy(), np.arange(len(e1)) / FPS, atol=1e-6)
    assert data["episode_index"].to_pylist() == [1] * len(e1)

    # tasks: a pandas-style frame indexed by task, the task being the instruction; LeRobot
    # gives each frame the task in row ``task_index`` of this frame (``tasks.iloc[i].name``)
    tasks = pq.read_table(ds_copy / "meta/tasks.parquet")
    assert tasks.to_pydict() == {"task_index": [0, 1], "task": [e0.instruction, e1.instruction]}
    assert tasks.schema.pandas_metadata["index_columns"] == ["task"]
    frame_tasks = {tasks["task"][i].as_py() for i in data["task_index"].to_pylist()}
    assert frame_tasks == {"please do thing 1"} and e1.task == "task-1"

    # episodes metadata
    row = pq.read_table(ds_copy / "meta/episodes/chunk-000/file-001.parquet").to_pylist()
    assert len(row) == 1
    row = row[0]
    assert row["episode_index"] == 1 and row["tasks"] == [e1.instruction] and row["length"] == len(e1)
    assert row["tether/task"] == "task-1"
    assert (row["data/chunk_index"], row["data/file_index"]) == (0, 1)
    assert (row["dataset_from_index"], row["dataset_to_index"]) == (len(e0), len(e0) + len(e1))
    assert (row["meta/episodes/chunk_index"], row["meta/episodes/file_index"]) == (0, 1)
    for key in ("observation.images.front", "observation.images.wrist"):
        assert row[f"videos/{key}/chunk_index"] == 0 and row[f"videos/{key}/file_index"] == 1
        assert row[f"videos/{key}/from_timestamp"] == 0.0
        assert row[f"videos/{key}/to_timestamp"] == pytest.approx(len(e1) / FPS)
        assert (ds_copy / f"videos/{key}/chunk-000/file-001.mp4").is_file()
    assert row["tether/success"] is False and row["tether/instruction"] == e1.instruction
    calib = json.loads(row["tether/calibration"])
    assert CameraCalibration.from_dict(calib["wrist"]).width == 64
    assert json.loads(row["tether/metadata"])["ids"] == [0, 1, 2]
    assert np.asarray(row["stats/observation.images.front/mean"]).shape == (3, 1, 1)
    assert row["stats/action/count"] == [len(e1)]

    # video stream
    reader = imageio_ffmpeg.read_frames(
        str(ds_copy / "videos/observation.images.wrist/chunk-000/file-000.mp4")
    )
    meta = next(reader)
    reader.close()
    assert meta["codec"] == "h264" and tuple(meta["size"]) == (64, 48)
    assert meta["fps"] == FPS


def _edit_info(root: Path, **changes: object) -> None:
    path = root / "meta/info.json"
    info = json.loads(path.read_text())
    info.update(changes)
    path.write_text(json.dumps(info))


def test_open_bad_info_json(ds_copy: Path) -> None:
    info = ds_copy / "meta/info.json"
    original = info.read_bytes()
    info.write_bytes(bytes(range(256)))
    with pytest.raises(DatasetError, match=r"corrupt .*info\.json"):
        EpisodeDataset.open(ds_copy)
    info.write_text('{"hello": "world"}')
    with pytest.raises(DatasetError, match="codebase_version"):
        EpisodeDataset.open(ds_copy)
    info.write_bytes(original)
    _edit_info(ds_copy, codebase_version="v2.1")
    with pytest.raises(DatasetError, match=r"v2\.1.*v3\.0"):
        EpisodeDataset.open(ds_copy)
    info.write_bytes(original)
    _edit_info(ds_copy, total_episodes=3)
    with pytest.raises(DatasetError, match=r"total_episodes=3.*episode\(s\) 2"):
        EpisodeDataset.open(ds_copy)
    info.write_bytes(original)
    _edit_info(ds_copy, total_frames=5)
    with pytest.raises(DatasetError, match="total_frames"):
        EpisodeDataset.open(ds_copy)
    info.write_bytes(original)
    feats = json.loads(original)["features"]
    feats["action"]["shape"] = [6]
    _edit_info(ds_copy, features=feats)
    with pytest.raises(DatasetError, match="'action' must have shape"):
        EpisodeDataset.open(ds_copy)


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def test_truncated_tasks_file(ds_copy: Path) -> None:
    _truncate(ds_copy / "meta/tasks.parquet")
    with pytest.raises(DatasetError, match=r"tasks\.parquet"):
        EpisodeDataset.open(ds_copy)
