"""Episodes without frames in one file: a round trip keeps every array, label and metadata."""

from __future__ import annotations

import numpy as np
import pytest

from data_helpers import make_episode
from tether.data import EpisodeDataset
from tether.data.trajectories import (
    Trajectory,
    dataset_trajectories,
    load_trajectories,
    save_trajectories,
)
from tether.errors import DatasetError


def test_a_round_trip_keeps_actions_states_labels_and_metadata(tmp_path):
    eps = [make_episode(s) for s in range(3)]
    path = save_trajectories([Trajectory(e, {"dataset": "x", "index": i}) for i, e in enumerate(eps)],
                             tmp_path / "t.npz")
    back = load_trajectories(path)
    assert [t.source["index"] for t in back] == [0, 1, 2]
    for e, t in zip(eps, back, strict=True):
        assert t.episode.frames == {}
        np.testing.assert_array_equal(t.episode.actions, e.actions)
        np.testing.assert_array_equal(t.episode.state, e.state)
        got = (t.episode.task, t.episode.instruction, t.episode.success)
        assert got == (e.task, e.instruction, e.success)
        assert t.episode.metadata["seed"] == int(e.metadata["seed"])


def test_a_dataset_gives_its_episodes_by_task_and_label(two_episode_dataset):
    every = dataset_trajectories(two_episode_dataset)
    assert [t.source["index"] for t in every] == [0, 1]
    ds = EpisodeDataset.open(two_episode_dataset)
    wins = dataset_trajectories(two_episode_dataset, successes_only=True)
    assert [t.source["index"] for t in wins] == [i for i in range(len(ds)) if ds.read(i, False).success]
    assert dataset_trajectories(two_episode_dataset, tasks=["no-such-task"]) == []


def test_bad_files_are_named(tmp_path):
    with pytest.raises(DatasetError, match="no such trajectory file"):
        load_trajectories(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(DatasetError, match="not a trajectory file"):
        load_trajectories(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", actions=np.zeros((2, 8)), state=np.zeros((2, 15)),
             offsets=np.array([0, 2]), header=np.array('{"format": "something-else"}'))
    with pytest.raises(DatasetError, match="format"):
        load_trajectories(tmp_path / "other.npz")
    with pytest.raises(DatasetError, match="no episodes"):
        save_trajectories([], tmp_path / "empty.npz")
