"""tether.data.stats: meta/stats.json pools every episode as LeRobot expects."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from data_helpers import make_episode
from tether.data import EpisodeDataset


def test_stats_json_aggregates_all_episodes(ds_copy: Path) -> None:
    stats = json.loads((ds_copy / "meta/stats.json").read_text())
    e0, e1 = make_episode(0), make_episode(1)
    keys = {"action", "observation.state", "observation.images.front", "observation.images.wrist",
            "timestamp", "frame_index", "episode_index", "index", "task_index"}  # fmt: skip
    assert set(stats) == keys
    for feat in keys:
        assert {"min", "max", "mean", "std", "count", "q01", "q50", "q99"} <= set(stats[feat])
    actions = np.concatenate([e0.actions, e1.actions]).astype(np.float32).astype(np.float64)
    np.testing.assert_allclose(stats["action"]["mean"], actions.mean(0), atol=1e-9)
    np.testing.assert_allclose(stats["action"]["std"], actions.std(0), atol=1e-9)
    np.testing.assert_allclose(stats["action"]["min"], actions.min(0), atol=1e-9)
    np.testing.assert_allclose(stats["action"]["max"], actions.max(0), atol=1e-9)
    assert stats["action"]["count"] == [len(actions)]
    assert stats["index"]["max"] == [len(actions) - 1]
    img = stats["observation.images.front"]
    for key in ("min", "max", "mean", "std", "q01", "q99"):
        arr = np.asarray(img[key])
        assert arr.shape == (3, 1, 1) and np.all((arr >= 0) & (arr <= 1))
    frames = np.concatenate([e0.frames["front"], e1.frames["front"]]).reshape(-1, 3) / 255.0
    np.testing.assert_allclose(np.asarray(img["mean"]).ravel(), frames.mean(0), atol=1e-9)
    np.testing.assert_allclose(np.asarray(img["std"]).ravel(), frames.std(0), atol=1e-9)
    assert img["count"] == [len(e0) + len(e1)]  # short episodes: every frame sampled
    # what open() recomputes from the episodes metadata equals what append wrote
    again = EpisodeDataset.open(ds_copy).stats()
    for feat in keys:
        for key, value in stats[feat].items():
            np.testing.assert_allclose(again[feat][key], value, atol=1e-12)
