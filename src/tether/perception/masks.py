"""Object masks: what differs from the empty cell, split by the colours each object role has.

The colours are learned from the demos themselves: every demo of a task moves one role's object
(its name says which), and its grasp keypoint lies on that object, so the changed pixels around
the grasp keypoint in the demo's first views are samples of that object's appearance. A
hue-saturation histogram per role then labels every changed pixel of a new view.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from tether.change import ChangeConfig, changed

BoolArray = NDArray[np.bool_]
H_BINS, S_BINS = 36, 16


def hs(image: NDArray[np.uint8]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Hue and saturation bin of every pixel."""
    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    h = np.minimum(hsv[..., 0].astype(np.int64) * H_BINS // 180, H_BINS - 1)
    s = np.minimum(hsv[..., 1].astype(np.int64) * S_BINS // 256, S_BINS - 1)
    return h, s


@dataclass(frozen=True)
class ShadeGate:
    """A changed pixel is an object only if its colour changed, or its brightness by more than a
    light drift or a shadow's edge can: a light that turns a few degrees brightens a far wall
    unevenly, which one gain for the whole image cannot follow, but it leaves the wall's
    chromaticity (its r:g:b) as it was. Pixels darker than ``dark`` keep the plain test (their
    chromaticity is noise)."""

    chroma: float = 0.03  # change of normalised r, g or b (each in 0..1) that counts
    ratio: float = 1.35  # brightness ratio to the empty cell (after the global gain) that counts
    dark: float = 60.0  # r + g + b below this in both images: chromaticity is not trusted


def shade_only(background: NDArray[np.uint8], image: NDArray[np.uint8], gate: ShadeGate,
               where: BoolArray | None = None) -> BoolArray:
    """Pixels whose difference from the background is a change of brightness alone, within
    ``gate.ratio`` of the image-wide brightness change; with ``where``, decided only there (the
    rest is False), which is all :func:`foreground` needs and a fraction of the work."""
    a = cv2.GaussianBlur(background.astype(np.float32), (5, 5), 0)
    b = cv2.GaussianBlur(image.astype(np.float32), (5, 5), 0)
    sa, sb = a.sum(axis=-1) + 1e-3, b.sum(axis=-1) + 1e-3
    lit = (sa > gate.dark) & (sb > gate.dark)
    g = float(np.median((sb / sa)[lit][::7])) if lit.sum() > 100 else 1.0

    def test(pa: NDArray[np.float32], pb: NDArray[np.float32], qa: NDArray[np.float32],
             qb: NDArray[np.float32], ok: BoolArray) -> BoolArray:
        chroma = np.abs(pb / qb[..., None] - pa / qa[..., None]).max(axis=-1)
        r = qb / (g * qa)
        return ok & (chroma < gate.chroma) & (r < gate.ratio) & (r > 1.0 / gate.ratio)

    if where is None:
        return test(a, b, sa, sb, lit)
    out = np.zeros(sa.shape, bool)
    idx = np.nonzero(where)
    out[idx] = test(a[idx], b[idx], sa[idx], sb[idx], lit[idx])
    return out


def foreground(background: NDArray[np.uint8], image: NDArray[np.uint8],
               cfg: ChangeConfig | None = None, gate: ShadeGate | None = ShadeGate()) -> BoolArray:
    """Pixels where the view differs from the empty cell (camera noise and light drift discounted;
    ``gate=None`` leaves out the brightness-only test)."""
    m = changed(background, image, cfg or ChangeConfig(floor=14.0, noise_sigmas=6.0))
    if gate is not None:
        m &= ~shade_only(background, image, gate, where=m)
    m8 = cv2.morphologyEx(m.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    return m8.astype(bool)


@dataclass
class RoleColours:
    """One hue-saturation histogram per object role, learned from labelled pixels."""

    hist: dict[str, NDArray[np.float64]]  # role -> (H_BINS, S_BINS), sums to 1
    samples: dict[str, int]

    @classmethod
    def learn(cls, samples: Mapping[str, Iterable[NDArray[np.uint8]]], smooth: float = 1.0) -> RoleColours:
        """``samples``: role -> arrays of RGB pixels ((N, 3) uint8) known to show that role."""
        hist, counts = {}, {}
        for role, chunks in samples.items():
            h = np.zeros((H_BINS, S_BINS))
            n = 0
            for px in chunks:
                px = np.asarray(px, np.uint8).reshape(-1, 1, 3)
                if not len(px):
                    continue
                hb, sb = hs(px)
                np.add.at(h, (hb.ravel(), sb.ravel()), 1.0)
                n += len(px)
            if n == 0:
                raise ValueError(f"no colour samples of the {role} role (do the demos show it?)")
            h = cv2.GaussianBlur(h, (3, 3), smooth)  # neighbouring bins: lighting shifts hue a little
            hist[role], counts[role] = h / h.sum(), n
        return cls(hist, counts)

    @property
    def roles(self) -> list[str]:
        return list(self.hist)

    def label(self, image: NDArray[np.uint8], mask: BoolArray, min_likelihood: float = 2e-4
              ) -> dict[str, BoolArray]:
        """Each masked pixel to the role whose colours explain it best (none when no role does)."""
        h, s = hs(image)
        roles = self.roles
        like = np.stack([self.hist[r][h, s] for r in roles])  # (R, H, W)
        best = like.argmax(axis=0)
        ok = mask & (like.max(axis=0) > min_likelihood)
        out = {}
        for i, r in enumerate(roles):
            m = (ok & (best == i)).astype(np.uint8)
            m = cv2.morphologyEx(m, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
            out[r] = m.astype(bool)
        return out


def disc_pixels(image: NDArray[np.uint8], mask: BoolArray, center: NDArray[np.float64], radius: float
                ) -> NDArray[np.uint8]:
    """The RGB values of masked pixels within ``radius`` of ``center`` (u, v)."""
    hgt, wid = mask.shape
    v, u = np.ogrid[:hgt, :wid]
    near = (u - center[0]) ** 2 + (v - center[1]) ** 2 <= radius**2
    return image[mask & near]


@dataclass(frozen=True)
class Silhouette:
    """The shape of an object's largest blob in one view, in the two numbers that tell how it stands.

    ``aspect`` is its height over its width (a standing pineapple is taller than wide, a lying one
    wider); ``flare`` is the width of its top third over that of its bottom third (an upright bowl
    shows its rim on top, wider than its foot; turned over, the other way round).
    """

    aspect: float
    flare: float
    pixels: int


def silhouette(mask: BoolArray, min_pixels: int = 20) -> Silhouette | None:
    m = mask.astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m)
    if n < 2:
        return None
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[k, cv2.CC_STAT_AREA] < min_pixels:
        return None
    ys, xs = np.nonzero(labels == k)
    y0, y1 = int(ys.min()), int(ys.max())
    h = y1 - y0 + 1
    lo = np.full(h, np.iinfo(np.int64).max)
    hi = np.full(h, -1)
    np.minimum.at(lo, ys - y0, xs)
    np.maximum.at(hi, ys - y0, xs)
    widths = np.where(hi >= 0, hi - lo + 1, 0)
    third = max(h // 3, 1)
    top, bottom = widths[:third], widths[-third:]
    flare = float(np.median(top[top > 0])) / max(float(np.median(bottom[bottom > 0])), 1.0)
    return Silhouette(h / float(xs.max() - xs.min() + 1), flare, int(len(ys)))
