"""The on-disk feature cache, and the dense and SIFT matchers using it for persistent views."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from tether.correspondence import classical
from tether.correspondence.base import View
from tether.correspondence.classical import ClassicalMatcher, SiftConfig
from tether.correspondence.feature_cache import FeatureCache, fingerprint, image_key
from tether.summary import CACHE_DIR, feature_cache_dir

H, W = 120, 160
SHIFT = (9, -5)
PATCH = (50, 40, 110, 90)  # x0, y0, x1, y1 of the object that moves


def _texture(rng: np.random.Generator, h: int, w: int, n: int) -> np.ndarray:
    img = np.full((h, w, 3), 110, np.uint8)
    for _ in range(n):
        c = (int(rng.integers(0, w)), int(rng.integers(0, h)))
        axes = (int(rng.integers(2, 7)), int(rng.integers(2, 7)))
        color = tuple(int(x) for x in rng.integers(0, 256, 3))
        cv2.ellipse(img, c, axes, float(rng.uniform(0, 180)), 0, 360, color, -1, cv2.LINE_AA)
    return cv2.GaussianBlur(img, (3, 3), 0.8)


@pytest.fixture(scope="module")
def images() -> tuple[np.ndarray, np.ndarray]:
    """A demo image and a scene in which one textured patch moved by SHIFT."""
    bg = _texture(np.random.default_rng(3), H, W, 90)
    x0, y0, x1, y1 = PATCH
    obj = (0.5 * _texture(np.random.default_rng(5), y1 - y0, x1 - x0, 30) + [120, 60, 0]).astype(np.uint8)
    demo, scene = bg.copy(), bg.copy()
    demo[y0:y1, x0:x1] = obj
    dx, dy = SHIFT
    scene[y0 + dy : y1 + dy, x0 + dx : x1 + dx] = obj
    return demo, scene


QUERIES = np.array([[70.3, 55.6], [90.0, 70.2], [20.0, 20.0]])  # two on the object, one static


# --- FeatureCache ------------------------------------------------------------------------------


def test_round_trip_and_miss(tmp_path):
    cache = FeatureCache(tmp_path)
    assert cache.get("fp", "k") is None
    arrays = {"a": np.arange(6, dtype=np.float16).reshape(2, 3), "b": np.array([3, 4], np.int64)}
    path = cache.put("fp", "k", arrays, {"backend": "test"})
    assert path == tmp_path / "fp" / "k.npz" and (tmp_path / "fp" / "matcher.json").exists()
    got = cache.get("fp", "k")
    assert got is not None and set(got) == {"a", "b"}
    for name, a in arrays.items():
        assert got[name].dtype == a.dtype
        np.testing.assert_array_equal(got[name], a)
    assert cache.get("other", "k") is None and cache.get("fp", "other") is None
    assert not list((tmp_path / "fp").glob("*.tmp"))  # the temporary file was moved into place


@pytest.mark.parametrize("content", [b"", b"not a zip file", b"PK\x03\x04truncated"])
def test_corrupt_entry_is_a_miss_and_removed(tmp_path, content):
    cache = FeatureCache(tmp_path)
    path = cache.put("fp", "k", {"a": np.zeros(3)})
    path.write_bytes(content)
    assert cache.get("fp", "k") is None
    assert not path.exists()


def test_keys():
    img = np.zeros((4, 5, 3), np.uint8)
    assert image_key(img) == image_key(img.copy())
    changed = img.copy()
    changed[1, 2, 0] = 1
    assert image_key(changed) != image_key(img)
    assert image_key(np.zeros((5, 4, 3), np.uint8)) != image_key(img)  # same bytes, other shape
    assert fingerprint({"a": 1, "b": 2}) == fingerprint({"b": 2, "a": 1})
    assert fingerprint({"a": 1}) != fingerprint({"a": 2})
    assert feature_cache_dir(Path("/data/ds")) == Path("/data/ds") / CACHE_DIR / "features"


# --- dense matchers (a cheap stand-in for XFeat / DINOv2) ----------------------------------------


torch = pytest.importorskip("torch")
from tether.correspondence.xfeat import DenseMapMatcher, DescriptorMap  # noqa: E402


class CountingDense(DenseMapMatcher):
    """Colour and gradients per 4x4 cell as 'descriptors'; counts how often it is run."""

    name = "counting"

    def __init__(self, gain: float = 1.0) -> None:
        super().__init__()
        self.gain = gain
        self.calls = 0

    def feature_description(self) -> dict:
        return {**super().feature_description(), "gain": self.gain}

    def compute_map(self, image: np.ndarray) -> DescriptorMap:
        self.calls += 1
        x = torch.from_numpy(image.astype(np.float32) / 255.0).permute(2, 0, 1)
        gx, gy = torch.diff(x, dim=2, prepend=x[:, :, :1]), torch.diff(x, dim=1, prepend=x[:, :1])
        f = torch.nn.functional.avg_pool2d(torch.cat([x, gx, gy]) * self.gain, 4) + 1e-3
        return DescriptorMap(torch.nn.functional.normalize(f, dim=0), image.shape[:2],
                             (float(image.shape[0]), float(image.shape[1])))


def test_dense_second_instance_loads_from_disk(tmp_path, images):
    demo, scene = images
    first = CountingDense()
    first.attach_cache(FeatureCache(tmp_path))
    r1 = first.match(View(demo, "left", persistent=True), QUERIES, View(scene, "left"))
    assert first.calls == 2
    assert len(list(tmp_path.rglob("*.npz"))) == 1  # the demo only: the scene is not persistent
    second = CountingDense()
    second.attach_cache(FeatureCache(tmp_path))
    m = second.descriptor_map(demo, persistent=True)
    assert second.calls == 0 and m.fmap.dtype == torch.float32
    np.testing.assert_array_equal(m.fmap.numpy(), first.descriptor_map(demo).fmap.numpy())
    r2 = second.match(View(demo, "left", persistent=True), QUERIES, View(scene, "left"))
    assert second.calls == 1  # the scene
    np.testing.assert_array_equal(r1.pixels, r2.pixels)  # stored float16 = the map used in memory
    np.testing.assert_array_equal(r1.confidence, r2.confidence)


def test_dense_misses_on_changed_image_or_matcher(tmp_path, images):
    demo, _ = images
    cache = FeatureCache(tmp_path)
    m = CountingDense()
    m.attach_cache(cache)
    m.descriptor_map(demo, persistent=True)
    other = demo.copy()
    other[0, 0] += 1  # a re-recorded demo
    m.descriptor_map(other, persistent=True)
    assert m.calls == 2
    changed = CountingDense(gain=2.0)
    assert changed.feature_fingerprint != m.feature_fingerprint
    changed.attach_cache(cache)
    changed.descriptor_map(demo, persistent=True)
    assert changed.calls == 1
    # DenseConfig steers only the search, so it does not invalidate the maps
    searched = CountingDense()
    searched.config = replace(searched.config, back_penalty=0.5)
    assert searched.feature_fingerprint == m.feature_fingerprint


def test_dense_recomputes_over_a_corrupt_or_foreign_entry(tmp_path, images):
    demo, _ = images
    cache = FeatureCache(tmp_path)
    m = CountingDense()
    m.attach_cache(cache)
    m.descriptor_map(demo, persistent=True)
    path = cache.path(m.feature_fingerprint, image_key(demo))
    path.write_bytes(b"garbage")
    again = CountingDense()
    again.attach_cache(cache)
    again.descriptor_map(demo, persistent=True)
    assert again.calls == 1 and cache.get(m.feature_fingerprint, image_key(demo)) is not None
    cache.put(m.feature_fingerprint, image_key(demo), {"fmap": np.zeros((2, 2), np.float32)})
    third = CountingDense()
    third.attach_cache(cache)
    assert third.descriptor_map(demo, persistent=True).fmap.ndim == 3 and third.calls == 1


def test_dense_without_cache_or_unwritable_cache_still_matches(tmp_path, images):
    demo, scene = images
    plain = CountingDense()
    r = plain.match(View(demo, "left", persistent=True), QUERIES, View(scene, "left"))
    blocked = tmp_path / "file"
    blocked.write_text("a file where the cache folder should be")
    m = CountingDense()
    m.attach_cache(FeatureCache(blocked))
    with pytest.warns(UserWarning, match="cannot write"):
        r2 = m.match(View(demo, "left", persistent=True), QUERIES, View(scene, "left"))
    np.testing.assert_allclose(r2.pixels, r.pixels, atol=0.5)  # float16-rounded map: nearly equal


# --- SIFT --------------------------------------------------------------------------------------


def _sift(cache: FeatureCache | None, **kw) -> ClassicalMatcher:
    m = ClassicalMatcher(SiftConfig(**kw))
    if cache is not None:
        m.attach_cache(cache)
    return m


def test_sift_identical_with_and_without_disk_cache(tmp_path, images, monkeypatch):
    demo, scene = images
    src, tgt = View(demo, "left", persistent=True), View(scene, "left")
    plain = _sift(None).match(src, QUERIES, tgt)
    sizes: list[int] = []
    real = classical._raw_sift

    def counting(sift, level, pts):
        sizes.append(len(pts))
        return real(sift, level, pts)

    monkeypatch.setattr(classical, "_raw_sift", counting)
    cache = FeatureCache(tmp_path)
    cold = _sift(cache).match(src, QUERIES, tgt)
    cold_points = sum(sizes)
    files = list(tmp_path.rglob("*.npz"))
    assert len(files) == 1  # the demo grid's described part; the scene stays lazy and in memory
    with np.load(files[0]) as z:
        idx, raw = z["idx"], z["raw"]
    assert raw.dtype == np.uint8 and raw.shape == (len(idx), 3 * 128)
    whole = len(ClassicalMatcher()._grid(b"k", classical._ImageFeatures(demo, SiftConfig(), 10), False).lvl)
    assert 0 < len(idx) < whole  # lazy: only what the search needed, not the whole grid
    # a fresh matcher loads those points instead of describing them again, and nothing else changes
    sizes.clear()
    warm = _sift(cache).match(src, QUERIES, tgt)
    assert sum(sizes) == cold_points - len(idx)
    for r in (cold, warm):
        np.testing.assert_array_equal(r.pixels, plain.pixels)
        np.testing.assert_array_equal(r.confidence, plain.confidence)
    err = np.linalg.norm(plain.pixels[:2] - (QUERIES[:2] + SHIFT), axis=1)
    assert np.all(err < 2.0), err  # and the matches are right


def test_sift_stores_the_grid_again_once_it_grew(tmp_path, images):
    demo, scene = images
    cache = FeatureCache(tmp_path)
    m = _sift(cache)
    src = View(demo, "left", persistent=True)
    m.match(src, QUERIES[:1], View(scene, "left"))
    (path,) = tmp_path.rglob("*.npz")
    first = len(np.load(path)["idx"])
    # another scene in which the patch moved elsewhere: the demo's search covers new points
    x0, y0, x1, y1 = PATCH
    other = demo.copy()
    other[y0:y1, x0:x1] = demo[:1, :1]
    other[y0 - 30 : y1 - 30, x0 + 40 : x1 + 40] = demo[y0:y1, x0:x1]
    m.match(src, QUERIES[:2], View(other, "left"))
    grid = m._images[m.image_key(demo) + b"lab"].grid
    assert grid is not None
    assert grid.done.sum() - first >= max(64, first // 4)  # grown by more than a quarter ...
    assert len(np.load(path)["idx"]) == grid.done.sum()  # ... so stored again, whole


def test_sift_fingerprint_follows_feature_settings_only(tmp_path, images):
    base = _sift(None)
    assert _sift(None, coarse_step=3).feature_fingerprint != base.feature_fingerprint
    assert _sift(None, color="gray").feature_fingerprint != base.feature_fingerprint
    assert _sift(None, back_penalty=0.5).feature_fingerprint == base.feature_fingerprint
    demo, scene = images
    cache = FeatureCache(tmp_path)
    for m in (_sift(cache), _sift(cache, coarse_step=3)):
        m.match(View(demo, "left", persistent=True), QUERIES, View(scene, "left"))
    assert len({p.parent for p in tmp_path.rglob("*.npz")}) == 2  # one folder per fingerprint


def test_sift_recomputes_over_a_wrong_shaped_entry(tmp_path, images):
    demo, scene = images
    src, tgt = View(demo, "left", persistent=True), View(scene, "left")
    cache = FeatureCache(tmp_path)
    plain = _sift(None).match(src, QUERIES, tgt)
    _sift(cache).match(src, QUERIES, tgt)
    (path,) = tmp_path.rglob("*.npz")
    good = len(np.load(path)["idx"])
    for bad in ({"raw": np.zeros((3, 384), np.uint8)},  # the old whole-grid layout
                {"idx": np.arange(3), "raw": np.zeros((3, 100), np.uint8)},
                {"idx": np.array([0, 10**9, 2]), "raw": np.zeros((3, 384), np.uint8)},
                {"idx": np.array([5, 5, 7]), "raw": np.zeros((3, 384), np.uint8)}):
        np.savez(path, **bad)
        r = _sift(cache).match(src, QUERIES, tgt)
        np.testing.assert_array_equal(r.pixels, plain.pixels)
        assert len(np.load(path)["idx"]) == good  # rewritten with the real points
