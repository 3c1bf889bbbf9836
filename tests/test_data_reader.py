"""tether.data.reader: frames on demand, LeRobot-style shared files, damaged files named."""

from __future__ import annotations

import json
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from data_helpers import CAMERAS, FPS, FRAME_TOLERANCE, assert_same_episode, make_episode, want_no_meta
from tether.data import EpisodeDataset
from tether.data.schema import tasks_table
from tether.errors import DatasetError


def test_read_frames_decodes_only_what_is_asked(ds_copy: Path) -> None:
    ds = EpisodeDataset.open(ds_copy)
    full = ds.read_frames(1, "front")
    assert full.shape == (len(make_episode(1)), 60, 80, 3)
    np.testing.assert_array_equal(ds.read_frames(1, "front", [0])[0], full[0])
    np.testing.assert_array_equal(ds.read_frames(1, "front", [7, 2, 7]), full[[7, 2, 7]])
    np.testing.assert_array_equal(ds.read_frames(1, "observation.images.front", [-1]), full[-1:])
    assert ds.read_frames(1, "wrist", []).shape == (0, 48, 64, 3)
    with pytest.raises(IndexError):
        ds.read_frames(1, "front", [len(full)])
    with pytest.raises(KeyError, match="front"):
        ds.read_frames(1, "side")
    with pytest.raises(IndexError):
        ds.read(2)


def _merge_into_shared_files(root: Path) -> None:
    """Rewrite a tether dataset the way LeRobot stores it: every episode in file-000."""
    ds = EpisodeDataset.open(root)
    n = len(ds)
    frames = {cam: [ds.read_frames(i, cam) for i in range(n)] for cam in CAMERAS}
    tables = [pq.read_table(root / f"data/chunk-000/file-{i:03d}.parquet") for i in range(n)]
    rows = [
        pq.read_table(root / f"meta/episodes/chunk-000/file-{i:03d}.parquet").to_pylist()[0]
        for i in range(n)
    ]
    for i in range(n):
        (root / f"data/chunk-000/file-{i:03d}.parquet").unlink()
        (root / f"meta/episodes/chunk-000/file-{i:03d}.parquet").unlink()
        for cam in CAMERAS:
            (root / f"videos/observation.images.{cam}/chunk-000/file-{i:03d}.mp4").unlink()
    pq.write_table(pa.concat_tables(tables), root / "data/chunk-000/file-000.parquet")
    for cam, (h, w) in CAMERAS.items():
        key = f"observation.images.{cam}"
        writer = imageio_ffmpeg.write_frames(
            str(root / f"videos/{key}/chunk-000/file-000.mp4"), (w, h), fps=FPS,
            codec="libx264", quality=None, macro_block_size=2, ffmpeg_log_level="error",
            output_params=["-crf", "10", "-g", "4"],
        )  # fmt: skip
        writer.send(None)
        for fr in np.concatenate(frames[cam]):
            writer.send(np.ascontiguousarray(fr))
        writer.close()
        t = 0.0
        for row, ep_frames in zip(rows, frames[cam], strict=True):
            row[f"videos/{key}/file_index"] = 0
            row[f"videos/{key}/from_timestamp"] = t
            t += len(ep_frames) / FPS
            row[f"videos/{key}/to_timestamp"] = t
    for row in rows:
        row["data/file_index"] = 0
        row["meta/episodes/file_index"] = 0
        del row["tether/metadata"]  # LeRobot does not write tether's columns
    pq.write_table(pa.Table.from_pylist(rows), root / "meta/episodes/chunk-000/file-000.parquet")


def test_reads_files_holding_several_episodes(ds_copy: Path) -> None:
    ds = EpisodeDataset.open(ds_copy)
    ds.append(make_episode(2))
    before = [ds.read_frames(i, "front") for i in range(3)]
    _merge_into_shared_files(ds_copy)
    ds = EpisodeDataset.open(ds_copy)
    assert len(ds) == 3
    for i in range(3):
        got = ds.read(i)
        want = make_episode(i)
        want.metadata = {}
        assert_same_episode(got, want)
        assert np.abs(got.frames["front"].astype(int) - before[i]).mean() < FRAME_TOLERANCE
        full = got.frames["wrist"]
        np.testing.assert_array_equal(ds.read_frames(i, "wrist", [3, 0, len(full) - 1]),
                                      full[[3, 0, len(full) - 1]])  # fmt: skip
    assert ds.append(make_episode(3)) == 3  # goes to file-001 after the shared file-000
    assert (ds_copy / "data/chunk-000/file-001.parquet").is_file()
    again = EpisodeDataset.open(ds_copy)
    assert_same_episode(again.read(3), make_episode(3))
    assert_same_episode(again.read(1, load_frames=False), want_no_meta(1), frames=False)


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def test_truncated_episode_metadata(ds_copy: Path) -> None:
    _truncate(ds_copy / "meta/episodes/chunk-000/file-001.parquet")
    with pytest.raises(DatasetError, match=r"corrupt episode metadata file .*file-001\.parquet"):
        EpisodeDataset.open(ds_copy)


def test_truncated_data_file(ds_copy: Path) -> None:
    _truncate(ds_copy / "data/chunk-000/file-001.parquet")
    ds = EpisodeDataset.open(ds_copy)  # only episode 1 is damaged
    assert_same_episode(ds.read(0), make_episode(0))
    with pytest.raises(DatasetError, match=r"corrupt data file .*data/chunk-000/file-001"):
        ds.read(1)


def test_missing_or_truncated_video(ds_copy: Path) -> None:
    video = ds_copy / "videos/observation.images.wrist/chunk-000/file-001.mp4"
    original = video.read_bytes()
    video.unlink()
    with pytest.raises(DatasetError, match=r"episode 1: file .*wrist/chunk-000/file-001\.mp4"):
        EpisodeDataset.open(ds_copy)
    video.write_bytes(original[: len(original) // 3])
    ds = EpisodeDataset.open(ds_copy)
    with pytest.raises(DatasetError, match=r"wrist/chunk-000/file-001\.mp4"):
        ds.read(1)


# ---------------------------------------------------------------------- datasets of older tether


def _rewrite_with_task_names(root: Path) -> None:
    """Rewrite a dataset the way tether wrote it before ``tether/task``: task names as LeRobot
    tasks (tasks.parquet, the episodes' ``tasks``, per-frame ``task_index``)."""
    meta = EpisodeDataset.open(root).episodes_meta()
    names = list(dict.fromkeys(m["task"] for m in meta))
    for i, m in enumerate(meta):
        path = root / f"meta/episodes/chunk-000/file-{i:03d}.parquet"
        rows = pq.read_table(path).to_pylist()
        for row in rows:
            row["tasks"] = [row.pop("tether/task")]
        pq.write_table(pa.Table.from_pylist(rows), path)
        path = root / f"data/chunk-000/file-{i:03d}.parquet"
        data = pq.read_table(path)
        col = data.column_names.index("task_index")
        data = data.set_column(col, "task_index", pa.array([names.index(m["task"])] * len(data), pa.int64()))
        pq.write_table(data, path)
    pq.write_table(tasks_table(names), root / "meta/tasks.parquet")
    info = json.loads((root / "meta/info.json").read_text())
    info["total_tasks"] = len(names)
    (root / "meta/info.json").write_text(json.dumps(info))


def test_datasets_with_task_names_as_lerobot_tasks_read_and_extend(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    ds = EpisodeDataset.create(root, FPS, CAMERAS)
    eps = [make_episode(s) for s in (0, 1, 3)]  # tasks task-0, task-1, task-0
    for e in eps:
        ds.append(e)
    _rewrite_with_task_names(root)
    assert pq.read_table(root / "meta/tasks.parquet")["task"].to_pylist() == ["task-0", "task-1"]
    old = EpisodeDataset.open(root)
    assert old.tasks == ["task-0", "task-1"] and old.instructions == ["task-0", "task-1"]
    meta = old.episodes_meta()
    assert [m["task"] for m in meta] == ["task-0", "task-1", "task-0"]
    assert [m["task_index"] for m in meta] == [0, 1, 0]
    assert [m["instruction"] for m in meta] == [e.instruction for e in eps]
    for i, e in enumerate(eps):
        assert_same_episode(old.read(i), e)  # task name and instruction as written
    # appends keep the layout, so every episodes file has the same columns (LeRobot needs it)
    extra = make_episode(2)
    assert old.append(extra) == 3
    again = EpisodeDataset.open(root)
    assert again.instructions == again.tasks == ["task-0", "task-1", "task-2"]
    assert_same_episode(again.read(3), extra)
    assert set(pq.read_table(root / "data/chunk-000/file-003.parquet")["task_index"].to_pylist()) == {2}
    schemas = [pq.read_schema(p) for p in sorted((root / "meta/episodes").rglob("*.parquet"))]
    assert len(schemas) == 4 and "tether/task" not in schemas[0].names
    assert all(s.names == schemas[0].names for s in schemas)
