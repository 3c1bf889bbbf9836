"""tether.data.writer: a writer killed at any point loses only the episode it was appending."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from data_helpers import SRC_DIR, TESTS_DIR, assert_same_episode, make_episode
from tether.data import EpisodeDataset

_WRITER = r"""
import os, signal, sys
sys.path.insert(0, sys.argv[1])
import tether.data.writer as writer
from data_helpers import CAMERAS, FPS, make_episode
from tether.data import EpisodeDataset

root, stage, kill_at = sys.argv[2], sys.argv[3], int(sys.argv[4])

def hook(s, idx):
    if s == stage and idx == kill_at:
        print(f"killing at {s} {idx}", flush=True)
        os.kill(os.getpid(), signal.SIGKILL)

writer._append_hook = hook
ds = EpisodeDataset.create(root, FPS, CAMERAS)
for i in range(50):
    print(f"start {i}", flush=True)
    ds.append(make_episode(i))
    print(f"done {i}", flush=True)
sys.exit(3)
"""


def _writer(root: Path, stage: str, kill_at: int) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC_DIR), str(TESTS_DIR)])}
    return subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(TESTS_DIR), str(root), stage, str(kill_at)],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )


def _check_recovered(root: Path, committed: int) -> None:
    """Committed episodes intact, leftovers ignored, next append gets the next index."""
    ds = EpisodeDataset.open(root)
    assert len(ds) == committed
    for i in range(committed):
        assert_same_episode(ds.read(i), make_episode(i))
    extra = make_episode(40, task="after crash")
    assert ds.append(extra) == committed
    again = EpisodeDataset.open(root)
    assert [m["index"] for m in again.episodes_meta()] == list(range(committed + 1))
    assert again.tasks == [*sorted({f"task-{i % 3}" for i in range(committed)}), "after crash"]
    assert again.instructions == [*(f"please do thing {i}" for i in range(committed)), extra.instruction]
    assert again.total_frames == sum(len(make_episode(i)) for i in range(committed)) + len(extra)
    assert_same_episode(again.read(committed), extra)
    assert not [p for p in root.rglob("*") if ".tmp-" in p.name]
    meta_files = list((root / "meta/episodes").rglob("*.parquet"))
    data_files = list((root / "data").rglob("*.parquet"))
    assert len(meta_files) == len(data_files) == committed + 1
    assert again.stats()["action"]["count"][0] == again.total_frames


@pytest.mark.parametrize("stage", ["videos", "data", "episode_meta", "tasks", "stats"])
def test_kill_mid_append_loses_only_that_episode(tmp_path: Path, stage: str) -> None:
    root = tmp_path / "ds"
    proc = _writer(root, stage, kill_at=2)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == -signal.SIGKILL, out
    assert f"killing at {stage} 2" in out
    if stage != "videos":  # the killed writer left episode 2's data file behind
        assert (root / "data/chunk-000/file-002.parquet").is_file()
    assert len(EpisodeDataset.open(root)) == 2
    if stage in ("tasks", "stats"):  # uncommitted task 'task-2' is on disk but ignored
        assert EpisodeDataset.open(root).tasks == ["task-0", "task-1"]
        on_disk = pq.read_table(root / "meta/tasks.parquet")["task"].to_pylist()
        assert on_disk == ["please do thing 0", "please do thing 1", "please do thing 2"]
        assert EpisodeDataset.open(root).instructions == on_disk[:2]
        if stage == "stats":
            removed = EpisodeDataset.open(root).discard_uncommitted()
            assert root / "data/chunk-000/file-002.parquet" in removed
    _check_recovered(root, committed=2)


def test_external_sigkill_at_any_moment(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    proc = _writer(root, "never", kill_at=-1)
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.strip() == "start 3":
            break
    time.sleep(0.04)  # somewhere inside append(3): video encoding, most likely
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    committed = len(EpisodeDataset.open(root))
    assert committed >= 3
    _check_recovered(root, committed)
