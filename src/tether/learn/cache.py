"""Per-frame encoder inputs (resized frames or frozen embeddings), computed once per episode and
camera and cached beside the dataset in ``.tether-cache/learn/<encoder key>/<camera>/``.

Datasets only grow by appending committed episodes, so a file per episode never goes stale
while its episode exists; its name carries a hash of the episode's actions, so a dataset deleted
and re-recorded at the same path does not reuse old items. Files are written under a temporary
name and moved into place, so a killed process leaves none half-written, and a reader (a
training process beside a writer, say) can open them memory-mapped.
"""

from __future__ import annotations

import hashlib
import os
import secrets
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tether.data import EpisodeDataset
from tether.learn.encoders import Encoder
from tether.learn.errors import LearnError

CACHE_DIR = ".tether-cache"


def cache_root(dataset_root: str | os.PathLike[str], encoder: Encoder) -> Path:
    return Path(dataset_root) / CACHE_DIR / "learn" / encoder.cache_key


def episode_key(actions: NDArray[np.float64]) -> str:
    return hashlib.sha1(np.ascontiguousarray(actions, dtype=np.float32).tobytes()).hexdigest()[:12]


def episode_items(ds: EpisodeDataset, index: int, camera: str, encoder: Encoder,
                  actions: NDArray[np.float64]) -> NDArray:
    """The stored items of one episode's camera, (T, *item_shape), memory-mapped; computed if missing."""
    path = cache_root(ds.root, encoder) / camera / f"ep{index:06d}-{episode_key(actions)}.npy"
    if path.is_file():
        try:
            items = np.load(path, mmap_mode="r")
        except (OSError, ValueError):
            items = None  # unreadable: recompute below
        if items is not None and items.shape == (len(actions), *encoder.item_shape):
            return items
    frames = ds.read_frames(index, camera)
    items = encoder.precompute(frames).astype(encoder.item_dtype, copy=False)
    if items.shape != (len(actions), *encoder.item_shape):
        raise LearnError(f"{ds.root} episode {index} camera {camera!r}: encoder made {items.shape}, "
                         f"expected {(len(actions), *encoder.item_shape)}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}")
    try:
        with open(tmp, "wb") as fh:
            np.save(fh, items)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return np.load(path, mmap_mode="r")


ProgressFn = Callable[[int, int], None]
