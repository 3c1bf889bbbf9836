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


_COLORS = [(230, 25, 75), (60, 180, 75), (255, 225, 25), (0, 130, 200), (245, 130, 48),
           (145, 30, 180), (70, 240, 240), (240, 50, 230)]


def correspondence_figure(
    demo_images: dict[str, NDArray[np.uint8]],
    demo_keypoints: dict[str, NDArray[np.float64]],
    scene_images: dict[str, NDArray[np.uint8]],
    scene_pixels: dict[str, NDArray[np.float64]],
    confidence: dict[str, NDArray[np.float64]] | None = None,
    title: str = "",
) -> NDArray[np.uint8]:
    """Per camera: the demo image with its keypoints beside the scene image with their matches,
    joined by lines (as in the paper's appendix figures). Low-confidence matches are hollow."""
    rows = []
    for cam in demo_images:
        a, b = demo_images[cam].copy(), scene_images[cam].copy()
        h = max(a.shape[0], b.shape[0])
        canvas = np.zeros((h, a.shape[1] + b.shape[1], 3), np.uint8)
        canvas[: a.shape[0], : a.shape[1]] = a
        canvas[: b.shape[0], a.shape[1] :] = b
        conf = confidence[cam] if confidence else np.ones(len(demo_keypoints[cam]))
        for k, (p, q) in enumerate(zip(demo_keypoints[cam], scene_pixels[cam], strict=True)):
            col = _COLORS[k % len(_COLORS)]
            p_i = (int(round(p[0])), int(round(p[1])))
            q_i = (int(round(q[0])) + a.shape[1], int(round(q[1])))
            cv2.line(canvas, p_i, q_i, col, 1, cv2.LINE_AA)
            cv2.circle(canvas, p_i, 6, col, 2, cv2.LINE_AA)
            cv2.circle(canvas, q_i, 6, col, -1 if conf[k] > 0.5 else 2, cv2.LINE_AA)
            cv2.putText(canvas, str(k), (p_i[0] + 7, p_i[1] - 7), cv2.FONT_HERSHEY_SIMPLEX, 0.45, col, 1)
        rows.append(_label(_label(canvas, f"{cam}: demo"), ""))
        cv2.putText(rows[-1], f"{cam}: scene", (a.shape[1] + 6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                    (255, 255, 255), 1, cv2.LINE_AA)
    out = np.vstack(rows)
    if title:
        banner = np.full((26, out.shape[1], 3), 30, np.uint8)
        cv2.putText(banner, title, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        out = np.vstack([banner, out])
    return out


def trajectory_figure(
    source: NDArray[np.float64],
    warped: NDArray[np.float64],
    waypoints: NDArray[np.float64],
    targets: NDArray[np.float64],
    path: str | Path,
    title: str = "",
) -> Path:
    """Source vs warped TCP path in 3-D with the waypoints and their targets."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*source[:, :3].T, color="tab:red", lw=1.5, label="source demo")
    ax.plot(*warped[:, :3].T, color="tab:blue", lw=1.5, label="warped plan")
    ax.scatter(*waypoints.T, color="tab:red", s=40, marker="o", label="demo waypoints W")
    ax.scatter(*targets.T, color="tab:blue", s=60, marker="*", label="target waypoints W̃")
    for w, t in zip(waypoints, targets, strict=True):
        ax.plot(*np.c_[w, t], color="gray", ls="--", lw=0.8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title or "trajectory warping")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
