"""Weight-free keypoint matching with dense RootSIFT, restricted to what changed.

Demo and scene images come from the same static camera, so most pixels show the same thing (up
to camera noise, exposure and lighting, which :mod:`tether.change` discounts). Searching
only where the two images differ is much cheaper and removes most far-off matches; a keypoint on
something that did not change (a shelf board) maps to itself. Inside the changed region each query
is matched by an upright RootSIFT descriptor of a fixed patch: a coarse dense grid first, then a
step-1 refinement with a parabola fit, then a back-match into the source as a consistency check.

Everything is kept per image and computed at most once: a scene image is matched against every
demo and a demo image against every scene. That is the image's colour planes at both levels, its
smoothed copy for the change mask, its coarse grid (filled lazily, only the points a search needs)
and the descriptors at the pixels searched so far (a SIFT descriptor at a pixel does not depend on
the crop it is described in). With a :class:`FeatureCache` attached, the described part of a
persistent (demo) view's grid is stored on disk as OpenCV's raw uint8 histograms, so later runs
load it instead of describing it again; the RootSIFT derived from them is bit-identical.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from tether.change import ChangeConfig, changed_smoothed, dilate_ellipse, smooth
from tether.change import changed as changed_pixels
from tether.correspondence.base import MatchResult, View, check_pixels, image_digest, inside
from tether.correspondence.feature_cache import CachedFeatures

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

# OpenCV's SIFT descriptor spans 4 histogram bins of 3 * (size / 2) pixels each: 6 * size in all.
_SIFT_SPAN_PER_SIZE = 6.0
# Half-diagonal reach of the sampled window, as a multiple of the keypoint size.
_SIFT_REACH_PER_SIZE = 1.5 * np.sqrt(2.0) * 2.5
SIFT_FEATURE_VERSION = 2  # bump when the stored grid's layout or meaning changes (2: described part)


@dataclass(frozen=True)
class ChangeMaskConfig:
    """Where the source and target images differ, grown so whole patches around changes count."""

    change: ChangeConfig = field(default_factory=ChangeConfig)  # noise-robust: see tether.change
    dilation_px: float = 16.0  # at reference_width; about half the matching patch
    reference_width: int = 640
    max_fraction: float = 0.5  # above this the camera or lighting changed: do not restrict


def change_mask(source: NDArray[np.uint8], target: NDArray[np.uint8],
                cfg: ChangeMaskConfig) -> BoolArray | None:
    """Dilated mask of pixels that differ, or None when it cannot restrict the search.

    None means "search everywhere": the images differ in size (not the same camera), or so much
    changed that the mask is no longer informative.
    """
    if source.shape != target.shape:
        return None
    return _grown(changed_pixels(source, target, cfg.change), cfg)


def _grown(changed: BoolArray, cfg: ChangeMaskConfig) -> BoolArray | None:
    """The changed pixels dilated by the patch radius, or None when too much changed."""
    r = max(1, round(cfg.dilation_px * changed.shape[1] / cfg.reference_width))
    mask = dilate_ellipse(changed.astype(np.uint8), r).astype(bool)
    if mask.mean() > cfg.max_fraction:
        return None
    return mask


def split_unchanged(
    px: FloatArray, ok: BoolArray, mask: BoolArray | None
) -> tuple[FloatArray, IntArray]:
    """Confidence 1 for in-image queries on unchanged pixels (they map to themselves), and the
    indices of the queries that still need a search."""
    conf = np.zeros(len(px))
    if mask is None:
        return conf, np.flatnonzero(ok)
    h, w = mask.shape
    qi = np.round(px).astype(np.int64)
    static = ok & ~mask[np.clip(qi[:, 1], 0, h - 1), np.clip(qi[:, 0], 0, w - 1)]
    conf[static] = 1.0  # nothing but camera noise changed in the patch around it
    return conf, np.flatnonzero(ok & ~static)


@dataclass(frozen=True)
class SiftConfig:
    """Parameters of :class:`ClassicalMatcher`; pixel sizes are at ``reference_width``."""

    patch_px: float = 32.0  # descriptor footprint
    reference_width: int = 640
    coarse_scale: float = 0.5  # the coarse pass runs at half resolution: ~9x cheaper, as accurate
    coarse_step: int = 2  # grid step of the coarse pass, in coarse-image pixels
    coarse_candidates: int = 2  # coarse peaks refined per query
    refine_radius: int = 3  # full-resolution pixels around a coarse peak, searched at step 1
    search_radius_fraction: float = 0.6  # max displacement, as a fraction of the image width
    back_tolerance_px: float = 4.0  # a back-match further than this from the query is suspect
    back_penalty: float = 0.25  # confidence factor for a failed back-match
    change: ChangeMaskConfig = field(default_factory=ChangeMaskConfig)
    use_change_mask: bool = True
    color: str = "lab"  # "lab": describe lightness and both colour axes (3x cost); or "gray"
    # planes of the coarse pass (None: as ``color``). "gray" there describes a third of the
    # coarse points' histograms; the step-1 refinement still decides in ``color``
    coarse_color: str | None = None

    @property
    def coarse_planes(self) -> str:
        return self.color if self.coarse_color is None else self.coarse_color


def _channels(image: NDArray[np.uint8], mode: str) -> list[NDArray[np.uint8]]:
    """Image planes to describe: grey alone, or CIELAB lightness and both colour axes."""
    if mode == "gray":
        return [cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)]
    lab = cv2.cvtColor(image, cv2.COLOR_RGB2LAB)
    return [np.ascontiguousarray(lab[..., i]) for i in range(3)]


class _Level:
    """One image at one scale, with the SIFT keypoint size and pyramid layer that fit the patch."""

    def __init__(self, planes: list[NDArray[np.uint8]], scale: float, patch_px: float) -> None:
        if scale != 1.0:
            h, w = planes[0].shape
            size = (max(8, round(w * scale)), max(8, round(h * scale)))
            planes = [cv2.resize(p, size, interpolation=cv2.INTER_AREA) for p in planes]
        self.planes = planes
        self.shape: tuple[int, int] = planes[0].shape[:2]
        self.scale = scale
        self.size = patch_px * scale / _SIFT_SPAN_PER_SIZE
        # OpenCV blurs pyramid layer l with sigma 1.6 * 2^(l/3); pick the one nearest size / 2
        # (a keypoint's size is twice its scale), which keeps the similarity surface smooth.
        self.layer = int(np.clip(round(3 * np.log2(max(self.size / 2, 1e-3) / 1.6)), 0, 3))
        self.margin = int(np.ceil(_SIFT_REACH_PER_SIZE * self.size + 6 * 1.6 * 2 ** (self.layer / 3)))

    def to_level(self, full_px: FloatArray) -> FloatArray:
        return (full_px + 0.5) * self.scale - 0.5

    def to_full(self, level_px: FloatArray) -> FloatArray:
        return (level_px + 0.5) / self.scale - 0.5


def _raw_sift(sift: cv2.SIFT, level: _Level, pts: IntArray) -> NDArray[np.float32]:
    """OpenCV's SIFT histograms at integer pixels of a level, planes side by side; one compute
    call per plane. (OpenCV quantises them to integers in 0..255, so uint8 holds them exactly.)

    The image is cropped to the points' bounding box plus the descriptor reach, because OpenCV
    builds the Gaussian pyramid of the whole image it is given.
    """
    dim = 128 * len(level.planes)
    if len(pts) == 0:
        return np.zeros((0, dim), np.float32)
    h, w = level.shape
    m = level.margin
    x0, y0 = max(0, int(pts[:, 0].min()) - m), max(0, int(pts[:, 1].min()) - m)
    x1, y1 = min(w, int(pts[:, 0].max()) + m + 1), min(h, int(pts[:, 1].max()) + m + 1)
    # octave 0 and a fixed layer: OpenCV then builds one octave instead of the full pyramid
    octave = level.layer << 8
    kps = [cv2.KeyPoint(float(u - x0), float(v - y0), level.size, 0.0, 0.0, octave)
           for u, v in pts]
    parts = []
    for plane in level.planes:
        crop = np.ascontiguousarray(plane[y0:y1, x0:x1])
        out_kps, desc = sift.compute(crop, kps)
        if desc is None or len(out_kps) != len(kps):
            raise RuntimeError("OpenCV SIFT dropped keypoints; cannot align descriptors")
        parts.append(desc.astype(np.float32))
    return np.concatenate(parts, axis=1)


def _root_from_raw(raw: NDArray[Any], n_planes: int) -> NDArray[np.float32]:
    """RootSIFT (unit L2 norm) of raw histograms, whether fresh (float32) or stored (uint8)."""
    n, dim = raw.shape
    d = raw.astype(np.float32).reshape(n, n_planes, dim // n_planes)  # one copy, then in place
    d /= d.sum(axis=2, keepdims=True) + 1e-12
    np.sqrt(d, out=d)
    # each plane's RootSIFT has unit norm; the concatenation is rescaled to unit norm too
    d /= np.float32(np.sqrt(n_planes))
    return d.reshape(n, dim)


def _root_sift(sift: cv2.SIFT, level: _Level, pts: IntArray) -> NDArray[np.float32]:
    """RootSIFT descriptors (unit L2 norm) at integer pixels of a level."""
    return _root_from_raw(_raw_sift(sift, level, pts), len(level.planes))


def _dot_rows(a: NDArray[np.float32], v: NDArray[np.float32]) -> NDArray[np.float32]:
    """``a @ v`` without BLAS: numpy's own loop is as fast single-threaded, gives each row the same
    bits whatever the other rows, and does not start BLAS threads; those spin against the other
    camera's thread (and anything else on a busy machine), 25x slower on 2 loaded cores."""
    return np.einsum("ij,j->i", a, v)


def _parabola_offset(left: float, mid: float, right: float) -> float:
    """Sub-pixel peak offset in [-0.5, 0.5] from three samples around a maximum."""
    denom = left - 2.0 * mid + right
    if denom >= 0.0:
        return 0.0
    return float(np.clip(0.5 * (left - right) / denom, -0.5, 0.5))


def _peaks(scores: FloatArray, pts: IntArray, n: int, min_sep: float) -> list[int]:
    """Indices of up to ``n`` best scores that are at least ``min_sep`` apart."""
    order = np.argsort(-scores)
    chosen: list[int] = []
    for i in order:
        if len(chosen) == n:
            break
        if all(np.hypot(*(pts[i] - pts[j])) >= min_sep for j in chosen):
            chosen.append(int(i))
    return chosen


class _DenseGrid:
    """The coarse lattice of one image and the descriptors computed on it so far.

    Descriptors are kept compactly, in the order they were described (a dense array of the whole
    lattice would be touched sparsely, and fresh pages are costly where the kernel backs them
    with huge pages). ``keep_raw`` also keeps OpenCV's raw uint8 histograms of the described
    points, so the described part can be stored on disk (a demo image's grid, with a feature
    cache attached).
    """

    def __init__(self, level: _Level, step: int, keep_raw: bool = False) -> None:
        h, w = level.shape
        gx, gy = np.meshgrid(np.arange(0, w, step), np.arange(0, h, step))
        self.lvl = np.column_stack([gx.ravel(), gy.ravel()]).astype(np.int64)
        self.full = level.to_full(self.lvl.astype(np.float64))
        self.dim = 128 * len(level.planes)
        self.slot = np.full(len(self.lvl), -1, np.int32)  # lattice point -> row, -1: not yet
        # RootSIFT rounded to float16 (the grid's precision, also what a stored grid gives back)
        # but held as float32: every search reads hundreds of rows, converting them each time
        # cost more than the memory (rows are only kept for described points)
        self.desc = np.zeros((0, self.dim), np.float32)
        self.raw: NDArray[np.uint8] | None = np.zeros((0, self.dim), np.uint8) if keep_raw else None
        self.count = 0
        self.stored = 0  # points described when the grid was last stored on disk
        self._lock = threading.Lock()

    @property
    def done(self) -> BoolArray:
        """Which lattice points are described."""
        return self.slot >= 0

    def _append(self, need: IntArray, desc: NDArray[np.float32], raw: NDArray[np.uint8] | None) -> None:
        end = self.count + len(need)
        if end > len(self.desc):
            size = min(len(self.lvl), max(end, 2 * len(self.desc), 1024))
            self.desc = _grown_rows(self.desc, self.count, size)
            if self.raw is not None:
                self.raw = _grown_rows(self.raw, self.count, size)
        self.desc[self.count : end] = desc
        if self.raw is not None and raw is not None:
            self.raw[self.count : end] = raw
        self.slot[need] = np.arange(self.count, end, dtype=np.int32)
        self.count = end

    def describe(self, sift: cv2.SIFT, level: _Level, idx: IntArray) -> NDArray[np.float32]:
        with self._lock:
            need = idx[self.slot[idx] < 0]
            if len(need):
                raw = _raw_sift(sift, level, self.lvl[need])
                raw_u8 = None
                if self.raw is not None:
                    raw_u8 = raw.astype(np.uint8)
                    if not np.array_equal(raw_u8, raw):  # an OpenCV whose histograms are not 8-bit
                        self.raw = raw_u8 = None  # nothing to store exactly
                self._append(need, _half(_root_from_raw(raw, len(level.planes))), raw_u8)
            return self.desc[self.slot[idx]]

    def load(self, idx: IntArray, raw: NDArray[np.uint8], n_planes: int) -> None:
        """Set distinct points ``idx`` of a fresh grid from stored raw histograms."""
        with self._lock:
            if self.count:
                raise RuntimeError("a grid is loaded before anything is described in it")
            self._append(idx, _half(_root_from_raw(raw, n_planes)), raw if self.raw is not None else None)
            self.stored = self.count

    def described(self) -> tuple[IntArray, NDArray[np.uint8]] | None:
        """The described points and their raw histograms (None when they are not kept)."""
        with self._lock:
            if self.raw is None:
                return None
            idx = np.flatnonzero(self.slot >= 0)
            return idx, self.raw[self.slot[idx]]


def _half(d: NDArray[np.float32]) -> NDArray[np.float32]:
    """Rounded to float16 precision, kept as float32."""
    return d.astype(np.float16).astype(np.float32)


def _grown_rows(a: NDArray[Any], used: int, size: int) -> NDArray[Any]:
    out = np.zeros((size, a.shape[1]), a.dtype)
    out[:used] = a[:used]
    return out


class _PixelDescriptors:
    """OpenCV's raw SIFT histograms of one level, described on demand and kept by pixel.

    A descriptor at a pixel does not depend on the crop it was described in (the crop's margin
    covers the descriptor's reach and the blur's; a test checks it), so each pixel of an image is
    described once however many demos or decisions ask for it. Histograms are kept as uint8
    (OpenCV's own values, exact); at most ``max_pixels`` per image, after which it starts afresh.
    """

    def __init__(self, level: _Level, max_pixels: int) -> None:
        self.level = level
        self.max_pixels = max_pixels
        self.row = np.full(level.shape, -1, np.int32)  # pixel -> row of ``raw``, -1: not yet
        self.raw = np.zeros((0, 128 * len(level.planes)), np.uint8)
        self.count = 0
        self._lock = threading.Lock()  # one image in both camera threads must not corrupt it

    def describe(self, sift: cv2.SIFT, pts: IntArray) -> NDArray[np.float32]:
        """RootSIFT at integer pixels (u, v) of the level, bit-identical to :func:`_root_sift`."""
        with self._lock:
            return self._describe(sift, pts)

    def _describe(self, sift: cv2.SIFT, pts: IntArray) -> NDArray[np.float32]:
        n_planes = len(self.level.planes)
        if len(pts) == 0:
            return np.zeros((0, self.raw.shape[1]), np.float32)
        rows = self.row[pts[:, 1], pts[:, 0]]
        missing = rows < 0
        if missing.any():
            new = np.unique(pts[missing], axis=0)
            if self.count + len(new) > self.max_pixels:  # full: forget, keep only what is asked now
                self.row.fill(-1)
                self.count = 0
                new = np.unique(pts, axis=0)
                if len(new) > self.max_pixels:  # more than fits at all: describe without keeping
                    return _root_sift(sift, self.level, pts)
            raw = _raw_sift(sift, self.level, new)
            raw_u8 = raw.astype(np.uint8)
            if not np.array_equal(raw_u8, raw):  # an OpenCV whose histograms are not 8-bit
                return _root_sift(sift, self.level, pts)
            end = self.count + len(new)
            if end > len(self.raw):
                grown = np.zeros((min(self.max_pixels, max(end, 2 * len(self.raw), 256)), self.raw.shape[1]),
                                 np.uint8)
                grown[: self.count] = self.raw[: self.count]
                self.raw = grown
            self.raw[self.count : end] = raw_u8
            self.row[new[:, 1], new[:, 0]] = np.arange(self.count, end, dtype=np.int32)
            self.count = end
            rows = self.row[pts[:, 1], pts[:, 0]]
        return _root_from_raw(self.raw[rows], n_planes)

    @property
    def nbytes(self) -> int:
        return self.row.nbytes + self.raw.nbytes


class _ImageFeatures:
    """Everything the matcher keeps of one image: its planes at both levels, its smoothed copy for
    the change mask, its coarse grid and the descriptors described at its pixels so far. A scene
    image is compared with every demo and a demo image with every scene, so all of it is computed
    once per image, not once per match."""

    def __init__(self, image: NDArray[np.uint8], cfg: SiftConfig, max_pixels: int) -> None:
        planes = _channels(image, cfg.color)
        coarse = planes if cfg.coarse_planes == cfg.color else _channels(image, cfg.coarse_planes)
        patch = cfg.patch_px * image.shape[1] / cfg.reference_width
        self.fine = _Level(planes, 1.0, patch)
        self.coarse = _Level(coarse, cfg.coarse_scale, patch)
        self.fine_px = _PixelDescriptors(self.fine, max_pixels)
        # coarse descriptors outside the grid: only queries and back-match starts, a few per match
        self.coarse_px = _PixelDescriptors(self.coarse, max(1, max_pixels // 8))
        self.grid: _DenseGrid | None = None
        # made now, not when first needed: the caller's array may be a buffer it later overwrites.
        # Kept as planes (a channels-last view of them): the change residual is computed one
        # channel at a time, several times faster on contiguous planes, with the same values
        self.smoothed: NDArray[np.float32] | None = None
        if cfg.use_change_mask:
            f = smooth(image, cfg.change.change)
            self.smoothed = np.ascontiguousarray(np.moveaxis(f, -1, 0)).transpose(1, 2, 0)


class ClassicalMatcher(CachedFeatures):
    """Dense RootSIFT matcher restricted to the changed region; weight-free and CPU-only."""

    name = "sift"
    privileged = False
    parallel_views = True  # caches are per image, so the two cameras can be matched concurrently

    def __init__(self, config: SiftConfig | None = None) -> None:
        self.config = config or SiftConfig()
        if self.config.coarse_step < 1 or self.config.refine_radius < 1:
            raise ValueError("coarse_step and refine_radius must be >= 1")
        for name in ("color", "coarse_color"):
            value = getattr(self.config, name)
            if value not in ("lab", "gray") and not (name == "coarse_color" and value is None):
                raise ValueError(f"{name} must be 'lab' or 'gray', got {value!r}")
        if not 0.0 < self.config.coarse_scale <= 1.0:
            raise ValueError("coarse_scale must be in (0, 1]")
        self._sift = cv2.SIFT_create()
        # features per image, filled in lazily: demo images recur across decisions and the scene
        # image across demos, so each plane, grid point and pixel is described at most once
        self._images: OrderedDict[bytes, _ImageFeatures] = OrderedDict()
        self._lock = threading.Lock()  # the two camera threads share the LRU
        self.cache_size = 24  # images kept: 10 demos x 2 views and the two scene views
        self.max_pixels = 16384  # described full-resolution pixels kept per image (6 MB of LAB histograms)

    @staticmethod
    def image_key(image: NDArray[np.uint8]) -> bytes:
        return image_digest(image)

    def feature_description(self) -> dict[str, Any]:
        # only what shapes the coarse grid and its descriptors: search settings can change freely
        c = self.config
        return {"backend": self.name, "version": SIFT_FEATURE_VERSION, "opencv": cv2.__version__,
                "patch_px": c.patch_px, "reference_width": c.reference_width,
                "coarse_scale": c.coarse_scale, "coarse_step": c.coarse_step, "color": c.color,
                **({"coarse_color": c.coarse_planes} if c.coarse_planes != c.color else {})}

    def _features(self, view: View) -> tuple[bytes, _ImageFeatures]:
        """The view's kept features (made on first sight; least recently used ones are dropped)."""
        image = view.image
        cfg = self.config
        key = view.content_key() + cfg.color.encode() + (b"" if cfg.coarse_planes == cfg.color
                                                          else b"/" + cfg.coarse_planes.encode())
        with self._lock:
            feats = self._images.get(key)
            if feats is not None:
                self._images.move_to_end(key)
                return key, feats
        made = _ImageFeatures(image, self.config, self.max_pixels)  # outside the lock: both threads
        with self._lock:
            feats = self._images.setdefault(key, made)  # the other thread may have made it first
            self._images.move_to_end(key)
            while len(self._images) > self.cache_size:
                self._images.popitem(last=False)
        return key, feats

    def _grid(self, key: bytes, feats: _ImageFeatures, persistent: bool = False) -> _DenseGrid:
        """The image's coarse grid; a persistent view's starts from its stored part, if any."""
        if feats.grid is None:
            stored = persistent and self.feature_cache is not None
            grid = _DenseGrid(feats.coarse, self.config.coarse_step, keep_raw=stored)
            if stored:
                self._load_grid(grid, len(feats.coarse.planes), self._disk_key(key))
            feats.grid = grid
        return feats.grid

    @staticmethod
    def _disk_key(key: bytes) -> str:
        # the memory key already names the content, shape and colour mode: hash it short
        return hashlib.blake2b(key, digest_size=16).hexdigest()

    def _load_grid(self, grid: _DenseGrid, n_planes: int, disk_key: str) -> None:
        """Start a demo image's grid from the part of it stored by earlier runs.

        The grid stays lazy: describing a whole 640x480 grid takes about 0.37 s, while one
        decision's search describes about a tenth of a demo's grid, so storing only what was
        described keeps the first decision on new demos cheap and later runs skip even that.
        """
        stored = self._cache_get(disk_key)
        if stored is None:
            return
        idx, raw = stored.get("idx"), stored.get("raw")
        n, dim = len(grid.lvl), grid.dim
        if (idx is not None and raw is not None and idx.ndim == 1 and raw.dtype == np.uint8
                and raw.shape == (len(idx), dim) and np.issubdtype(idx.dtype, np.integer)
                and (len(idx) == 0 or (idx.min() >= 0 and idx.max() < n))
                and bool(np.all(np.diff(idx) > 0))):  # distinct, as stored
            grid.load(idx.astype(np.int64), raw, n_planes)
        else:
            self._cache_discard(disk_key)  # another layout under this key: describe afresh

    def _store_grid(self, grid: _DenseGrid, disk_key: str) -> None:
        """Store the described part of a demo image's grid when it has grown by a quarter."""
        grown = grid.count - grid.stored
        if grown < max(64, grid.stored // 4):
            return
        part = grid.described()
        if part is None:
            return
        idx, raw = part
        grid.stored = len(idx)
        self._cache_put(disk_key, {"idx": idx.astype(np.int32), "raw": raw})

    # --- one search direction ----------------------------------------------------------------

    def _lattice(self, key: bytes, feats: _ImageFeatures, centers: FloatArray, radius: float,
                 region: BoolArray | None, persistent: bool = False
                 ) -> tuple[IntArray, FloatArray, NDArray[np.float32]]:
        """Coarse grid points worth considering (level px, full-resolution px, descriptors)."""
        grid = self._grid(key, feats, persistent)
        lvl, full = grid.lvl, grid.full
        fh, fw = feats.fine.shape
        fi = np.clip(np.round(full).astype(np.int64), 0, [fw - 1, fh - 1])
        keep = np.ones(len(lvl), bool)
        if region is not None:
            keep &= region[fi[:, 1], fi[:, 0]]
        if np.isfinite(radius):
            near = np.zeros(len(lvl), bool)
            for c in centers:
                near |= np.hypot(full[:, 0] - c[0], full[:, 1] - c[1]) <= radius
            keep &= near
        idx = np.flatnonzero(keep)
        desc = grid.describe(self._sift, feats.coarse, idx)
        if persistent and self.feature_cache is not None:
            self._store_grid(grid, self._disk_key(key))
        return lvl[idx], full[idx], desc

    def _find(self, key: bytes, feats: _ImageFeatures, centers: FloatArray,
              q_coarse: NDArray[np.float32],
              q_fine: NDArray[np.float32], region: BoolArray | None, radius: float,
              persistent: bool = False) -> tuple[IntArray, FloatArray, FloatArray, NDArray[np.float32]]:
        """Best match of each query descriptor near its centre.

        Returns integer pixels, sub-pixel offsets, similarity in [0, 1] and the fine descriptor
        at each integer match (for the back-match).
        """
        cfg = self.config
        k = len(centers)
        shape = feats.fine.shape
        _, full, d_coarse = self._lattice(key, feats, centers, radius, region, persistent)
        sep = max(2.0, 0.5 * cfg.patch_px * shape[1] / cfg.reference_width)
        starts: list[list[IntArray]] = []
        for i in range(k):
            sel = np.flatnonzero(np.hypot(*(full - centers[i]).T) <= radius)
            if len(sel) == 0:  # nothing to search: stay put and let the fine pass decide
                starts.append([np.round(centers[i]).astype(np.int64)])
                continue
            sims = _dot_rows(d_coarse[sel], q_coarse[i])
            best = _peaks(sims, full[sel], cfg.coarse_candidates, sep)
            starts.append([np.round(full[sel[j]]).astype(np.int64) for j in best])
        # one fine window per start, all described in a single call
        r = cfg.refine_radius
        oy, ox = np.mgrid[-r : r + 1, -r : r + 1]
        offsets = np.column_stack([ox.ravel(), oy.ravel()]).astype(np.int64)
        h, w = shape
        windows = [np.clip(st + offsets, 0, [w - 1, h - 1]) for row in starts for st in row]
        d_fine = feats.fine_px.describe(self._sift, np.concatenate(windows))
        n_off = len(offsets)
        best_px = np.zeros((k, 2), np.int64)
        sub = np.zeros((k, 2))
        score = np.zeros(k)
        desc = np.zeros((k, d_fine.shape[1]), np.float32)
        j = 0
        for i, row in enumerate(starts):
            best = -np.inf
            for _ in row:
                win, dw = windows[j], d_fine[j * n_off : (j + 1) * n_off]
                j += 1
                sims = _dot_rows(dw, q_fine[i]).astype(np.float64)
                a = int(np.argmax(sims))
                if sims[a] <= best:
                    continue
                best = sims[a]
                grid = sims.reshape(2 * r + 1, 2 * r + 1)
                yy, xx = divmod(a, 2 * r + 1)
                du = _parabola_offset(*grid[yy, xx - 1 : xx + 2]) if 0 < xx < 2 * r else 0.0
                dv = _parabola_offset(*grid[yy - 1 : yy + 2, xx]) if 0 < yy < 2 * r else 0.0
                score[i], best_px[i], sub[i], desc[i] = best, win[a], (du, dv), dw[a]
        return best_px, sub, np.clip(score, 0.0, 1.0), desc

    # --- the Matcher interface ---------------------------------------------------------------

    def match(self, source: View, pixels: FloatArray, target: View) -> MatchResult:
        """Where each source pixel went in the target; unchanged pixels map to themselves."""
        cfg = self.config
        px = check_pixels(pixels, source)
        out = px.copy()
        ok = inside(px, source)
        if not ok.any():
            return MatchResult(out, np.zeros(len(px)))
        same_camera = source.image.shape == target.image.shape
        q_int = np.round(px).astype(np.int64)
        tw = target.image.shape[1]
        radius = cfg.search_radius_fraction * tw if same_camera else np.inf
        s_key, s = self._features(source)
        t_key, t = self._features(target)
        mask = None
        if cfg.use_change_mask and same_camera:
            assert s.smoothed is not None and t.smoothed is not None
            mask = _grown(changed_smoothed(s.smoothed, t.smoothed, cfg.change.change), cfg.change)
        conf, todo = split_unchanged(px, ok, mask)
        if len(todo) == 0:
            return MatchResult(out, conf)

        q = px[todo]
        qi = q_int[todo]
        qc = np.round(s.coarse.to_level(q)).astype(np.int64)
        q_coarse = s.coarse_px.describe(self._sift, qc)
        q_fine = s.fine_px.describe(self._sift, qi)
        t_px, t_sub, sim, t_desc = self._find(t_key, t, q, q_coarse, q_fine, mask, radius,
                                              target.persistent)

        # back-match: the target patch, searched for in the source, should land on the query
        tc = np.round(t.coarse.to_level(t_px.astype(np.float64))).astype(np.int64)
        b_coarse = t.coarse_px.describe(self._sift, tc)
        b_px, _, _, _ = self._find(s_key, s, t_px.astype(np.float64), b_coarse, t_desc,
                                   mask, radius, source.persistent)
        back_err = np.hypot(*(b_px - qi).T)
        factor = np.where(back_err <= cfg.back_tolerance_px, 1.0, cfg.back_penalty)

        # the query's own sub-pixel position is carried over (descriptors sit on integer pixels)
        out[todo] = t_px + t_sub + (q - qi)
        conf[todo] = sim * factor
        return MatchResult(out, conf)
