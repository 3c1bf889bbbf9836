"""Demo summaries κ = (o, W, K, a): initial two-view images, 3-D waypoints, their keypoints in
each view, and the full action sequence.

Summaries are computed once per demo and cached on disk beside the dataset; the cache key is the
identity of the episode's files (path, size, modification time) and the waypoint extractor, so a
re-recorded demo or a different extractor is recomputed. Matchers' features of the demo images
live beside them, in :func:`feature_cache_dir` (see :mod:`tether.correspondence.feature_cache`).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tether.data import EpisodeDataset
from tether.episode import Episode
from tether.errors import CalibrationError, EpisodeError
from tether.geometry import CameraCalibration, project

SUMMARY_VERSION = 2  # 2: final frames kept (drop-off check)
CACHE_DIR = ".tether-cache"

# --- waypoint extractors -------------------------------------------------------------------------

WaypointExtractor = Callable[[NDArray[np.float64]], NDArray[np.int64]]


def toggle_waypoints(actions: NDArray[np.float64]) -> NDArray[np.int64]:
    """Rows where the gripper command toggles (the paper's default)."""
    g = actions[:, 7] >= 0.5
    return (np.flatnonzero(g[1:] != g[:-1]) + 1).astype(np.int64)


def toggle_and_final_waypoints(actions: NDArray[np.float64]) -> NDArray[np.int64]:
    """Toggles plus the final pose, so where the arm ends up also follows the scene."""
    idx = toggle_waypoints(actions)
    last = len(actions) - 1
    return idx if idx.size and idx[-1] == last else np.r_[idx, last].astype(np.int64)


EXTRACTORS: dict[str, WaypointExtractor] = {
    "toggles": toggle_waypoints,
    "toggles+final": toggle_and_final_waypoints,
}


def get_extractor(name: str) -> WaypointExtractor:
    if name not in EXTRACTORS:
        raise ValueError(f"unknown waypoint extractor {name!r}; known: {', '.join(EXTRACTORS)}")
    return EXTRACTORS[name]


# --- the summary -----------------------------------------------------------------------------------


@dataclass
class DemoSummary:
    """What the policy needs of one demo at test time."""

    episode: int
    task: str
    images: dict[str, NDArray[np.uint8]]  # initial frame per static camera
    calibration: dict[str, CameraCalibration]
    waypoint_idx: NDArray[np.int64]
    waypoints: NDArray[np.float64]  # (T, 3) TCP positions at the waypoints
    keypoints: dict[str, NDArray[np.float64]]  # camera -> (T, 2) pixels
    actions: NDArray[np.float64]  # (N, 8)
    extractor: str = "toggles"
    final_images: dict[str, NDArray[np.uint8]] | None = None  # last frame per static camera
    source: str | None = None  # where the episode is stored: "<dataset root>#<index>"

    @property
    def cameras(self) -> list[str]:
        return list(self.images)

    def origin(self, which: str = "first") -> str | None:
        """Provenance of the summary's first or last frames (for a view's ``origin``)."""
        return None if self.source is None else f"{self.source}@{which}"


def summarize(
    episode: Episode,
    index: int = -1,
    cameras: tuple[str, ...] = ("left", "right"),
    extractor: str = "toggles",
    first_frames: dict[str, NDArray[np.uint8]] | None = None,
    last_frames: dict[str, NDArray[np.uint8]] | None = None,
) -> DemoSummary:
    """Summarise an episode: waypoints from the extractor, keypoints by projection.

    ``first_frames`` / ``last_frames`` supply the initial and final images when the episode was
    read without frames (the final ones show where the demo left things; optional).
    """
    images = first_frames or {c: episode.frames[c][0] for c in cameras if c in episode.frames
                              and len(episode.frames[c])}
    finals = last_frames if last_frames is not None else {
        c: episode.frames[c][-1] for c in cameras if c in episode.frames and len(episode.frames[c])}
    for cam in cameras:
        if cam not in images:
            raise EpisodeError(f"episode {index}: no frames from camera {cam!r}")
        if cam not in episode.calibration:
            raise CalibrationError(f"episode {index}: camera {cam!r} has no calibration")
    idx = get_extractor(extractor)(episode.actions)
    if idx.size == 0:
        raise EpisodeError(f"episode {index} ({episode.task}): no waypoints (the gripper never toggles)")
    W = episode.actions[idx, :3].copy()
    keypoints = {}
    for cam in cameras:
        uv, depth = project(episode.calibration[cam], W)
        if np.any(depth <= 0):
            raise CalibrationError(f"episode {index}: a waypoint is behind camera {cam!r}")
        keypoints[cam] = uv
    return DemoSummary(
        episode=index,
        task=episode.task,
        images={c: np.array(images[c], copy=True) for c in cameras},  # not a view into a video
        calibration={c: episode.calibration[c] for c in cameras},
        waypoint_idx=idx,
        waypoints=W,
        keypoints=keypoints,
        actions=episode.actions.copy(),
        extractor=extractor,
        final_images={c: np.array(finals[c], copy=True) for c in cameras}
        if all(c in finals for c in cameras) else None,
    )


def summarize_stored(
    ds: EpisodeDataset,
    i: int,
    episode: Episode,
    index: int,
    cameras: tuple[str, ...] = ("left", "right"),
    extractor: str = "toggles",
) -> DemoSummary:
    """Summarise episode ``i`` of a dataset (read without frames) decoding only its first and
    last frames, not the whole video."""
    ends = {c: ds.read_frames(i, c, [0, -1]) for c in cameras if c in ds.cameras}
    s = summarize(episode, index, cameras, extractor, first_frames={c: f[0] for c, f in ends.items()},
                  last_frames={c: f[1] for c, f in ends.items()})
    return replace(s, source=f"{ds.root}#{i}")


# --- on-disk cache -------------------------------------------------------------------------------


def feature_cache_dir(dataset: EpisodeDataset | str | Path) -> Path:
    """Where matchers keep their features of this dataset's demo images."""
    root = dataset.root if isinstance(dataset, EpisodeDataset) else Path(dataset)
    return root / CACHE_DIR / "features"


def _cache_key(ep: Episode, cameras: tuple[str, ...], extractor: str) -> str:
    """Content key: any change to the demo's actions, calibration or metadata changes it."""
    h = hashlib.sha1()
    h.update(json.dumps([SUMMARY_VERSION, extractor, list(cameras), ep.task]).encode())
    h.update(np.ascontiguousarray(ep.actions).tobytes())
    h.update(json.dumps({c: k.to_dict() for c, k in sorted(ep.calibration.items())}).encode())
    h.update(json.dumps(ep.metadata, sort_keys=True, default=str).encode())
    return h.hexdigest()[:20]


def _save(path: Path, s: DemoSummary) -> None:
    arrays: dict[str, NDArray[Any]] = {
        "waypoint_idx": s.waypoint_idx,
        "waypoints": s.waypoints,
        "actions": s.actions,
    }
    for c in s.cameras:
        arrays[f"image_{c}"] = s.images[c]
        arrays[f"keypoints_{c}"] = s.keypoints[c]
        if s.final_images is not None:
            arrays[f"final_{c}"] = s.final_images[c]
    meta = {
        "episode": s.episode,
        "task": s.task,
        "cameras": s.cameras,
        "extractor": s.extractor,
        "calibration": {c: k.to_dict() for c, k in s.calibration.items()},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as f:
        np.savez(f, meta=np.array(json.dumps(meta)), **arrays)
    os.replace(tmp, path)


def _load(path: Path) -> DemoSummary | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            cams = meta["cameras"]
            return DemoSummary(
                episode=int(meta["episode"]),
                task=meta["task"],
                images={c: z[f"image_{c}"] for c in cams},
                calibration={c: CameraCalibration.from_dict(d) for c, d in meta["calibration"].items()},
                waypoint_idx=z["waypoint_idx"].astype(np.int64),
                waypoints=z["waypoints"],
                keypoints={c: z[f"keypoints_{c}"] for c in cams},
                actions=z["actions"],
                extractor=meta["extractor"],
                final_images={c: z[f"final_{c}"] for c in cams}
                if all(f"final_{c}" in z for c in cams) else None,
            )
    except (OSError, ValueError, KeyError, json.JSONDecodeError, CalibrationError):
        return None  # unreadable cache entry: recompute


def load_summaries(
    dataset: EpisodeDataset | str | Path,
    task: str | None = None,
    *,
    cameras: tuple[str, ...] = ("left", "right"),
    extractor: str = "toggles",
    successes_only: bool = True,
    limit: int | None = None,
    cache: bool = True,
) -> list[DemoSummary]:
    """Summaries of a dataset's demos (of one task), from the cache when it is current."""
    ds = dataset if isinstance(dataset, EpisodeDataset) else EpisodeDataset.open(dataset)
    get_extractor(extractor)
    out: list[DemoSummary] = []
    for m in ds.episodes_meta():
        if task is not None and m["task"] != task:
            continue
        if successes_only and m.get("success") is False:
            continue
        i = int(m["index"])
        ep = ds.read(i, load_frames=False)  # actions, calibration, metadata: cheap
        key = _cache_key(ep, cameras, extractor)
        path = ds.root / CACHE_DIR / "summaries" / f"ep{i:06d}-{key}.npz"
        s = _load(path) if cache and path.exists() else None
        if s is None:
            s = summarize_stored(ds, i, ep, i, cameras, extractor)
            if cache:
                _save(path, s)
        out.append(replace(s, source=f"{ds.root}#{i}"))  # the cache may have been moved with it
        if limit is not None and len(out) >= limit:
            break
    return out
