"""A local Ray for the tests (2 workers), started once per session, and dataset comparisons."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tether.data import EpisodeDataset


def start_local_ray() -> None:
    ray = pytest.importorskip("ray")
    from tether.cluster import connect

    if not ray.is_initialized():
        connect(workers=2)


def same_datasets(a: Path, b: Path, *, ignore_metadata: tuple[str, ...] = ()) -> int:
    """Assert two datasets hold the same episodes in the same order; returns how many."""
    da, db = EpisodeDataset.open(a), EpisodeDataset.open(b)
    assert len(da) == len(db)
    for i in range(len(da)):
        ea, eb = da.read(i), db.read(i)
        assert ea.task == eb.task and ea.instruction == eb.instruction and ea.success == eb.success
        assert np.array_equal(ea.actions, eb.actions) and np.array_equal(ea.state, eb.state)
        ma = {k: v for k, v in ea.metadata.items() if k not in ignore_metadata}
        mb = {k: v for k, v in eb.metadata.items() if k not in ignore_metadata}
        assert ma == mb
        for cam in ea.frames:  # the same frames, encoded alike
            assert np.array_equal(ea.frames[cam], eb.frames[cam])
    return len(da)
