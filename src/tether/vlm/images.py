"""Image preparation for VLM requests: select cameras, downscale, encode as JPEG or PNG.

Camera frames are sent inline with every request, so they are shrunk first: a VLM needs far less
than full resolution to tell where a pineapple is, and small requests are faster and cheaper.
Each image is encoded once per call, not once per retry.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from tether.vlm.errors import VLMInputError
from tether.vlm.settings import VLMSettings

MIME_TYPES = {"png": "image/png", "jpeg": "image/jpeg"}

# Static views first, then the wrist: the prompts describe images in this order.
CAMERA_ORDER = ("left", "right", "wrist")


def check_rgb(image: NDArray[np.uint8], what: str = "image") -> NDArray[np.uint8]:
    """The image as a contiguous (H, W, 3) uint8 array; a clear ValueError otherwise."""
    arr = np.asarray(image)
    if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"{what} must be an (H, W, 3) uint8 RGB array, got {arr.dtype} {arr.shape}")
    return np.ascontiguousarray(arr)


def downscale(image: NDArray[np.uint8], max_side: int | None = 768) -> NDArray[np.uint8]:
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


def encode(image: NDArray[np.uint8], fmt: str = "jpeg", jpeg_quality: int = 85) -> tuple[bytes, str]:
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
        raise VLMInputError(f"camera(s) {', '.join(missing)} not in the observation "
                            f"(it has {', '.join(images) or 'none'}); choose others with the cameras setting")
    return chosen


@dataclass(frozen=True)
class EncodedImage:
    """One image ready to send: the label that precedes it, its bytes, MIME type and size."""

    label: str
    data: bytes
    mime: str
    width: int
    height: int


def prepare(labelled: Sequence[tuple[str, NDArray[np.uint8]]], settings: VLMSettings) -> list[EncodedImage]:
    """Shrink and encode each ``(label, image)`` as ``settings`` say."""
    out = []
    for label, image in labelled:
        small = downscale(image, settings.max_side)
        data, mime = encode(small, settings.image_format, settings.jpeg_quality)
        out.append(EncodedImage(label, data, mime, small.shape[1], small.shape[0]))
    return out


def gemini_image_tokens(width: int, height: int) -> int:
    """Input tokens Gemini (2.x / Robotics-ER 1.5) bills for one image: 258 when both sides are at
    most 384 px, else 258 for each 768×768 tile the image is cut into (Google's token docs)."""
    if width <= 384 and height <= 384:
        return 258
    return 258 * math.ceil(width / 768) * math.ceil(height / 768)
