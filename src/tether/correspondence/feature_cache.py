"""On-disk cache of a matcher's features of demo images.

Demo images are matched against every new scene, so describing them (a network pass for XFeat
and DINOv2, a full dense RootSIFT grid for SIFT) is paid once and kept on disk beside the dataset.
An entry is addressed by two keys, so either change recomputes it:

* the matcher's *fingerprint*: a hash of everything that determines its features (backend name, a
  feature-format version, the parameters that shape the features, the model's identity);
* the image's content hash, so a re-recorded demo gets new features.

Entries are ``.npz`` files of named arrays, ``<dir>/<fingerprint>/<image key>.npz``, written to a
temporary file and moved into place (``os.replace``), so a crash or a concurrent reader never sees
half a file. An entry that cannot be read is a miss and is removed. What the arrays hold is the
matcher's business: dense maps are stored as float16 (half the size, well below the matching
noise), SIFT grids as OpenCV's raw uint8 histograms (exact). Nothing is ever evicted: delete the
folder to reclaim the space.

Only images that recur (demo images) should be stored; the live scene changes every decision and
would only fill the disk, which is why :class:`~tether.correspondence.base.View` has ``persistent``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

_META = "matcher.json"


def image_key(image: NDArray[np.uint8]) -> str:
    """Content hash of an image (shape included), so equal images share cached features."""
    h = hashlib.blake2b(digest_size=16)
    h.update(str(image.shape).encode())
    h.update(np.ascontiguousarray(image).data)
    return h.hexdigest()


def fingerprint(description: Mapping[str, Any]) -> str:
    """Short stable hash of a JSON-able description of what determines a matcher's features."""
    text = json.dumps(description, sort_keys=True, default=str)
    return hashlib.blake2b(text.encode(), digest_size=10).hexdigest()


def file_digest(path: str | Path) -> str:
    """Hash of a file's bytes (model weights), so swapped weights change the fingerprint."""
    h = hashlib.blake2b(digest_size=16)
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


class FeatureCache:
    """A folder of per-(matcher, image) feature arrays; see the module docstring."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    def path(self, matcher_fingerprint: str, key: str) -> Path:
        return self.root / matcher_fingerprint / f"{key}.npz"

    def get(self, matcher_fingerprint: str, key: str) -> dict[str, NDArray[Any]] | None:
        """The stored arrays, or None on a miss (an unreadable entry is removed and is a miss)."""
        path = self.path(matcher_fingerprint, key)
        if not path.exists():
            return None
        try:
            with np.load(path, allow_pickle=False) as z:
                return {name: z[name] for name in z.files}
        except Exception:  # any unreadable entry (truncated, not a zip, bad header) is a miss
            self.discard(matcher_fingerprint, key)
            return None

    def put(self, matcher_fingerprint: str, key: str, arrays: Mapping[str, NDArray[Any]],
            description: Mapping[str, Any] | None = None) -> Path:
        """Store arrays atomically; ``description`` is written once beside them, for people."""
        path = self.path(matcher_fingerprint, key)
        path.parent.mkdir(parents=True, exist_ok=True)
        if description is not None and not (path.parent / _META).exists():
            _write_atomic(path.parent / _META,
                          json.dumps(description, indent=2, sort_keys=True, default=str).encode())
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{key}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, **arrays)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    def discard(self, matcher_fingerprint: str, key: str) -> None:
        """Remove an entry (e.g. one whose arrays do not fit the image); missing is fine."""
        # on a read-only dataset the entry stays: a miss every time, which is slow but correct
        with contextlib.suppress(OSError):
            self.path(matcher_fingerprint, key).unlink(missing_ok=True)


def _write_atomic(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class CachedFeatures:
    """Mixin for matchers that can keep their features of persistent images in a FeatureCache.

    Subclasses implement :meth:`feature_description` (cheap: hash weight files once, in
    ``__init__``); the fingerprint is recomputed on each use, so a replaced config is noticed.
    """

    feature_cache: FeatureCache | None = None

    def attach_cache(self, cache: FeatureCache | None) -> None:
        """Use ``cache`` for persistent (demo) views from now on; None detaches it."""
        self.feature_cache = cache

    def feature_description(self) -> dict[str, Any]:
        raise NotImplementedError

    @property
    def feature_fingerprint(self) -> str:
        return fingerprint(self.feature_description())

    def _cache_get(self, key: str) -> dict[str, NDArray[Any]] | None:
        cache = self.feature_cache
        return None if cache is None else cache.get(self.feature_fingerprint, key)

    def _cache_discard(self, key: str) -> None:
        if self.feature_cache is not None:
            self.feature_cache.discard(self.feature_fingerprint, key)

    def _cache_put(self, key: str, arrays: Mapping[str, NDArray[Any]]) -> None:
        """Store, but never fail a match over it: a full or read-only disk only costs speed."""
        cache = self.feature_cache
        if cache is None:
            return
        try:
            cache.put(self.feature_fingerprint, key, arrays, self.feature_description())
        except OSError as exc:
            warnings.warn(f"feature cache {cache.root}: cannot write ({exc}); features are "
                          "recomputed next time", stacklevel=3)
