"""Image preparation for VLM requests: downscale, then encode as PNG or JPEG bytes.

Camera frames are sent inline with every request, so they are shrunk first: a VLM needs far less
than full resolution to tell where a pineapple is, and small requests are faster and cheaper.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import cv2
import numpy as np
from numpy.typing import NDArray

DEFAULT_MAX_SIDE = 640
MIME_TYPES = {"png": "image/png", "jpeg": "image/jpeg"}

# Static views first, then the wrist: the prompts describe images in this order.
CAMERA_ORDER = ("left", "right", "wrist")


def check_rgb(image: NDArray[np.uint8], what: str = "image") -> NDArray[np.uint8]:
    """The image as a contiguous (H, W, 3) uint8 array; a clear ValueError otherwise."""
    arr = np.asarray(image)
    if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"{what} must be an (H, W, 3) uint8 RGB array, got {arr.dtype} {arr.shape}")
    return np.ascontiguousarray(arr)


def downscale(image: NDArray[np.uint8], max_side: int | None = DEFAULT_MAX_SIDE) -> NDArray[np.uint8]:
    """Shrink so the longer side is at most ``max_side`` (area filter); never enlarges."""
    arr = check_rgb(image)
    if max_side is None:
        return arr
    h, w = arr.shape[:2]
    scale = max_side / max(h, w)
    if scale >= 1.0:
        return arr
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    return np.ascontiguousarray(cv2.resize(arr, size, interpolation=cv2.INTER_AREA))


def encode(image: NDArray[np.uint8], fmt: str = "png", jpeg_quality: int = 90) -> tuple[bytes, str]:
    """Encoded bytes and their MIME type; OpenCV wants BGR, so channels are swapped first."""
    if fmt not in MIME_TYPES:
        raise ValueError(f"unknown image format {fmt!r}; use one of {', '.join(MIME_TYPES)}")
    bgr = cv2.cvtColor(check_rgb(image), cv2.COLOR_RGB2BGR)
    params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)] if fmt == "jpeg" else []
    ok, buf = cv2.imencode("." + ("jpg" if fmt == "jpeg" else "png"), bgr, params)
    if not ok:
        raise ValueError(f"could not encode a {image.shape} image as {fmt}")
    return buf.tobytes(), MIME_TYPES[fmt]


def decode(data: bytes) -> NDArray[np.uint8]:
    """Inverse of :func:`encode` (RGB out); used by tests and debugging tools."""
    arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if arr is None:
        raise ValueError("bytes are not a decodable image")
    return np.ascontiguousarray(cv2.cvtColor(arr, cv2.COLOR_BGR2RGB))


def ordered_cameras(names: Iterable[str]) -> list[str]:
    """Left, right, wrist first (as the prompts describe them), any other cameras after, by name."""
    unique = list(dict.fromkeys(names))
    known = [c for c in CAMERA_ORDER if c in unique]
    return known + sorted(c for c in unique if c not in CAMERA_ORDER)


def select(images: Mapping[str, NDArray[np.uint8]], cameras: Iterable[str] | None = None) -> list[str]:
    """The cameras to send: ``cameras`` if given (each must be present), else all in prompt order."""
    if cameras is None:
        return ordered_cameras(images)
    chosen = list(cameras)
    missing = [c for c in chosen if c not in images]
    if missing:
        raise ValueError(f"camera(s) {', '.join(missing)} not in the observation ({', '.join(images)})")
    return chosen
