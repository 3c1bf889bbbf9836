"""Min-max normalisation to [-1, 1] from the training episodes' statistics.

The diffusion model works in [-1, 1] (its samples are clipped there), so actions and
proprioception are scaled per dimension by the range seen in training. A dimension that never
varies (the tilt entries of a gripper that always points down, say) is only centred, and comes
back out of :meth:`Normalizer.unnormalize` as its constant: the model's error there would
otherwise return unscaled (a tilt of several degrees per action). ``fit(min_span=...)`` widens a
dimension's range to a floor, so that an input that barely varied in training (a measured tilt of
a fraction of a degree) is not stretched far out of [-1, 1] by a small change at run time. The
stats are saved as JSON beside the checkpoint and must travel with it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tether.learn.errors import LearnError

_MIN_RANGE = 1e-4


@dataclass(frozen=True)
class Normalizer:
    low: NDArray[np.float64]
    high: NDArray[np.float64]

    @classmethod
    def fit(cls, values: ArrayLike, min_span: ArrayLike | None = None) -> Normalizer:
        """The per-dimension range of ``values`` (N, D); with ``min_span`` (D,), each range is
        widened about its centre to at least that span."""
        v = np.asarray(values, float)
        if v.ndim != 2 or len(v) == 0:
            raise LearnError(f"normaliser needs (N, D) values with N > 0, got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            raise LearnError("normaliser values contain NaN or inf")
        low, high = v.min(axis=0), v.max(axis=0)
        if min_span is not None:
            floor = np.broadcast_to(np.asarray(min_span, float), low.shape)
            centre, half = (low + high) / 2, np.maximum(high - low, floor) / 2
            low, high = centre - half, centre + half
        return cls(low, high)

    @property
    def dim(self) -> int:
        return int(self.low.shape[0])

    def _scale(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        span = self.high - self.low
        centre = (self.high + self.low) / 2
        half = np.where(span > _MIN_RANGE, span / 2, 1.0)
        return centre, half

    def normalize(self, x: ArrayLike) -> NDArray[np.float64]:
        c, h = self._scale()
        return (np.asarray(x, float) - c) / h

    def unnormalize(self, y: ArrayLike) -> NDArray[np.float64]:
        """Back to world units; a dimension that never varied in training is its constant."""
        c, h = self._scale()
        out = np.asarray(y, float) * h + c
        return np.where(self.high - self.low > _MIN_RANGE, out, c)

    def to_dict(self) -> dict[str, list[float]]:
        return {"min": self.low.tolist(), "max": self.high.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Normalizer:
        try:
            low, high = np.asarray(d["min"], float), np.asarray(d["max"], float)
        except (KeyError, TypeError, ValueError) as exc:
            raise LearnError(f"normaliser stats need 'min' and 'max' lists: {exc}") from exc
        if low.shape != high.shape or low.ndim != 1 or np.any(low > high):
            raise LearnError(f"normaliser stats min {low.shape} / max {high.shape} are inconsistent")
        return cls(low, high)


@dataclass(frozen=True)
class Stats:
    """Normalisers of everything the model sees or predicts that is not an image."""

    action: Normalizer
    proprio: Normalizer

    def save(self, path: Path) -> None:
        path.write_text(json.dumps({"action": self.action.to_dict(), "proprio": self.proprio.to_dict()},
                                   indent=2) + "\n")

    @classmethod
    def load(cls, path: Path) -> Stats:
        if not path.is_file():
            raise LearnError(f"{path} is missing: a checkpoint needs its normalisation stats")
        try:
            d = json.loads(path.read_text())
            return cls(Normalizer.from_dict(d["action"]), Normalizer.from_dict(d["proprio"]))
        except (json.JSONDecodeError, KeyError) as exc:
            raise LearnError(f"{path}: corrupt normalisation stats ({exc})") from exc
