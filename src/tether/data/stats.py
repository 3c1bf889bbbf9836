"""Per-feature statistics as LeRobot keeps them: per episode in the episodes metadata, pooled
over all episodes in ``meta/stats.json`` (what normalising policies read).

Vector features get per-dimension stats of shape (D,); camera features per-channel stats in
[0, 1] of shape (3, 1, 1). Each stat set carries ``count`` so two sets can be merged exactly
(pooled mean and variance; LeRobot's min/max rule for quantiles).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

Stats = dict[str, dict[str, NDArray[Any]]]

QUANTILES: tuple[float, ...] = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{round(q * 100):02d}" for q in QUANTILES)
_REQUIRED = frozenset({"min", "max", "mean", "std", "count"})
# Like LeRobot: image stats over every frame of short episodes, ~T**0.75 evenly spaced frames
# of long ones, each subsampled to about 150 pixels on its long side.
_IMAGE_STATS_MAX_FRAMES = 100
_IMAGE_STATS_TARGET_SIDE = 150


def _quantile_stats(values: NDArray[np.floating]) -> dict[str, NDArray[Any]]:
    qs = np.quantile(values, QUANTILES, axis=0)
    return {k: q for k, q in zip(QUANTILE_KEYS, qs, strict=True)}


def vector_stats(x: NDArray[Any]) -> dict[str, NDArray[Any]]:
    """LeRobot per-episode stats of a (N, D) feature: each stat has shape (D,)."""
    xf = x.astype(np.float64)
    return {
        "min": xf.min(axis=0),  # float64 even for integer columns, as LeRobot writes them
        "max": xf.max(axis=0),
        "mean": xf.mean(axis=0),
        "std": xf.std(axis=0),
        "count": np.array([x.shape[0]]),
        **_quantile_stats(xf),
    }


def image_stats(frames: NDArray[np.uint8]) -> dict[str, NDArray[Any]]:
    """Per-channel stats in [0, 1], shaped (3, 1, 1), over a subsample of frames (as LeRobot)."""
    t, h, w, _ = frames.shape
    n = (
        t
        if t < _IMAGE_STATS_MAX_FRAMES
        else min(max(_IMAGE_STATS_MAX_FRAMES, int(t**0.75)), 10_000)
    )
    picks = np.round(np.linspace(0, t - 1, n)).astype(int)
    step = max(1, max(h, w) // _IMAGE_STATS_TARGET_SIDE) if max(h, w) >= 300 else 1
    sub = frames[picks, ::step, ::step].reshape(-1, 3)
    # uint8 data: exact stats from per-channel histograms, far cheaper than sorting pixels.
    levels = np.arange(256, dtype=np.float64)
    stats: dict[str, list[float]] = {k: [] for k in ("min", "max", "mean", "std", *QUANTILE_KEYS)}
    for c in range(3):
        hist = np.bincount(sub[:, c], minlength=256).astype(np.float64)
        total = hist.sum()
        mean = float(hist @ levels / total)
        present = np.flatnonzero(hist)
        stats["min"].append(float(present[0]))
        stats["max"].append(float(present[-1]))
        stats["mean"].append(mean)
        stats["std"].append(math.sqrt(max(0.0, float(hist @ (levels - mean) ** 2 / total))))
        cum = np.cumsum(hist)
        for key, q in zip(QUANTILE_KEYS, QUANTILES, strict=True):
            pos = q * (total - 1)  # numpy's linear interpolation between order statistics
            lo, hi = math.floor(pos), math.ceil(pos)
            v_lo = float(np.searchsorted(cum, lo, side="right"))
            v_hi = float(np.searchsorted(cum, hi, side="right"))
            stats[key].append(v_lo + (pos - lo) * (v_hi - v_lo))
    out: dict[str, NDArray[Any]] = {
        k: (np.array(v) / 255.0).reshape(3, 1, 1) for k, v in stats.items()
    }
    out["count"] = np.array([len(picks)])
    return out


def _merge_feature(a: dict[str, NDArray[Any]], b: dict[str, NDArray[Any]]) -> dict[str, Any]:
    """Combine two stats of one feature (pooled mean/variance; LeRobot's rule for quantiles)."""
    na, nb = float(a["count"][0]), float(b["count"][0])
    n = na + nb
    mean = (na * a["mean"] + nb * b["mean"]) / n
    var = (
        na * (a["std"] ** 2 + (a["mean"] - mean) ** 2)
        + nb * (b["std"] ** 2 + (b["mean"] - mean) ** 2)
    ) / n
    out: dict[str, Any] = {
        "min": np.minimum(a["min"], b["min"]),
        "max": np.maximum(a["max"], b["max"]),
        "mean": mean,
        "std": np.sqrt(np.maximum(var, 0.0)),
        "count": np.array([int(na + nb)]),
    }
    for key in QUANTILE_KEYS:
        if key in a and key in b:
            fn = np.minimum if int(key[1:]) <= 50 else np.maximum
            out[key] = fn(a[key], b[key])
    return out


def merge_stats(total: Stats, new: Stats) -> Stats:
    """``total`` with the stats of ``new`` pooled in, feature by feature."""
    out = dict(total)
    for feat, fstats in new.items():
        out[feat] = _merge_feature(total[feat], fstats) if feat in total else dict(fstats)
    return out


def stats_columns(stats: Stats) -> dict[str, list[Any]]:
    """Per-episode stats as the ``stats/<feature>/<stat>`` columns of an episodes row."""
    return {
        f"stats/{feat}/{stat}": value.tolist()
        for feat, fstats in stats.items()
        for stat, value in fstats.items()
    }


def stats_from_rows(rows: list[dict[str, Any]]) -> Stats:
    """Pool the ``stats/<feature>/<stat>`` columns of episodes rows (incomplete sets skipped)."""
    total: Stats = {}
    for row in rows:
        ep: Stats = {}
        for key, value in row.items():
            if key.startswith("stats/") and value is not None:
                _, feat, stat = key.split("/", 2)
                ep.setdefault(feat, {})[stat] = np.asarray(value)
        ep = {f: s for f, s in ep.items() if set(s) >= _REQUIRED}
        total = merge_stats(total, ep)
    return total


def stats_to_json(stats: Stats) -> dict[str, dict[str, Any]]:
    """``meta/stats.json`` content: nested lists of plain numbers."""
    return {f: {k: np.asarray(v).tolist() for k, v in s.items()} for f, s in stats.items()}
