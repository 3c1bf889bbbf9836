"""One interface for every correspondence backend.

A matcher is given a source view, pixels in it, and a target view, and returns where those pixels
went in the target view with a confidence in [0, 1]. A view is an image, its camera's name and
calibration, and an opaque ``origin`` (where the image came from: a live observation's
``frame_id`` or a recorded episode's frame). Nothing about the scene itself: a privileged
matcher (the simulator's oracle) looks the origin up through its own truth handle.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from tether.geometry import CameraCalibration
from tether.world import Observation


def image_digest(image: NDArray[np.uint8]) -> bytes:
    """A content key of an image: its BLAKE2b digest and its shape."""
    digest = hashlib.blake2b(np.ascontiguousarray(image).data, digest_size=16).digest()
    return digest + str(image.shape).encode()


@dataclass(frozen=True)
class View:
    """One camera image of a scene. The image must not change once the view is made (its
    content key is computed once: a matcher compares one view with many)."""

    image: NDArray[np.uint8]  # (H, W, 3) RGB
    camera: str
    calibration: CameraCalibration | None = None
    # provenance: a live observation's frame_id or "<dataset>#<episode>@first|last"
    origin: str | None = field(default=None, compare=False)
    # the image recurs across decisions (a demo's), so a matcher with a FeatureCache may keep its
    # features on disk; the live scene changes every decision and is left False
    persistent: bool = field(default=False, compare=False)

    def __post_init__(self) -> None:
        img = self.image
        if not isinstance(img, np.ndarray) or img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"view {self.camera!r}: image must be (H, W, 3), got {np.shape(img)}")
        if img.dtype != np.uint8:
            raise ValueError(f"view {self.camera!r}: image must be uint8, got {img.dtype}")

    def content_key(self) -> bytes:
        """:func:`image_digest` of the image, computed on first use and kept (hashing a 640x480
        frame costs about 1-3 ms, and each decision matched it once per demo)."""
        key = self.__dict__.get("_content_key")
        if key is None:
            key = image_digest(self.image)
            object.__setattr__(self, "_content_key", key)
        return key

    @classmethod
    def of(cls, observation: Observation, camera: str) -> View:
        """The view of one camera of a world's observation."""
        observation.require([camera])
        return cls(observation.images[camera], camera, observation.calibrations[camera],
                   observation.frame_id)


@dataclass(frozen=True)
class MatchResult:
    pixels: NDArray[np.float64]  # (K, 2) target pixels (u, v)
    confidence: NDArray[np.float64]  # (K,) in [0, 1]; 0 means "no trustworthy match"


@runtime_checkable
class Matcher(Protocol):
    """Finds where source pixels went in a target view.

    ``privileged`` is True only for matchers that read simulator truth (the oracle); records of
    every decision say which matcher ran and whether it was privileged.
    """

    name: str
    privileged: bool

    def match(self, source: View, pixels: NDArray[np.float64], target: View) -> MatchResult: ...


def check_pixels(pixels: Any, view: View) -> NDArray[np.float64]:
    """Validate query pixels: (K, 2), finite. Pixels may lie outside the image (then conf 0)."""
    px = np.asarray(pixels, dtype=np.float64)
    if px.ndim != 2 or px.shape[1] != 2:
        raise ValueError(f"pixels must be (K, 2), got {px.shape}")
    if not np.all(np.isfinite(px)):
        raise ValueError("query pixels contain NaN or inf")
    return px


def inside(pixels: NDArray[np.float64], view: View, margin: float = 0.0) -> NDArray[np.bool_]:
    h, w = view.image.shape[:2]
    u, v = pixels[:, 0], pixels[:, 1]
    return (u >= margin) & (v >= margin) & (u <= w - 1 - margin) & (v <= h - 1 - margin)
