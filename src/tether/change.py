"""What changed between two images of one static camera, robust to a real camera's noise.

Two frames of a static camera are never pixel-identical: the sensor adds read noise, auto
exposure flickers the gain from frame to frame, and the light in a room drifts between
episodes. A change is therefore a difference that survives (1) a light blur, which averages the
read noise down, (2) a per-channel gain fitted over the whole image (most of it is unchanged
background, so a robust median of ratios finds the exposure/lighting change), and (3) a
threshold of several robust noise sigmas of the residual, never below a fixed floor. Isolated
specks are then removed. Used by the matchers' search restriction, the drop-off check and the
scene-state estimator's object masks.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

BoolArray = NDArray[np.bool_]
_MIN_LEVEL = 16.0  # pixels darker than this carry no usable gain information


@dataclass(frozen=True)
class ChangeConfig:
    floor: float = 10.0  # 0-255: a residual below this never counts as a change
    noise_sigmas: float = 5.0  # ... and it must exceed this many robust noise sigmas
    blur_px: int = 5  # Gaussian kernel size (odd) applied to both images first; 1 disables it
    speck_px: int = 3  # morphological opening: blobs thinner than this are not objects
    sample_step: int = 4  # pixel stride for the gain and noise estimates (speed)


def smooth(img: NDArray[np.uint8], cfg: ChangeConfig) -> NDArray[np.float32]:
    """The image as float32, lightly blurred against read noise: the input of every comparison."""
    f = img.astype(np.float32)
    if cfg.blur_px > 1:
        f = cv2.GaussianBlur(f, (cfg.blur_px, cfg.blur_px), 0)
    return f


def gain(a: NDArray[np.float32], b: NDArray[np.float32], step: int = 4) -> NDArray[np.float32]:
    """Per-channel g with b ≈ g·a over most of the image (the median of the ratios)."""
    sa = a[::step, ::step].reshape(-1, a.shape[-1])
    sb = b[::step, ::step].reshape(-1, b.shape[-1])
    g = np.ones(a.shape[-1], np.float32)
    for c in range(a.shape[-1]):
        ok = sa[:, c] > _MIN_LEVEL
        if ok.sum() > 100:
            g[c] = float(np.median(sb[ok, c] / sa[ok, c]))
    return g


def residual(a: NDArray[np.uint8], b: NDArray[np.uint8], cfg: ChangeConfig | None = None
             ) -> tuple[NDArray[np.float32], float]:
    """Per-pixel max-over-channels |b − g·a| after smoothing, and the threshold that counts."""
    cfg = cfg or ChangeConfig()
    if a.shape != b.shape:
        raise ValueError(f"images of one camera differ in size: {a.shape} vs {b.shape}")
    return residual_smoothed(smooth(a, cfg), smooth(b, cfg), cfg)


def residual_smoothed(fa: NDArray[np.float32], fb: NDArray[np.float32], cfg: ChangeConfig
                      ) -> tuple[NDArray[np.float32], float]:
    """:func:`residual` of two images already passed through :func:`smooth` (a caller that compares
    one image with many keeps its smoothed copy)."""
    if fa.shape != fb.shape:
        raise ValueError(f"images of one camera differ in size: {fa.shape} vs {fb.shape}")
    g = gain(fa, fb, cfg.sample_step)
    # max over channels of |b - g a|, one plane at a time (numpy's reduction over a last axis of
    # 3 is several times slower; the values are the same)
    r = np.abs(fb[..., 0] - g[0] * fa[..., 0])
    for c in range(1, fa.shape[-1]):
        np.maximum(r, np.abs(fb[..., c] - g[c] * fa[..., c]), out=r)
    s = r[:: cfg.sample_step, :: cfg.sample_step]
    # most pixels are unchanged: their spread is the noise (MAD of a one-sided residual)
    sigma = 1.4826 * float(np.median(np.abs(s - np.median(s))))
    return r, max(cfg.floor, float(np.median(s)) + cfg.noise_sigmas * sigma)


def changed(a: NDArray[np.uint8], b: NDArray[np.uint8], cfg: ChangeConfig | None = None) -> BoolArray:
    """Pixels where ``b`` really differs from ``a`` (same camera), without isolated specks."""
    cfg = cfg or ChangeConfig()
    return _mask(*residual(a, b, cfg), cfg)


def changed_smoothed(fa: NDArray[np.float32], fb: NDArray[np.float32], cfg: ChangeConfig) -> BoolArray:
    """:func:`changed` of two images already passed through :func:`smooth`."""
    return _mask(*residual_smoothed(fa, fb, cfg), cfg)


def dilate_ellipse(mask: NDArray[np.uint8], radius: int) -> NDArray[np.uint8]:
    """``cv2.dilate`` of a 2-D uint8 mask with ``MORPH_ELLIPSE`` of size 2r+1, the same pixels, faster.

    Each row of OpenCV's ellipse element is a centred run of ones, so the dilation is the union
    of horizontal dilations (one per run width, separable and fast) shifted by the row's offset:
    2.6 against 4.0 ms for a 640x480 mask at r = 16, where the 2-D element is applied as it is.
    """
    if mask.ndim != 2 or mask.dtype != np.uint8:
        raise ValueError(f"dilate_ellipse needs a 2-D uint8 mask, got {mask.dtype} {mask.shape}")
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    h = mask.shape[0]
    out = np.zeros_like(mask)
    rows: dict[int, NDArray[np.uint8]] = {}
    for i, width in enumerate(kernel.sum(axis=1).tolist()):
        if width == 0:
            continue
        row = rows.get(width)
        if row is None:
            row = rows[width] = cv2.dilate(mask, np.ones((1, width), np.uint8))
        dy = i - radius  # out[y] takes row[y + dy]
        if abs(dy) >= h:
            continue
        if dy >= 0:
            np.maximum(out[: h - dy], row[dy:], out=out[: h - dy])
        else:
            np.maximum(out[-dy:], row[: h + dy], out=out[-dy:])
    return out


def _mask(r: NDArray[np.float32], thr: float, cfg: ChangeConfig) -> BoolArray:
    mask = (r > thr).astype(np.uint8)
    if cfg.speck_px > 1:
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((cfg.speck_px, cfg.speck_px), np.uint8))
    return mask.astype(bool)
