"""Pictures a person would rather look at than numbers: contact sheets and videos of episodes."""

from __future__ import annotations

from pathlib import Path

import cv2
import imageio.v2 as imageio
import numpy as np
from numpy.typing import NDArray

from tether.episode import Episode


def _label(img: NDArray[np.uint8], text: str) -> NDArray[np.uint8]:
    out = img.copy()
    cv2.putText(out, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(out, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def contact_sheet(
    episode: Episode, cameras: list[str] | None = None, columns: int = 6, tile_width: int = 256
) -> NDArray[np.uint8]:
    """One row per camera, ``columns`` evenly spaced frames from first to last."""
    cams = cameras or episode.cameras
    n = len(episode)
    idx = np.linspace(0, n - 1, min(columns, n)).round().astype(int)
    rows = []
    for cam in cams:
        fr = episode.frames[cam]
        h, w = fr.shape[1:3]
        th = int(round(tile_width * h / w))
        tiles = [
            _label(cv2.resize(fr[i], (tile_width, th), interpolation=cv2.INTER_AREA),
                   f"{cam} t={i / episode.fps:.1f}s")
            for i in idx
        ]
        rows.append(np.hstack(tiles))
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0))) for r in rows]
    banner = np.full((28, width, 3), 30, np.uint8)
    status = "success" if episode.success else "failure"
    cv2.putText(banner, f"{episode.task}: {episode.instruction} [{status}]", (6, 19),
                cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return np.vstack([banner, *rows])


def image_grid(images: dict[str, NDArray[np.uint8]], height: int = 240) -> NDArray[np.uint8]:
    """Side-by-side labelled views at a common height."""
    tiles = []
    for name, img in images.items():
        w = int(round(img.shape[1] * height / img.shape[0]))
        tiles.append(_label(cv2.resize(img, (w, height), interpolation=cv2.INTER_AREA), name))
    return np.hstack(tiles)


def save_image(path: str | Path, rgb: NDArray[np.uint8]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), np.ascontiguousarray(rgb[..., ::-1])):
        raise OSError(f"could not write image {path}")
    return path


def save_video(path: str | Path, episode: Episode, cameras: list[str] | None = None,
               height: int = 240) -> Path:
    """An MP4 with the cameras side by side, at the episode's frame rate."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cams = cameras or episode.cameras
    with imageio.get_writer(path, fps=episode.fps, codec="libx264", quality=8,
                            macro_block_size=2) as writer:
        for t in range(len(episode)):
            frame = image_grid({c: episode.frames[c][t] for c in cams}, height)
            if frame.shape[1] % 2:
                frame = frame[:, :-1]
            writer.append_data(frame)
    return path
