"""EpisodeDataset: create/open, round trips, appends from one or two handles."""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq
import pytest

from data_helpers import CAMERAS, FPS, assert_same_episode, make_episode
from tether.data import EpisodeDataset
from tether.errors import DatasetError


def test_round_trip(tmp_path: Path) -> None:
    ds = EpisodeDataset.create(tmp_path / "ds", FPS, CAMERAS)
    ep = make_episode(4)
    assert ds.append(ep) == 0
    assert len(ds) == 1
    assert_same_episode(ds.read(0), ep)
    again = EpisodeDataset.open(tmp_path / "ds")
    assert len(again) == 1 and again.fps == FPS and again.cameras == CAMERAS
    assert again.robot_type == "franka_panda"
    assert_same_episode(again.read(0), ep)
    lite = again.read(0, load_frames=False)
    assert_same_episode(lite, ep, frames=False)
    assert lite.frames["front"].shape == (0, 60, 80, 3)


def test_multiple_episodes_and_tasks(tmp_path: Path) -> None:
    ds = EpisodeDataset.create(tmp_path / "ds", FPS, CAMERAS)
    tasks = ["stack", "push", "stack", "open drawer", "push", "push"]
    eps = [make_episode(i, task=t) for i, t in enumerate(tasks)]
    for e in eps:  # one instruction per task, and a second wording of "push" last
        e.instruction = f"please {e.task}"
    eps[5].instruction = "push it over"
    assert [ds.append(e) for e in eps] == [0, 1, 2, 3, 4, 5]
    ds = EpisodeDataset.open(tmp_path / "ds")
    assert ds.tasks == ["stack", "push", "open drawer"]
    # LeRobot's tasks are the instructions, one task_index per distinct wording
    assert ds.instructions == ["please stack", "please push", "please open drawer", "push it over"]
    assert ds.info["total_tasks"] == 4
    meta = ds.episodes_meta()
    assert [m["index"] for m in meta] == [0, 1, 2, 3, 4, 5]
    assert [m["task"] for m in meta] == tasks
    assert [m["task_index"] for m in meta] == [0, 1, 0, 2, 1, 3]
    assert [m["tasks"] for m in meta] == [[e.instruction] for e in eps]
    assert [m["success"] for m in meta] == [e.success for e in eps]
    assert [m["length"] for m in meta] == [len(e) for e in eps]
    assert meta[3]["instruction"] == "please open drawer" and meta[3]["metadata"]["seed"] == 3
    for got, want in zip(ds, eps, strict=True):
        assert_same_episode(got, want)
    # per-frame columns: global index runs on across episodes, task_index follows tasks.parquet
    start = 0
    for i, e in enumerate(eps):
        t = pq.read_table(tmp_path / f"ds/data/chunk-000/file-{i:03d}.parquet")
        assert t["index"].to_pylist() == list(range(start, start + len(e)))
        assert set(t["task_index"].to_pylist()) == {meta[i]["task_index"]}
        start += len(e)
    assert ds.total_frames == start


def test_append_rejects_mismatching_episodes(ds_copy: Path) -> None:
    ds = EpisodeDataset.open(ds_copy)
    ep = make_episode(5)
    bad_fps = make_episode(5)
    bad_fps.fps = 30
    with pytest.raises(DatasetError, match="fps"):
        ds.append(bad_fps)
    one_cam = make_episode(5)
    del one_cam.frames["wrist"], one_cam.calibration["wrist"]
    with pytest.raises(DatasetError, match="cameras"):
        ds.append(one_cam)
    small = make_episode(5)
    small.frames["front"] = small.frames["front"][:, :40]
    with pytest.raises(DatasetError, match="front"):
        ds.append(small)
    unserialisable = make_episode(5)
    unserialisable.metadata["thing"] = object()
    with pytest.raises(DatasetError, match="JSON"):
        ds.append(unserialisable)
    assert len(ds) == 2 and len(EpisodeDataset.open(ds_copy)) == 2
    assert ds.append(ep) == 2


def test_two_handles_append_without_duplicates(ds_copy: Path) -> None:
    a, b = EpisodeDataset.open(ds_copy), EpisodeDataset.open(ds_copy)
    assert a.append(make_episode(2)) == 2
    assert b.append(make_episode(3, task="new task")) == 3  # b notices a's commit
    assert a.append(make_episode(4, task="new task")) == 4
    ds = EpisodeDataset.open(ds_copy)
    assert [m["index"] for m in ds.episodes_meta()] == [0, 1, 2, 3, 4]
    assert ds.tasks == ["task-0", "task-1", "task-2", "new task"]
    assert_same_episode(ds.read(3), make_episode(3, task="new task"))


def test_create_rejects_bad_arguments(tmp_path: Path, ds_copy: Path) -> None:
    with pytest.raises(DatasetError, match="not empty"):
        EpisodeDataset.create(ds_copy, FPS, CAMERAS)
    with pytest.raises(DatasetError, match="even"):
        EpisodeDataset.create(tmp_path / "odd", FPS, {"front": (61, 80)})
    with pytest.raises(DatasetError, match="camera name"):
        EpisodeDataset.create(tmp_path / "name", FPS, {"front/left": (60, 80)})
    with pytest.raises(DatasetError, match="fps"):
        EpisodeDataset.create(tmp_path / "fps", 0, CAMERAS)


def test_open_missing_or_foreign_directories(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="does not exist"):
        EpisodeDataset.open(tmp_path / "nope")
    (tmp_path / "file").write_text("x")
    with pytest.raises(DatasetError, match="not a directory"):
        EpisodeDataset.open(tmp_path / "file")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="not a LeRobot dataset"):
        EpisodeDataset.open(tmp_path / "empty")


def test_unjudged_episodes_keep_their_none_beside_judged_ones(tmp_path: Path) -> None:
    """A rollout nobody could judge is stored as unjudged (None), not as a failure."""
    ds = EpisodeDataset.create(tmp_path / "ds", FPS, CAMERAS)
    flags = [None, True, False, None]
    for i, flag in enumerate(flags):
        ep = make_episode(i)
        ep.success = flag
        ds.append(ep)
    again = EpisodeDataset.open(tmp_path / "ds")
    assert [m["success"] for m in again.episodes_meta()] == flags
    assert [again.read(i, load_frames=False).success for i in range(len(flags))] == flags
