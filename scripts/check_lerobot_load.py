"""Load tether datasets the way LeRobot v3.0 loads them, without LeRobot (which needs its own torch).

Run with an interpreter that has pandas and Hugging Face ``datasets`` (not tether's venv):

    python scripts/check_lerobot_load.py DATASET_ROOT [DATASET_ROOT ...]

Mirrors LeRobot's metadata and frame loading: ``meta/info.json``; ``pd.read_parquet`` of
``meta/tasks.parquet`` (a frame indexed by task string); every ``meta/episodes/*/*.parquet``
as one ``datasets.Dataset`` (both ``Dataset.from_parquet(paths)`` and a concatenation of one
per file, as older LeRobot does: episode files must share their columns); the data files with
the features LeRobot derives from info.json; and the per-frame task string LeRobot hands
policies, ``tasks.iloc[task_index].name``, checked against each episode's ``tasks`` and, where
tether wrote ``tether/task``, its ``tether/instruction``.
Exits non-zero on the first mismatch. Does not decode video.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import datasets
import pandas as pd


def _hf_features(info: dict) -> datasets.Features:
    feats = {}
    for key, ft in info["features"].items():
        if ft["dtype"] in ("video", "image"):
            continue
        shape = list(ft["shape"])
        value = datasets.Value(ft["dtype"])
        feats[key] = value if shape == [1] else datasets.List(value, length=shape[0])
    return datasets.Features(feats)


def check(root: Path) -> str:
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0", info["codebase_version"]
    tasks = pd.read_parquet(root / "meta/tasks.parquet")
    assert tasks.index.name == "task", tasks.index.name
    assert list(tasks["task_index"]) == list(range(len(tasks))) == list(range(info["total_tasks"]))
    meta_paths = sorted(str(p) for p in (root / "meta/episodes").glob("*/*.parquet"))
    episodes = datasets.Dataset.from_parquet(meta_paths)
    older = datasets.concatenate_datasets([datasets.Dataset.from_parquet(p) for p in meta_paths])
    assert older.column_names == episodes.column_names
    episodes = episodes.select_columns([c for c in episodes.column_names if not c.startswith("stats/")])
    assert len(episodes) == info["total_episodes"]
    data_paths = sorted(str(p) for p in (root / "data").glob("*/*.parquet"))
    frames = datasets.Dataset.from_parquet(data_paths, features=_hf_features(info))
    assert len(frames) == info["total_frames"]
    by_episode = {row["episode_index"]: row for row in episodes}
    for ep_idx, ti in zip(frames["episode_index"], frames["task_index"], strict=True):
        task = tasks.iloc[ti].name  # what LeRobotDataset.__getitem__ puts in item["task"]
        row = by_episode[ep_idx]
        assert task == row["tasks"][0], (ep_idx, task, row["tasks"])
        assert int(tasks.loc[task, "task_index"]) == ti  # LeRobot's get_task_index
        if "tether/task" in row:  # the instruction, its name kept in tether/task
            assert task == (row["tether/instruction"] or row["tether/task"]), (ep_idx, task)
    kind = "instruction" if "tether/task" in episodes.column_names else "task name / LeRobot"
    sample = tasks.iloc[int(frames["task_index"][-1])].name
    return (
        f"{root}: {len(episodes)} episodes, {len(frames)} frames, {len(tasks)} tasks "
        f"(LeRobot task = {kind}); last frame's task {sample!r}"
    )


if __name__ == "__main__":
    datasets.disable_progress_bars()
    for arg in sys.argv[1:]:
        print(check(Path(arg)))
