"""An episode whose camera frames are already H.264: what a remote world sends its dataset writer.

A play attempt's raw frames are about 200 MB (99 frames of two 640x480 cameras and the wrist);
the same frames as the dataset's own video files are about 10 MB. A Ray worker that encodes its
episode before returning it moves the encoding (a third of an attempt's CPU) off the one driver
that writes the dataset, and ships a twentieth of the bytes. The driver then only writes files:
:func:`tether.data.writer.append` takes an :class:`EncodedEpisode` as it takes an
:class:`~tether.episode.Episode`, and the stored episode is byte for byte the one the driver
would have encoded itself (same encoder settings, same image stats).
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tether.data.codec import encode_videos
from tether.data.stats import image_stats
from tether.episode import Episode
from tether.errors import EpisodeError
from tether.geometry import CameraCalibration


@dataclass(frozen=True)
class EncodedVideo:
    """One camera of an episode as an mp4 file's bytes, with the stats of the raw frames."""

    mp4: bytes
    frames: int
    height: int
    width: int
    stats: dict[str, NDArray[Any]]  # tether.data.stats.image_stats of the frames before encoding


@dataclass
class EncodedEpisode:
    """:class:`~tether.episode.Episode` with ``videos`` in place of ``frames`` (see the module)."""

    task: str
    instruction: str
    fps: int
    videos: dict[str, EncodedVideo]
    actions: NDArray[np.float64]
    state: NDArray[np.float64]
    calibration: dict[str, CameraCalibration]
    success: bool | None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.actions.shape[0])

    @property
    def cameras(self) -> list[str]:
        return list(self.videos)

    def frame_sizes(self) -> dict[str, tuple[int, int]]:
        """camera -> (height, width)."""
        return {cam: (v.height, v.width) for cam, v in self.videos.items()}

    def validate(self) -> None:
        """Raise :class:`EpisodeError` naming the first inconsistency; the rows were checked as an
        :class:`Episode` before encoding, so this checks what the encoding could have broken."""
        n = len(self)
        for cam, v in self.videos.items():
            if v.frames != n:
                raise EpisodeError(f"video {cam!r} has {v.frames} frames for {n} actions")
            if not v.mp4:
                raise EpisodeError(f"video {cam!r} is empty")
        for cam in self.calibration:
            if cam not in self.videos:
                raise EpisodeError(f"calibration for camera {cam!r} that has no video")


def encode_episode(ep: Episode) -> EncodedEpisode:
    """Encode every camera of ``ep`` as the dataset writer would; the frames are not kept."""
    ep.validate()
    with tempfile.TemporaryDirectory(prefix="tether-encode-") as tmp:
        paths = {Path(tmp) / f"{i}.mp4": cam for i, cam in enumerate(ep.frames)}
        encode_videos({p: ep.frames[cam] for p, cam in paths.items()}, ep.fps)
        videos = {}
        for p, cam in paths.items():
            t, h, w, _ = ep.frames[cam].shape
            videos[cam] = EncodedVideo(p.read_bytes(), t, h, w, image_stats(ep.frames[cam]))
    return EncodedEpisode(ep.task, ep.instruction, ep.fps, videos, ep.actions, ep.state,
                          dict(ep.calibration), ep.success, dict(ep.metadata))
