"""Fixtures shared by several test modules: simulated worlds (slow to build, so a module shares
one) and small datasets."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from data_helpers import CAMERAS, FPS, make_episode
from tether.data import EpisodeDataset
from tether.sim.world import SimWorld


@pytest.fixture(scope="module")
def world():
    """A world without cameras (physics, kinematics, predicates)."""
    w = SimWorld(render=False, cameras=[])
    yield w
    w.close()


@pytest.fixture(scope="module")
def camera_world():
    """A world that renders its cameras."""
    w = SimWorld()
    yield w
    w.close()


@pytest.fixture(scope="session")
def two_episode_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("base") / "ds"
    ds = EpisodeDataset.create(root, FPS, CAMERAS)
    ds.append(make_episode(0))
    ds.append(make_episode(1))
    return root


@pytest.fixture
def ds_copy(two_episode_dataset: Path, tmp_path: Path) -> Path:
    root = tmp_path / "ds"
    shutil.copytree(two_episode_dataset, root)
    return root


PLAY_LIBRARY = """
[tasks.pineapple-table-bowl]
instruction = "pick up the pineapple from the table and place it in the bowl"
preconditions = { fruit = "table", container = "table" }
effects = { fruit = "bowl" }

[tasks.pineapple-bowl-table]
instruction = "pick up the pineapple from the bowl and place it on the table"
preconditions = { fruit = "bowl", container = "table" }
effects = { fruit = "table" }
"""


@pytest.fixture(scope="session")
def play_demos(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Two demos each of two fruit tasks and a task library of just those (for short play runs)."""
    from tether.sim.demos import record_demos

    root = tmp_path_factory.mktemp("play")
    demos = root / "demos"
    for i, task in enumerate(("pineapple-table-bowl", "pineapple-bowl-table", "bowl-table-shelf")):
        record_demos(task, 2, 10 * i, demos)  # the container task only teaches vision the bowl's looks
    lib = root / "lib.toml"
    lib.write_text(PLAY_LIBRARY)
    return demos, lib


def pytest_runtest_logstart(nodeid: str, location: object) -> None:
    """Name the running test in $TETHER_TEST_TRACE until it ends, so that a crash of the whole
    interpreter (a C library's abort) can say which test it was in (the Makefile prints it)."""
    if path := os.environ.get("TETHER_TEST_TRACE"):
        Path(path).write_text(nodeid + "\n")


def pytest_runtest_logfinish(nodeid: str, location: object) -> None:
    if (path := os.environ.get("TETHER_TEST_TRACE")) and Path(path).exists():
        Path(path).unlink()
